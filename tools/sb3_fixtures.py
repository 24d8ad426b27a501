#!/usr/bin/env python3
"""Reference fixtures for embex reading stable-baselines3 ``model.zip`` files directly.

Run as:

    /opt/refvenv/bin/python tools/sb3_fixtures.py [--out fixtures/sb3] [--only CASE ...]

Requirements (pinned; see also tools/requirements.txt):
    stable-baselines3==2.9.2 gymnasium==1.4.0 torch==2.15.0 shap==0.51.0 numpy==2.4.6

Every expected value comes from stable-baselines3 / torch / shap; nothing here calls embex.
Per case, ``fixtures/sb3/<case>/`` holds:

* ``model.zip``       ``model.save(...)`` of a model trained as a user would (fixed seed)
* ``background.csv``  ~100 states of deterministic rollouts of the trained policy
* ``inputs.csv``      16 states of another rollout
* ``deepshap.csv``    ``shap.DeepExplainer(module, background).shap_values(inputs)`` where
                      ``module`` computes exactly the explained output (below); the
                      ``prediction`` column is the output computed through SB3's own API
* ``meta.json``       versions, training recipe, mean evaluation return, checks

Explained output per algorithm (the embex CLI contract):

* PPO/A2C, Discrete actions: the action logits ``action_net(policy_net(obs))``
* DQN: the Q-values ``q_net(obs)``
* SAC: ``policy.unscale_action(actor(obs, deterministic=True))`` (before clipping)
* TD3: ``policy.unscale_action(actor(obs))`` (before clipping)
* PPO/A2C, Box actions: the Gaussian mean ``action_net(policy_net(obs))`` (log_std ignored)

The squash and rescale are torch modules in the explained network: ``nn.Tanh`` (SAC; TD3's
actor already ends in one) and an ``nn.Linear`` with diagonal weight ``0.5*(high-low)`` and
bias ``low + 0.5*(high-low)``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch
import torch.nn as nn

torch.set_num_threads(1)

import gymnasium as gym
import shap
import stable_baselines3 as sb3
from stable_baselines3 import A2C, DQN, PPO, SAC, TD3
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mlp_fixtures import fmt, log, write_matrix_csv, write_result_csv  # noqa: E402  (the writers every MLP fixture uses)

FEATURES = {
    "CartPole-v1": ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"],
    "Pendulum-v1": ["cos_theta", "sin_theta", "angular_velocity"],
}
N_BACKGROUND = 100
N_INPUTS = 16
ADDITIVITY_TOL = 1e-4


# --------------------------------------------------------------------------
# what SB3 computes, and the same as one torch module
# --------------------------------------------------------------------------


def sb3_output(model, algo: str, obs: np.ndarray) -> np.ndarray:
    """The explained output through SB3's own API (float32 torch, numpy unscale)."""
    policy = model.policy
    with torch.no_grad():
        t = torch.as_tensor(obs)
        if algo == "dqn":
            return policy.q_net(t).numpy()
        if algo in ("sac", "td3"):
            if algo == "sac":
                a = policy.actor(t, deterministic=True).numpy()
            else:
                a = policy.actor(t).numpy()
            return policy.unscale_action(a)
        # PPO / A2C
        if isinstance(model.action_space, gym.spaces.Discrete):
            feats = policy.extract_features(t, policy.pi_features_extractor)
            return policy.action_net(policy.mlp_extractor.forward_actor(feats)).numpy()
        return policy.get_distribution(t).distribution.mean.numpy()


def rescale_module(space: gym.spaces.Box) -> nn.Linear:
    low = torch.as_tensor(space.low, dtype=torch.float32)
    high = torch.as_tensor(space.high, dtype=torch.float32)
    half = 0.5 * (high - low)
    lin = nn.Linear(len(low), len(low))
    with torch.no_grad():
        lin.weight.copy_(torch.diag(half))
        lin.bias.copy_(low + half)
    return lin


def explained_module(model, algo: str) -> nn.Sequential:
    policy = model.policy
    if algo == "dqn":
        mods = list(policy.q_net.q_net)
    elif algo == "sac":
        mods = list(policy.actor.latent_pi) + [policy.actor.mu, nn.Tanh(), rescale_module(model.action_space)]
    elif algo == "td3":
        mods = list(policy.actor.mu) + [rescale_module(model.action_space)]
    else:
        mods = list(policy.mlp_extractor.policy_net) + [policy.action_net]
    # shap hooks modules by type: fresh copies so the same module object is not reused twice
    return nn.Sequential(*[m for m in mods]).eval()


# --------------------------------------------------------------------------
# rollouts
# --------------------------------------------------------------------------


