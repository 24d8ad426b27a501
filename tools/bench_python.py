"""Time the Python package against shap, from Python, call overhead included, one thread.

Run (in a venv with python/requirements-test.txt and `pip install ./python`):

    python tools/bench_python.py [--passes 7]

Cases (the issue's): `embexplain.DeepExplainer` vs `shap.DeepExplainer` on the CartPole PPO policy
of fixtures/sb3/ppo_cartpole (stable-baselines3, trained to a return of 500; background 100
rollout states, 100 rows) and on the trained LunarLander DQN of
fixtures/mlp/lunarlander_dqn_trained (8-128-64-32-4 ReLU, its 200 references and 150 rows), and `embexplain.TreeExplainer` vs `shap.TreeExplainer` on a 500-tree
depth-7 XGBoost random forest (num_parallel_tree=500, as tools/bench_trees.py trains it) and
a 200-tree depth-10 XGBoost regression, 200 rows. Both sides get the same model object and
the same rows; torch runs on one thread and embex with n_threads=1. Passes alternate (embex,
shap, embex, shap, ...), so a slow period of the machine hits both; each side's median is
reported with the ratio of medians, and the agreement of the values (max |difference| / max
|shap value|). Construction (shap's and embex's model conversion) is timed apart. The cost of
the `shap.Explanation` (`explainer(X)` against `explainer.shap_values(X)`, both embex's, passes
alternating) is reported per case as a fraction of the `shap_values` call.
"""

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

import embexplain
import shap

REPO = Path(__file__).resolve().parents[1]


def read_csv(path):
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def alternate(passes, a, b):
    ta, tb = [], []
    ra = rb = None
    for _ in range(passes):
        t = time.perf_counter()
        ra = a()
        ta.append(time.perf_counter() - t)
        t = time.perf_counter()
        rb = b()
        tb.append(time.perf_counter() - t)
    return statistics.median(ta), statistics.median(tb), ra, rb


def timed(f):
    t = time.perf_counter()
    out = f()
    return time.perf_counter() - t, out


def rel_err(got, want):
    got, want = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    return float(np.abs(got - want).max() / max(np.abs(want).max(), 1e-12))


def deep_case(passes):
    from stable_baselines3 import PPO

    d = REPO / "fixtures" / "sb3" / "ppo_cartpole"
    model = PPO.load(str(d / "model.zip"), device="cpu")
    p = model.policy
    seq = torch.nn.Sequential(*p.mlp_extractor.policy_net, p.action_net).eval()
    bg = read_csv(d / "background.csv").astype(np.float32)[:100]
    rng = np.random.default_rng(0)
    # 100 rows: rollout states of the background, each moved by a little noise.
    x = (bg[rng.permutation(len(bg))[:100]] + rng.normal(scale=0.05, size=(100, bg.shape[1]))).astype(np.float32)
    bg_t, x_t = torch.from_numpy(bg), torch.from_numpy(x)
    c_shap, ref = timed(lambda: shap.DeepExplainer(seq, bg_t))
    c_embex, mine = timed(lambda: embexplain.DeepExplainer(seq, bg, n_threads=1))
    te, ts, ve, vs = alternate(passes, lambda: mine.shap_values(x), lambda: ref.shap_values(x_t))
    wrap = wrapping(passes, mine, x)
    return ("DeepExplainer, SB3 PPO CartPole (4-64-64-2 tanh), background 100, 100 rows", te, ts, c_embex, c_shap, rel_err(ve, vs), len(x), wrap)


def wrapping(passes, explainer, x):
    """The Explanation's share: median explainer(x) over median shap_values(x), minus one."""
    call, values, _, _ = alternate(passes, lambda: explainer(x), lambda: explainer.shap_values(x))
    return call / values - 1.0


