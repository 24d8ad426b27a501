#!/usr/bin/env python3
"""Reference fixture for embex's tree explainer: an XGBoost "danger" classifier on CartPole states.

Run as:

    /opt/refvenv/bin/python tools/cartpole_tree_fixture.py [--out fixtures/trees/cartpole_xgb]

Every expected value written here comes from the *reference tools* (xgboost,
torch, gymnasium); nothing here calls embex. Deterministic (fixed seeds, one
torch thread, n_jobs=1, CPU only). Needs fixtures/mlp/cartpole_ppo_small/
(tools/mlp_fixtures.py --only cartpole_ppo_small).

Data: the cartpole_ppo_small actor (loaded from its model.safetensors) drives
Gymnasium CartPole-v1 for 20 episodes with epsilon-greedy noise. Each visited
state is labelled 1 ("danger") when |pole_angle| > 0.1 rad in one of the next
10 observations of its episode, else 0; a state whose 10-step window runs past
the end of its episode without an exceedance has no defined label and is
dropped. Episodes 0..15 train, episodes 16..19 are held out.

Writes ``fixtures/trees/cartpole_xgb/``:

* ``model.json``                booster.save_model (XGBoost JSON)
* ``data.csv``                  header of feature names, 40 held-out states
* ``expected_contribs.csv``     row,output,base_value,prediction,<features>:
                                booster.predict(DMatrix, pred_contribs=True);
                                base_value = bias column, prediction = margin
                                (output_margin=True); output 0; repr(float(v))
* ``expected_predictions.csv``  row,margin,probability
* ``meta.json``
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
import safetensors
import shap
import sklearn
import torch
import torch.nn as nn
import xgboost as xgb
from safetensors import safe_open

torch.set_num_threads(1)
try:
    torch.set_num_interop_threads(1)
except RuntimeError:
    pass

REPO = Path(__file__).resolve().parent.parent
POLICY_DIR = REPO / "fixtures" / "mlp" / "cartpole_ppo_small"
FEATURES = ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"]

ENV_ID = "CartPole-v1"
N_EPISODES = 20
FIRST_EPISODE_SEED = 4000
EPSILON = 0.2
EPSILON_RNG_SEED = 0
N_TRAIN_EPISODES = 16
ANGLE_THRESHOLD = 0.1
HORIZON = 10
N_DATA_ROWS = 40
PICK_RNG_SEED = 1
XGB_PARAMS = dict(
    n_estimators=20,
    max_depth=3,
    learning_rate=0.3,
    objective="binary:logistic",
    tree_method="exact",
    n_jobs=1,
    random_state=0,
)
ADDITIVITY_TOL = 1e-5

VERSIONS = {
    "python": platform.python_version(),
    "xgboost": xgb.__version__,
    "scikit-learn": sklearn.__version__,
    "numpy": np.__version__,
    "torch": torch.__version__,
    "gymnasium": gym.__version__,
    "safetensors": safetensors.__version__,
    "shap": shap.__version__,
}


class FixtureError(RuntimeError):
    pass


def log(msg: str) -> None:
    print(msg, flush=True)


def fmt(v) -> str:
    return repr(float(v))


# --------------------------------------------------------------------------
# policy
# --------------------------------------------------------------------------


def load_policy():
    """The cartpole_ppo_small actor as Sequential(Linear, Tanh, Linear, Tanh, Linear),
    checked against the logits recorded in that fixture's deepshap.csv."""
    path = POLICY_DIR / "model.safetensors"
    with safe_open(str(path), "pt") as f:
        st_meta = dict(sorted(f.metadata().items()))
        sd = {k: f.get_tensor(k) for k in f.keys()}
    if st_meta.get("format") != "stable-baselines3" or st_meta.get("algo") != "ppo":
        raise FixtureError(f"{path}: unexpected metadata {st_meta}")
    names = {
        "0": "mlp_extractor.policy_net.0",
        "2": "mlp_extractor.policy_net.2",
        "4": "action_net",
    }
    w = {f"{i}.{p}": sd[f"{k}.{p}"] for i, k in names.items() for p in ("weight", "bias")}
    sizes = [w["0.weight"].shape[1], w["0.weight"].shape[0], w["2.weight"].shape[0], w["4.weight"].shape[0]]
    if sizes != [4, 32, 32, 2]:
        raise FixtureError(f"unexpected actor sizes {sizes}")
    seq = nn.Sequential(nn.Linear(4, 32), nn.Tanh(), nn.Linear(32, 32), nn.Tanh(), nn.Linear(32, 2))
    seq.load_state_dict(w)
    seq.eval()

    # the loaded actor must reproduce the logits recorded next to it
    x = np.loadtxt(POLICY_DIR / "inputs.csv", delimiter=",", skiprows=1, dtype=np.float32)
    rec = np.loadtxt(POLICY_DIR / "deepshap.csv", delimiter=",", skiprows=1)
    pred = rec[:, 3].reshape(len(x), 2)
    with torch.no_grad():
        y = seq(torch.tensor(x)).numpy()
    if not np.array_equal(y.astype(np.float64), pred):
        raise FixtureError("loaded actor does not reproduce cartpole_ppo_small/deepshap.csv predictions")
    return seq, st_meta