def rollout(env_id, model, seed):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    states, total = [np.asarray(obs, dtype=np.float32)], 0.0
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, r, term, trunc, _ = env.step(action)
        total += float(r)
        if term or trunc:
            break
        states.append(np.asarray(obs, dtype=np.float32))
    env.close()
    return np.stack(states), total


def evaluate(env_id, model, n=10, first_seed=3000):
    rets = [rollout(env_id, model, first_seed + k)[1] for k in range(n)]
    return float(np.mean(rets)), float(np.std(rets)), rets


def collect(env_id, model):
    pool, seeds, seed = [], [], 1000
    while len(seeds) < 5 or sum(len(p) for p in pool) < 2 * N_BACKGROUND:
        pool.append(rollout(env_id, model, seed)[0])
        seeds.append(seed)
        seed += 1
    pool = np.concatenate(pool)
    idx = np.sort(np.random.default_rng(0).choice(len(pool), size=N_BACKGROUND, replace=False))
    s, _ = rollout(env_id, model, 2000)
    pick = np.unique(np.linspace(0, len(s) - 1, N_INPUTS).round().astype(int))
    return pool[idx], s[pick], {"background_rollout_seeds": seeds, "inputs_rollout_seed": 2000}


# --------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------

def small():
    return dict(net_arch=[64, 64])  # a fresh dict: SB3 writes into policy_kwargs

CASES = {
    "ppo_cartpole": dict(
        algo="ppo", env="CartPole-v1", timesteps=60_000,
        make=lambda env: PPO("MlpPolicy", env, seed=0, device="cpu"),
        recipe='PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu").learn(60_000)',
    ),
    "a2c_cartpole": dict(
        algo="a2c", env="CartPole-v1", timesteps=100_000, n_envs=8,
        make=lambda env: A2C("MlpPolicy", env, seed=0, device="cpu", ent_coef=0.0),
        recipe='A2C("MlpPolicy", make_vec_env("CartPole-v1", n_envs=8, seed=0), ent_coef=0.0, seed=0).learn(100_000)',
    ),
    "dqn_cartpole": dict(
        algo="dqn", env="CartPole-v1", timesteps=100_000,
        make=lambda env: DQN(
            "MlpPolicy", env, seed=0, device="cpu", learning_rate=2.3e-3, batch_size=64,
            buffer_size=100_000, learning_starts=1000, gamma=0.99, target_update_interval=10,
            train_freq=256, gradient_steps=128, exploration_fraction=0.16,
            exploration_final_eps=0.04, policy_kwargs=small(),
        ),
        recipe="DQN MlpPolicy, rl-zoo CartPole-v1 hyperparameters, net_arch=[64, 64], seed=0, 100_000 steps",
    ),
    "sac_pendulum": dict(
        algo="sac", env="Pendulum-v1", timesteps=12_000,
        make=lambda env: SAC("MlpPolicy", env, seed=0, device="cpu", learning_rate=1e-3, policy_kwargs=small()),
        recipe='SAC("MlpPolicy", "Pendulum-v1", learning_rate=1e-3, policy_kwargs=dict(net_arch=[64, 64]), seed=0).learn(12_000)',
    ),
    "td3_pendulum": dict(
        algo="td3", env="Pendulum-v1", timesteps=12_000,
        make=lambda env: TD3(
            "MlpPolicy", env, seed=0, device="cpu", learning_rate=1e-3, policy_kwargs=small(),
            action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
        ),
        recipe='TD3("MlpPolicy", "Pendulum-v1", learning_rate=1e-3, action_noise=N(0, 0.1), policy_kwargs=dict(net_arch=[64, 64]), seed=0).learn(12_000)',
    ),
    "ppo_pendulum": dict(
        algo="ppo", env="Pendulum-v1", timesteps=40_000, n_envs=4,
        make=lambda env: PPO(
            "MlpPolicy", env, seed=0, device="cpu", n_steps=1024, gae_lambda=0.95, gamma=0.9,
            n_epochs=10, ent_coef=0.0, learning_rate=1e-3, clip_range=0.2, use_sde=True,
            sde_sample_freq=4,
        ),
        recipe="PPO MlpPolicy, rl-zoo Pendulum-v1 hyperparameters (n_envs=4, use_sde), seed=0, 40_000 steps",
    ),
}


def versions():
    import cloudpickle

    return {
        "python": platform.python_version(),
        "stable-baselines3": sb3.__version__,
        "gymnasium": gym.__version__,
        "torch": torch.__version__,
        "shap": shap.__version__,
        "numpy": np.__version__,
        "cloudpickle": cloudpickle.__version__,
    }


