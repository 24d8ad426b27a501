#!/usr/bin/env python3
"""Fixtures for policies trained behind stable-baselines3's VecNormalize.

    /opt/refvenv/bin/python tools/vecnorm_fixtures.py [--out fixtures/mlp]

Each case is a PPO MlpPolicy trained on CartPole-v1 inside ``VecNormalize(norm_obs=True,
norm_reward=True, clip_obs=C)``, saved the way users save it: ``model.zip`` (``model.save``),
``vec_normalize.pkl`` (``VecNormalize.save``), plus the actor's state dict as
``model.safetensors`` (stable-baselines3 PPO tensor names). The explained function is the one
SB3 runs at deployment: raw observation -> ``clip((obs - mean) / sqrt(var + eps), -C, C)`` ->
actor -> logits, so the data, the background and the attributions are in raw observation
units. References (nothing here calls embex):

* ``deepshap.csv``  shap.DeepExplainer on ``Sequential(Linear(diag 1/s, -mean/s), Hardtanh(-C, C),
  policy_net[0], Tanh, policy_net[2], Tanh, action_net)``. shap 0.51 has no handler for
  ``Hardtanh``; it is registered with shap's own ``nonlinear_1d`` (the rescale rule shap applies
  to ReLU, Tanh and Sigmoid), which is DeepLIFT's rule for an elementwise clip.
* ``ig.csv``, ``grad.csv``  captum IntegratedGradients (Gauss-Legendre, 50 steps, baseline =
  background mean) and torch autograd on the same Sequential (Hardtanh's derivative is 0
  outside the clip range).
* ``exact.csv``  shap.explainers.Exact over SB3's own function: ``VecNormalize.normalize_obs``
  (float64, then float32) and the policy's forward.
* ``predictions``: every reference's ``prediction`` column is checked against SB3's own logits
  (``normalize_obs`` then ``policy.action_net(policy.mlp_extractor.forward_actor(...))``).

Explained rows: rollout states of the trained policy, and states with one sensor spiking far
outside its range (normalized value beyond the clip), where the clip is active.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mlp_fixtures as mf  # noqa: E402  (shared writers and reference runners)
from shap.explainers._deep import deep_pytorch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

# shap's rescale rule for elementwise nonlinearities, for the clip of the normalization.
deep_pytorch.op_handler["Hardtanh"] = deep_pytorch.nonlinear_1d

CASES = {
    # clip_obs=10 is VecNormalize's default; the spike rows reach it.
    "sb3_ppo_cartpole_vecnorm": dict(clip_obs=10.0, timesteps=80_000, seed=0),
    # A tight clip that real rollout states reach too.
    "sb3_ppo_cartpole_vecnorm_clip2": dict(clip_obs=2.0, timesteps=80_000, seed=1),
}


def explained_sequential(model: PPO, venv: VecNormalize) -> nn.Sequential:
    """The deployed function as a torch Sequential (normalization stage, clip, actor)."""
    pol = model.policy.eval()
    pn = pol.mlp_extractor.policy_net
    assert len(pn) == 4 and isinstance(pn[1], nn.Tanh) and isinstance(pn[3], nn.Tanh)
    mean = venv.obs_rms.mean
    s = np.sqrt(venv.obs_rms.var + venv.epsilon)
    n = len(mean)
    stage = nn.Linear(n, n)
    with torch.no_grad():
        stage.weight.copy_(torch.diag(torch.tensor(1.0 / s, dtype=torch.float32)))
        stage.bias.copy_(torch.tensor(-mean / s, dtype=torch.float32))
    c = float(venv.clip_obs)
    return nn.Sequential(
        stage, nn.Hardtanh(-c, c), copy.deepcopy(pn[0]), nn.Tanh(), copy.deepcopy(pn[2]), nn.Tanh(),
        copy.deepcopy(pol.action_net),
    ).eval()  # fmt: skip


def sb3_logits(model: PPO, venv: VecNormalize, obs: np.ndarray) -> np.ndarray:
    """SB3's own deployed computation: normalize_obs (float64 -> float32), then the actor."""
    pol = model.policy.eval()
    norm = venv.normalize_obs(obs.astype(np.float32)).astype(np.float32)
    with torch.no_grad():
        t = torch.tensor(norm)
        lat = pol.mlp_extractor.forward_actor(pol.extract_features(t, pol.pi_features_extractor))
        return pol.action_net(lat).double().numpy()