# --------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------


def collect(seq):
    """20 epsilon-greedy episodes. Returns per-episode (states, next-observation
    angles incl. the final observation, terminated, truncated, exploratory actions)."""
    rng = np.random.default_rng(EPSILON_RNG_SEED)
    env = gym.make(ENV_ID)
    episodes = []
    for k in range(N_EPISODES):
        obs, _ = env.reset(seed=FIRST_EPISODE_SEED + k)
        obs_list = [np.asarray(obs, dtype=np.float32)]
        n_random = 0
        while True:
            if rng.random() < EPSILON:
                a = int(rng.integers(0, 2))
                n_random += 1
            else:
                with torch.no_grad():
                    a = int(seq(torch.as_tensor(obs, dtype=torch.float32)[None]).argmax(1).item())
            obs, _, term, trunc, _ = env.step(a)
            obs_list.append(np.asarray(obs, dtype=np.float32))
            if term or trunc:
                break
        episodes.append(
            {"obs": np.stack(obs_list), "terminated": bool(term), "truncated": bool(trunc), "random_actions": n_random}
        )
    env.close()
    return episodes


def label_episode(obs: np.ndarray):
    """obs: (T+1, 4) = states s_0..s_{T-1} plus the final observation s_T.
    Returns (states, labels) for the states whose label is defined."""
    n_states = len(obs) - 1
    over = np.abs(obs[:, 2].astype(np.float64)) > ANGLE_THRESHOLD
    keep, labels = [], []
    for t in range(n_states):
        window = over[t + 1 : t + 1 + HORIZON]
        if window.any():
            keep.append(t)
            labels.append(1)
        elif len(window) == HORIZON:
            keep.append(t)
            labels.append(0)
        # else: the episode ended before HORIZON further observations -> undefined, dropped
    return obs[keep], np.asarray(labels, dtype=np.int64), n_states - len(keep)