def run_case(out_root: Path, name: str, spec: dict) -> None:
    t0 = time.time()
    algo, env_id = spec["algo"], spec["env"]
    out = out_root / name
    out.mkdir(parents=True, exist_ok=True)
    env = make_vec_env(env_id, n_envs=spec.get("n_envs", 1), seed=0) if "n_envs" in spec else env_id
    model = spec["make"](env)
    model.learn(spec["timesteps"])
    model.save(out / "model.zip")
    # Reload as a user would: the fixture is about the saved file.
    cls = {"ppo": PPO, "a2c": A2C, "dqn": DQN, "sac": SAC, "td3": TD3}[algo]
    model = cls.load(out / "model.zip", device="cpu")
    mean_ret, std_ret, rets = evaluate(env_id, model)
    log(f"{name}: mean return {mean_ret:.1f} +- {std_ret:.1f} ({time.time() - t0:.0f}s)")

    bg, x, source = collect(env_id, model)
    names = FEATURES[env_id]
    write_matrix_csv(out / "background.csv", names, bg)
    write_matrix_csv(out / "inputs.csv", names, x)

    module = explained_module(model, algo)
    pred = np.asarray(sb3_output(model, algo, x), dtype=np.float32)
    with torch.no_grad():
        mod_pred = module(torch.as_tensor(x)).numpy()
        bg_out = module(torch.as_tensor(bg)).numpy()
    module_vs_sb3 = float(np.abs(mod_pred.astype(np.float64) - pred).max())
    if module_vs_sb3 > 1e-5 * max(1.0, float(np.abs(pred).max())):
        raise SystemExit(f"{name}: explained module differs from SB3 by {module_vs_sb3}")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        explainer = shap.DeepExplainer(module, torch.as_tensor(bg))
        sv = np.asarray(explainer.shap_values(torch.as_tensor(x), check_additivity=True))
    n_out = pred.shape[1]
    phi = sv.reshape(x.shape[0], x.shape[1], n_out)
    expected = np.asarray(explainer.expected_value, dtype=np.float64).reshape(-1)
    base = np.tile(expected, (x.shape[0], 1))
    resid = float(np.abs(base + phi.sum(axis=1) - mod_pred).max())
    if resid > ADDITIVITY_TOL:
        raise SystemExit(f"{name}: DeepSHAP additivity residual {resid}")
    write_result_csv(out / "deepshap.csv", names, base, pred, phi)

    space = model.action_space
    if isinstance(space, gym.spaces.Discrete):
        action_space = {"type": "Discrete", "n": int(space.n)}
    else:
        action_space = {"type": "Box", "shape": list(space.shape), "low": space.low.tolist(), "high": space.high.tolist()}
    meta = {
        "case": name,
        "algo": algo,
        "env": env_id,
        "action_space": action_space,
        "explained_output": {
            "ppo": "action logits" if action_space["type"] == "Discrete" else "Gaussian mean (log_std ignored)",
            "a2c": "action logits" if action_space["type"] == "Discrete" else "Gaussian mean (log_std ignored)",
            "dqn": "Q-values",
            "sac": "policy.unscale_action(actor(obs, deterministic=True)), before clipping",
            "td3": "policy.unscale_action(actor(obs)), before clipping",
        }[algo],
        "explained_module": [type(m).__name__ for m in module],
        "feature_names": names,
        "n_background": int(len(bg)),
        "n_inputs": int(len(x)),
        "training": {
            "recipe": spec["recipe"],
            "timesteps": spec["timesteps"],
            "num_timesteps": int(model.num_timesteps),
            "eval_episodes": len(rets),
            "eval_seeds": "3000..",
            "eval_policy": "model.predict(obs, deterministic=True)",
            "mean_return": mean_ret,
            "std_return": std_ret,
        },
        "sources": source,
        "checks": {
            "max_abs_module_vs_sb3": module_vs_sb3,
            "max_deepshap_additivity_residual": resid,
            "background_mean_output": bg_out.mean(0).tolist(),
            "warnings": sorted({str(w.message).splitlines()[0][:120] for w in caught}),
        },
        "versions": versions(),
        "files": ["model.zip", "background.csv", "inputs.csv", "deepshap.csv", "meta.json"],
        "csv_format": "row,output,base_value,prediction,<features>; rows outer, outputs inner; repr(float(v))",
        "seconds": round(time.time() - t0, 1),
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--out", default="fixtures/sb3")
    p.add_argument("--only", nargs="*")
    args = p.parse_args(argv)
    torch.manual_seed(0)
    for name, spec in CASES.items():
        if args.only and name not in args.only:
            continue
        run_case(Path(args.out), name, spec)


if __name__ == "__main__":
    sys.exit(main())