def rollout_states(model: PPO, venv: VecNormalize, n: int, seed: int) -> tuple[np.ndarray, list[float]]:
    """Raw observations of deterministic episodes of the deployed policy (seeded resets)."""
    import gymnasium as gym

    env = gym.make("CartPole-v1")
    states, returns, ep = [], [], 0
    while len(states) < n or len(returns) < 20:
        obs, _ = env.reset(seed=seed + ep)
        total, done = 0.0, False
        while not done:
            states.append(np.asarray(obs, dtype=np.float32))
            a = int(np.argmax(sb3_logits(model, venv, obs[None])[0]))
            obs, r, term, trunc, _ = env.step(a)
            total += r
            done = term or trunc
        returns.append(total)
        ep += 1
    return np.stack(states), returns


def case(out_root: Path, name: str, clip_obs: float, timesteps: int, seed: int) -> None:
    t0 = time.time()
    venv = VecNormalize(make_vec_env("CartPole-v1", n_envs=8, seed=seed), norm_obs=True, norm_reward=True,
                        clip_obs=clip_obs)  # fmt: skip
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=timesteps)
    venv.training = False
    venv.norm_reward = False
    mf.log(f"  {name}: trained {model.num_timesteps} steps in {time.time() - t0:.0f}s")

    states, returns = rollout_states(model, venv, 2000, seed=3000)
    mean_ret = float(np.mean(returns))
    mf.log(f"  {name}: mean return {mean_ret:.1f} over {len(returns)} episodes")
    rng = np.random.default_rng(seed)
    bg = states[rng.choice(len(states), 100, replace=False)]
    x = states[rng.choice(len(states), 12, replace=False)].copy()
    # Sensor spikes: one feature per row far beyond the clip in normalized units.
    s = np.sqrt(venv.obs_rms.var + venv.epsilon)
    spikes = []
    for j in range(4):
        row = x[j].copy()
        row[j] = np.float32(venv.obs_rms.mean[j] + (1.5 * clip_obs + 2.0) * s[j] * (1 if j % 2 == 0 else -1))
        spikes.append(row)
    x = np.concatenate([x, np.stack(spikes)]).astype(np.float32)

    d = out_root / name
    d.mkdir(parents=True, exist_ok=True)
    for p in d.iterdir():
        if p.is_file():
            p.unlink()
    model.save(d / "model.zip")
    venv.save(str(d / "vec_normalize.pkl"))
    pol = model.policy
    actor = {k: v for k, v in pol.state_dict().items() if k.startswith(("mlp_extractor.policy_net.", "action_net."))}
    st_meta = {"format": "stable-baselines3", "algo": "ppo", "activation": "tanh"}
    tensors = {k: v.detach().contiguous().clone() for k, v in actor.items()}
    mf.save_file(tensors, str(d / "model.safetensors"), metadata=st_meta)
    mf.canonicalize_safetensors_header(d / "model.safetensors", tensors, st_meta)
    names = mf.CARTPOLE_FEATURES
    mf.write_matrix_csv(d / "background.csv", names, bg)
    mf.write_matrix_csv(d / "inputs.csv", names, x)

    seq = explained_sequential(model, venv)
    want = sb3_logits(model, venv, x)
    with torch.no_grad():
        seq_out = seq(torch.tensor(x)).double().numpy()
    seq_vs_sb3 = float(np.abs(seq_out - want).max())
    if seq_vs_sb3 > 1e-5:
        raise mf.FixtureError(f"{name}: the Sequential differs from SB3's deployed logits by {seq_vs_sb3}")

    # Exact Shapley over SB3's own normalization (VecNormalize._normalize_obs, float64) and a
    # float64 forward of the float32 actor weights (shap's Exact is checked against a brute
    # force in float64, so the function must not round to float32 in between).
    pn = model.policy.mlp_extractor.policy_net
    actor = nn.Sequential(pn[0], nn.Tanh(), pn[2], nn.Tanh(), model.policy.action_net)
    forward64 = mf.numpy_forward_f64(mf.f64_layers(actor), np.tanh)

    def f_np(rows: np.ndarray) -> np.ndarray:
        return forward64(venv._normalize_obs(np.asarray(rows, dtype=np.float64), venv.obs_rms))

    f64_vs_sb3 = float(np.abs(f_np(x) - want).max())
    if f64_vs_sb3 > 1e-5:
        raise mf.FixtureError(f"{name}: the float64 function differs from SB3's deployed logits by {f64_vs_sb3}")

    notes: dict = {}
    files = ["model.zip", "vec_normalize.pkl", "model.safetensors", "background.csv", "inputs.csv"]
    base, pred, phi = mf.run_deepshap(seq, bg, x, notes)
    mf.write_result_csv(d / "deepshap.csv", names, base, pred, phi)
    base, pred, phi, _ = mf.run_ig(seq, bg, x, notes)
    mf.write_result_csv(d / "ig.csv", names, base, pred, phi)
    base, pred, phi = mf.run_grad(seq, bg, x)
    mf.write_result_csv(d / "grad.csv", names, base, pred, phi)
    base, pred, phi = mf.run_exact(f_np, bg, x, notes)
    mf.write_result_csv(d / "exact.csv", names, base, pred, phi)
    files += ["deepshap.csv", "ig.csv", "grad.csv", "exact.csv"]
    normalized = (x.astype(np.float64) - venv.obs_rms.mean) / s
    meta = {
        "case": name,
        "description": "PPO MlpPolicy trained on CartPole-v1 behind VecNormalize; the explained function is "
        "SB3's deployed one: raw observation -> clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs) -> "
        "actor -> action logits.",
        "layer_sizes": [4, 64, 64, 2],
        "activation": "tanh",
        "output_names": ["push_left", "push_right"],
        "feature_names": names,
        "versions": mf.VERSIONS,
        "vec_normalize": {
            "clip_obs": float(venv.clip_obs),
            "epsilon": float(venv.epsilon),
            "mean": venv.obs_rms.mean.tolist(),
            "var": venv.obs_rms.var.tolist(),
            "count": float(venv.obs_rms.count),
        },
        "training": {
            "constructor": f'PPO("MlpPolicy", VecNormalize(make_vec_env("CartPole-v1", n_envs=8, seed={seed}), '
            f"norm_obs=True, norm_reward=True, clip_obs={clip_obs}), seed={seed})",
            "num_timesteps": int(model.num_timesteps),
            "eval": "deterministic episodes, reset seeds 3000.., VecNormalize(training=False)",
            "mean_return": mean_ret,
            "episodes": len(returns),
        },
        "inputs_source": "rows 0-11: rollout states; rows 12-15: rows 0-3 with feature j set to "
        "mean_j +- (1.5 clip_obs + 2) s_j (a sensor spike beyond the clip)",
        "clipped_cells_in_inputs": int((np.abs(normalized) > clip_obs).sum()),
        "clipped_cells_in_background": int((np.abs((bg - venv.obs_rms.mean) / s) > clip_obs).sum()),
        "sequential_vs_sb3_logits_max_abs_diff": seq_vs_sb3,
        "float64_function_vs_sb3_logits_max_abs_diff": f64_vs_sb3,
        "files": files,
        "csv_format": "row,output,base_value,prediction,<features>; rows outer, outputs inner; repr(float(v))",
        "methods": {
            "deepshap": "shap.DeepExplainer(Sequential(stage, Hardtanh(-C, C), actor), background); Hardtanh "
            "registered with shap's nonlinear_1d handler",
            "ig": "captum IntegratedGradients, 50 steps, gausslegendre, baseline = background mean",
            "grad": "torch.autograd on the same Sequential",
            "exact": "shap.explainers.Exact over VecNormalize._normalize_obs (float64) and a float64 forward "
            "of the float32 actor weights",
        },
        "reference_notes": notes,
    }
    (d / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    mf.log(f"  {name}: wrote {len(files) + 1} files in {time.time() - t0:.0f}s")


def bad_files(out_root: Path) -> None:
    """VecNormalize files embex must refuse, saved by SB3 itself (fixtures/mlp/bad/)."""
    d = out_root / "bad"
    d.mkdir(parents=True, exist_ok=True)
    venv = VecNormalize(make_vec_env("CartPole-v1", n_envs=1, seed=0), norm_obs=False)
    venv.save(str(d / "vec_normalize_norm_obs_false.pkl"))
    mf.log(f"  wrote {d / 'vec_normalize_norm_obs_false.pkl'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=mf.REPO / "fixtures" / "mlp")
    ap.add_argument("--case", choices=sorted(CASES), action="append")
    ap.add_argument("--bad-only", action="store_true", help="only write fixtures/mlp/bad/")
    args = ap.parse_args(argv)
    bad_files(args.out)
    if args.bad_only:
        return 0
    torch.manual_seed(0)
    torch.set_num_threads(1)
    for name in args.case or sorted(CASES):
        case(args.out, name, **CASES[name])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