def pick_rows(y: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Up to n/2 rows of each class (fixed rng), topped up from the other class, in order."""
    rng = np.random.default_rng(seed)
    pos = np.flatnonzero(y == 1)
    neg = np.flatnonzero(y == 0)
    n_pos = min(len(pos), n // 2)
    n_neg = min(len(neg), n - n_pos)
    n_pos = min(len(pos), n - n_neg)
    idx = np.concatenate([rng.choice(pos, n_pos, replace=False), rng.choice(neg, n_neg, replace=False)])
    return np.sort(idx)


# --------------------------------------------------------------------------
# independent check of pred_contribs from model.json
# --------------------------------------------------------------------------


def parse_model_json(path: Path):
    j = json.loads(path.read_text())
    learner = j["learner"]
    bs = learner["learner_model_param"]["base_score"].strip("[]")
    base_score = float(bs)
    if learner["objective"]["name"] != "binary:logistic":
        raise FixtureError("unexpected objective in model.json")
    trees = learner["gradient_booster"]["model"]["trees"]
    return j, base_score, trees


def tree_value(tree, x, s: frozenset) -> float:
    """Path-dependent expectation (TreeSHAP EXPVALUE): features in s follow x,
    the others are averaged with the training cover (sum_hessian) as weights."""
    left, right = tree["left_children"], tree["right_children"]
    feat, cond = tree["split_indices"], tree["split_conditions"]
    cover = tree["sum_hessian"]

    def g(n):
        if left[n] == -1:
            return float(np.float32(cond[n]))
        if feat[n] in s:
            return g(left[n] if np.float32(x[feat[n]]) < np.float32(cond[n]) else right[n])
        cl, cr = cover[left[n]], cover[right[n]]
        return (cl * g(left[n]) + cr * g(right[n])) / (cl + cr)

    return g(0)



def brute_force_contribs(trees, base_margin: float, x: np.ndarray):
    m = len(x)
    v = {}
    for size in range(m + 1):
        for s in itertools.combinations(range(m), size):
            s = frozenset(s)
            v[s] = base_margin + sum(tree_value(t, x, s) for t in trees)
    phi = np.zeros(m)
    for i in range(m):
        others = [k for k in range(m) if k != i]
        for size in range(m):
            w = math.factorial(size) * math.factorial(m - size - 1) / math.factorial(m)
            for s in itertools.combinations(others, size):
                s = frozenset(s)
                phi[i] += w * (v[s | {i}] - v[s])
    return phi, v[frozenset()], v[frozenset(range(m))]


# --------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "fixtures" / "trees" / "cartpole_xgb")
    args = ap.parse_args(argv)
    t0 = time.time()
    log(f"versions: {json.dumps(VERSIONS)}")
    d = args.out
    d.mkdir(parents=True, exist_ok=True)
    for p in d.iterdir():
        if p.is_file():
            p.unlink()

    seq, st_meta = load_policy()
    episodes = collect(seq)
    xs, ys, ep_info = [], [], []
    for k, e in enumerate(episodes):
        s, y, dropped = label_episode(e["obs"])
        xs.append(s)
        ys.append(y)
        ep_info.append(
            {
                "seed": FIRST_EPISODE_SEED + k,
                "length": int(len(e["obs"]) - 1),
                "terminated": e["terminated"],
                "truncated": e["truncated"],
                "random_actions": e["random_actions"],
                "labelled_states": int(len(y)),
                "danger_states": int(y.sum()),
                "dropped_unlabelled_states": int(dropped),
            }
        )
    x_tr = np.concatenate(xs[:N_TRAIN_EPISODES])
    y_tr = np.concatenate(ys[:N_TRAIN_EPISODES])
    x_ho = np.concatenate(xs[N_TRAIN_EPISODES:])
    y_ho = np.concatenate(ys[N_TRAIN_EPISODES:])
    log(f"  train {len(y_tr)} states ({int(y_tr.sum())} danger), held out {len(y_ho)} ({int(y_ho.sum())} danger)")
    for name, y in (("train", y_tr), ("held-out", y_ho)):
        if y.min() == y.max():
            raise FixtureError(f"{name} labels are all {y[0]}")

    clf = xgb.XGBClassifier(**XGB_PARAMS)
    clf.fit(x_tr, y_tr)
    booster = clf.get_booster()
    booster.feature_names = FEATURES
    booster.save_model(str(d / "model.json"))

    def dm(x):
        return xgb.DMatrix(np.ascontiguousarray(x, dtype=np.float32), feature_names=FEATURES)

    p_tr = booster.predict(dm(x_tr))
    p_ho = booster.predict(dm(x_ho))
    acc_tr = float(((p_tr > 0.5).astype(int) == y_tr).mean())
    acc_ho = float(((p_ho > 0.5).astype(int) == y_ho).mean())
    log(f"  accuracy: train {acc_tr:.4f}, held out {acc_ho:.4f}")

    idx = pick_rows(y_ho, N_DATA_ROWS, PICK_RNG_SEED)
    x = np.ascontiguousarray(x_ho[idx], dtype=np.float32)
    y = y_ho[idx]
    lines = [",".join(FEATURES)] + [",".join(fmt(v) for v in r) for r in x]
    (d / "data.csv").write_text("\n".join(lines) + "\n")

    # expected values from the booster as reloaded from model.json
    loaded = xgb.Booster(model_file=str(d / "model.json"))
    contribs = loaded.predict(dm(x), pred_contribs=True)
    margin = loaded.predict(dm(x), output_margin=True)
    prob = loaded.predict(dm(x))
    if not (
        np.array_equal(contribs, booster.predict(dm(x), pred_contribs=True))
        and np.array_equal(margin, booster.predict(dm(x), output_margin=True))
        and np.array_equal(prob, booster.predict(dm(x)))
    ):
        raise FixtureError("booster reloaded from model.json predicts differently")
    if not np.array_equal(prob, clf.predict_proba(x)[:, 1]):
        raise FixtureError("booster.predict differs from XGBClassifier.predict_proba")
    if contribs.shape != (len(x), len(FEATURES) + 1):
        raise FixtureError(f"unexpected pred_contribs shape {contribs.shape}")
    phi, bias = contribs[:, :-1], contribs[:, -1]
    if np.ptp(bias) != 0:
        raise FixtureError("bias column is not constant")
    resid = float(np.abs(bias.astype(np.float64) + phi.astype(np.float64).sum(1) - margin).max())
    if resid > ADDITIVITY_TOL:
        raise FixtureError(f"contribs do not add up to the margin: {resid}")
    sig = 1.0 / (1.0 + np.exp(-margin.astype(np.float64)))
    prob_resid = float(np.abs(sig - prob).max())
    if prob_resid > 1e-6:
        raise FixtureError(f"probability != sigmoid(margin): {prob_resid}")

    # independent brute-force path-dependent Shapley values from the parsed model.json
    model_json, base_score, trees = parse_model_json(d / "model.json")
    base_margin = math.log(base_score / (1.0 - base_score))
    max_bf = max_bf_margin = max_bf_base = 0.0
    for r in range(len(x)):
        bf_phi, bf_base, bf_pred = brute_force_contribs(trees, base_margin, x[r])
        max_bf = max(max_bf, float(np.abs(bf_phi - phi[r]).max()))
        max_bf_base = max(max_bf_base, abs(bf_base - float(bias[r])))
        max_bf_margin = max(max_bf_margin, abs(bf_pred - float(margin[r])))
    if max(max_bf, max_bf_base, max_bf_margin) > ADDITIVITY_TOL:
        raise FixtureError(
            f"pred_contribs differ from the brute force over model.json: phi {max_bf}, "
            f"base {max_bf_base}, margin {max_bf_margin}"
        )
    log(f"  additivity residual {resid:.3g}; brute force vs xgboost: phi {max_bf:.3g}, margin {max_bf_margin:.3g}")

    # shap's own TreeSHAP (tree_path_dependent) on the same booster
    te = shap.explainers.TreeExplainer(loaded)
    sv = np.asarray(te.shap_values(x))
    ev = float(np.asarray(te.expected_value).reshape(-1)[0])
    shap_diff = float(np.abs(sv - phi).max())
    shap_base_diff = abs(ev - float(bias[0]))
    if sv.shape != phi.shape or max(shap_diff, shap_base_diff) > ADDITIVITY_TOL:
        raise FixtureError(f"shap.TreeExplainer differs from pred_contribs: phi {shap_diff}, base {shap_base_diff}")

    lines = ["row,output,base_value,prediction," + ",".join(FEATURES)]
    for r in range(len(x)):
        lines.append(",".join([str(r), "0", fmt(bias[r]), fmt(margin[r])] + [fmt(v) for v in phi[r]]))
    (d / "expected_contribs.csv").write_text("\n".join(lines) + "\n")
    lines = ["row,margin,probability"] + [f"{r},{fmt(margin[r])},{fmt(prob[r])}" for r in range(len(x))]
    (d / "expected_predictions.csv").write_text("\n".join(lines) + "\n")

    files = ["model.json", "data.csv", "expected_contribs.csv", "expected_predictions.csv"]
    depths = []
    for t in trees:
        par = t["parents"]

        def depth(n):
            return 0 if n == 0 else 1 + depth(par[n])

        depths.append(max(depth(n) for n in range(len(par)) if t["left_children"][n] == -1))
    meta = {
        "case": "cartpole_xgb",
        "description": "XGBoost binary classifier predicting CartPole-v1 'danger' from the 4 state variables; "
        "states from epsilon-greedy rollouts of the cartpole_ppo_small actor.",
        "feature_names": FEATURES,
        "versions": VERSIONS,
        "files": files,
        "label": {
            "name": "danger",
            "definition": f"1 if |pole_angle| > {ANGLE_THRESHOLD} rad in any of the next {HORIZON} observations "
            "s_{t+1}..s_{t+10} of the same episode (the final observation of a terminated/truncated episode "
            "counts), else 0; states whose window runs past the episode end without an exceedance are dropped",
            "angle_threshold_rad": ANGLE_THRESHOLD,
            "horizon_steps": HORIZON,
        },
        "data_source": {
            "env": ENV_ID,
            "policy": "cartpole_ppo_small actor (fixtures/mlp/cartpole_ppo_small/model.safetensors, "
            "mlp_extractor.policy_net.{0,2} + action_net, tanh), argmax logits, epsilon-greedy",
            "policy_safetensors_metadata": st_meta,
            "epsilon": EPSILON,
            "epsilon_rule": f"per step: if rng.random() < {EPSILON}: action = rng.integers(0, 2) else argmax; "
            f"rng = numpy default_rng({EPSILON_RNG_SEED}) shared by all episodes",
            "episodes": N_EPISODES,
            "episode_reset_seeds": f"{FIRST_EPISODE_SEED}..{FIRST_EPISODE_SEED + N_EPISODES - 1}",
            "train_episodes": f"first {N_TRAIN_EPISODES}",
            "held_out_episodes": f"last {N_EPISODES - N_TRAIN_EPISODES}",
            "per_episode": ep_info,
        },
        "training": {
            "constructor": "xgboost.XGBClassifier(" + ", ".join(f"{k}={v!r}" for k, v in XGB_PARAMS.items()) + ")",
            "fit": "clf.fit(train_states_float32, train_labels); booster.feature_names = feature_names",
            "n_train": int(len(y_tr)),
            "n_train_danger": int(y_tr.sum()),
            "n_held_out": int(len(y_ho)),
            "n_held_out_danger": int(y_ho.sum()),
            "train_accuracy": acc_tr,
            "held_out_accuracy": acc_ho,
            "train_majority_class_accuracy": float(max(y_tr.mean(), 1 - y_tr.mean())),
            "held_out_majority_class_accuracy": float(max(y_ho.mean(), 1 - y_ho.mean())),
            "accuracy_rule": "probability > 0.5",
        },
        "model": {
            "base_score": model_json["learner"]["learner_model_param"]["base_score"],
            "base_margin_logit": base_margin,
            "num_trees": len(trees),
            "num_nodes": [int(t["tree_param"]["num_nodes"]) for t in trees],
            "leaf_depths_max": depths,
            "leaf_value_field": "split_conditions of leaf nodes (base_weights hold the value before learning_rate)",
            "xgboost_json_version": model_json["version"],
        },
        "data_csv": {
            "rows": int(len(x)),
            "selection": f"from the held-out states, up to {N_DATA_ROWS // 2} of each label "
            f"(numpy default_rng({PICK_RNG_SEED}).choice without replacement), in rollout order",
            "held_out_indices": idx.tolist(),
            "labels": y.tolist(),
            "accuracy": float(((prob > 0.5).astype(int) == y).mean()),
            "values": "repr of the float32 observation widened to float64 (parses back to the exact float32)",
        },
        "methods": {
            "contribs": "xgboost.Booster(model_file='model.json').predict(DMatrix(data, feature_names), "
            "pred_contribs=True); base_value = last (bias) column; prediction = predict(..., output_margin=True); "
            "float32",
            "predictions": "margin = predict(..., output_margin=True); probability = predict(...); float32",
        },
        "checks": {
            "max_additivity_residual": resid,
            "max_abs_probability_minus_sigmoid_margin": prob_resid,
            "brute_force": "path-dependent (cover-weighted) Shapley values by enumerating all 16 coalitions over "
            "the trees parsed from model.json, float64",
            "max_abs_diff_phi_vs_brute_force": max_bf,
            "max_abs_diff_base_vs_brute_force": max_bf_base,
            "max_abs_diff_margin_vs_tree_walk": max_bf_margin,
            "shap_tree_explainer": "shap.explainers.TreeExplainer(booster).shap_values(data) (tree_path_dependent)",
            "max_abs_diff_phi_vs_shap_tree_explainer": shap_diff,
            "max_abs_diff_base_vs_shap_expected_value": shap_base_diff,
        },
    }
    (d / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    for fn in files + ["meta.json"]:
        size = (d / fn).stat().st_size
        if size >= 200 * 1024:
            raise FixtureError(f"{fn} is {size} bytes (>= 200 KB)")
    log(f"  wrote {len(files) + 1} files to {d} in {time.time() - t0:.1f}s")


if __name__ == "__main__":
    try:
        main()
    except FixtureError as e:
        print(f"FIXTURE CHECK FAILED: {e}", file=sys.stderr)
        sys.exit(1)