def dqn_case(passes):
    """The trained LunarLander DQN, rebuilt as a torch Sequential from its safetensors file."""
    from safetensors.torch import load_file

    d = REPO / "fixtures" / "mlp" / "lunarlander_dqn_trained"
    sd = load_file(str(d / "model.safetensors"))
    mods = []
    prefixes = ["q_net.q_net.0", "q_net.q_net.2", "q_net.q_net.4", "q_net.q_net.6"]
    for i, p in enumerate(prefixes):
        w, b = sd[p + ".weight"].float(), sd[p + ".bias"].float()
        lin = torch.nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(w)
            lin.bias.copy_(b)
        mods += [lin] + ([torch.nn.ReLU()] if i + 1 < len(prefixes) else [])
    seq = torch.nn.Sequential(*mods).eval()
    bg = read_csv(d / "background.csv").astype(np.float32)
    x = read_csv(d / "inputs.csv").astype(np.float32)
    bg_t, x_t = torch.from_numpy(bg), torch.from_numpy(x)
    c_shap, ref = timed(lambda: shap.DeepExplainer(seq, bg_t))
    c_embex, mine = timed(lambda: embexplain.DeepExplainer(seq, bg, n_threads=1))
    te, ts, ve, vs = alternate(passes, lambda: mine.shap_values(x), lambda: ref.shap_values(x_t))
    wrap = wrapping(passes, mine, x)
    return ("DeepExplainer, trained DQN LunarLander (8-128-64-32-4 relu), background 200, 150 rows", te, ts, c_embex, c_shap, rel_err(ve, vs), len(x), wrap)


def tree_cases(passes, rows):
    import xgboost as xgb
    from sklearn import datasets

    Xc, yc = datasets.make_classification(n_samples=6000, n_features=20, n_informative=12, random_state=0)
    Xr, yr = datasets.make_friedman1(n_samples=6000, n_features=20, noise=1.0, random_state=0)
    configs = [
        ("TreeExplainer, XGBoost forest 500 trees x depth 7", Xc, yc,
         dict(objective="binary:logistic", max_depth=7, eta=1.0, num_parallel_tree=500, subsample=0.8,
              colsample_bynode=0.8, reg_lambda=1e-5, nthread=1, seed=0), 1),
        ("TreeExplainer, XGBoost regression 200 trees x depth 10", Xr, yr,
         dict(objective="reg:squarederror", max_depth=10, eta=0.1, nthread=1, seed=0), 200),
    ]
    out = []
    for name, X, y, params, rounds in configs:
        bst = xgb.train(params, xgb.DMatrix(X[:-rows], label=y[:-rows]), num_boost_round=rounds)
        x = X[-rows:]
        c_shap, ref = timed(lambda: shap.TreeExplainer(bst))
        c_embex, mine = timed(lambda: embexplain.TreeExplainer(bst, n_threads=1))
        te, ts, ve, vs = alternate(passes, lambda: mine.shap_values(x), lambda: ref.shap_values(x))
        out.append((f"{name}, {rows} rows", te, ts, c_embex, c_shap, rel_err(ve, vs), rows, wrapping(passes, mine, x)))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--passes", type=int, default=7)
    ap.add_argument("--rows", type=int, default=200)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")
    results = [deep_case(args.passes), dqn_case(args.passes)] + tree_cases(args.passes, args.rows)
    print(f"embex {embexplain.__version__}, shap {shap.__version__}, torch {torch.__version__}, Python {sys.version.split()[0]}; "
          f"{args.passes} alternating passes, medians, one thread")
    print()
    print("| case | embex shap_values (ms) | shap shap_values (ms) | shap / embex | construction embex / shap (ms) | max error vs shap | Explanation's cost |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, te, ts, ce, cs, err, _, wrap in results:
        print(f"| {name} | {te * 1e3:.2f} | {ts * 1e3:.1f} | {ts / te:.0f}x | {ce * 1e3:.1f} / {cs * 1e3:.1f} | {err:.1e} | {wrap * 100:+.1f}% |")


if __name__ == "__main__":
    main()
