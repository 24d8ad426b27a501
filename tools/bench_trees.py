"""Time TreeSHAP: embex vs XGBoost pred_contribs, LightGBM pred_contrib, shap.TreeExplainer.

Run: /opt/refvenv/bin/python tools/bench_trees.py [--embex target/release/embex] [--rows 200]

Trains, in a temporary folder, the two models the issue's target names (a 500-tree depth-7
XGBoost random forest, num_parallel_tree=500, and a 200-tree depth-10 XGBoost regression), plus
LightGBM models of the same shape, on fetch-free synthetic data. Every tool explains the same
rows of the same model in this run, one thread each; embex is timed by
`embex bench explain-trees --threads 1` (and --threads 2 for the batch figure). Each library
timing is the best of three runs. The agreement of embex's attributions with each library's
(max |difference| / max |attribution|) is printed beside the times. Prints a markdown table.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import lightgbm as lgb
import numpy as np
import shap
import xgboost as xgb
from sklearn import datasets


def best_of(n, f):
    best = float("inf")
    out = None
    for _ in range(n):
        t = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t)
    return best, out


def write_csv(path, X):
    with open(path, "w") as f:
        f.write(",".join(f"f{i}" for i in range(X.shape[1])) + "\n")
        for row in X:
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def embex_bench(embex, model, data, out, threads, seconds, algorithm="fast"):
    r = subprocess.run([embex, "bench", "explain-trees", "--model", model, "--data", data, "--out", out,
                        "--threads", str(threads), "--seconds", str(seconds), "--algorithm", algorithm],
                       capture_output=True, text=True, check=True)
    last = r.stdout.strip().splitlines()[-1]
    assert last.startswith("us_per_row="), r.stdout
    return float(last.split("=")[1])


def read_phi(path, k, f):
    a = np.loadtxt(path, delimiter=",", skiprows=1)
    return a[:, 4:].reshape(-1, k, f)


def rel_err(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--embex", default=os.path.join(os.path.dirname(__file__), "..", "target", "release", "embex"))
    ap.add_argument("--rows", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="embex-bench-")
    rows = args.rows

    Xc, yc = datasets.make_classification(n_samples=6000, n_features=20, n_informative=12, random_state=0)
    Xr, yr = datasets.make_friedman1(n_samples=6000, n_features=20, noise=1.0, random_state=0)
    Xc = Xc.astype(np.float32).astype(np.float64)
    Xr = Xr.astype(np.float32).astype(np.float64)

    configs = [
        ("forest 500 x depth 7", Xc, yc,
         dict(objective="binary:logistic", max_depth=7, eta=1.0, num_parallel_tree=500, subsample=0.8,
              colsample_bynode=0.8, reg_lambda=1e-5, nthread=1, seed=0), 1,
         dict(objective="binary", boosting="rf", num_leaves=128, max_depth=7, bagging_fraction=0.8, bagging_freq=1,
              feature_fraction_bynode=0.8, num_threads=1, verbose=-1, seed=0), 500),
        ("regression 200 x depth 10", Xr, yr,
         dict(objective="reg:squarederror", max_depth=10, eta=0.1, nthread=1, seed=0), 200,
         dict(objective="regression", num_leaves=1024, max_depth=10, learning_rate=0.1, min_data_in_leaf=2,
              num_threads=1, verbose=-1, seed=0), 200),
    ]
    lines = ["| model | tool | us/row (1 thread) | embex speed-up | max error vs tool |",
             "|---|---|---:|---:|---:|"]
    for name, X, y, xp, rounds, lp, lrounds in configs:
        Xe = X[-rows:]
        data = os.path.join(tmp, "data.csv")
        write_csv(data, Xe)
        f = X.shape[1]
        # XGBoost
        bst = xgb.train(xp, xgb.DMatrix(X[:-rows], label=y[:-rows]), num_boost_round=rounds)
        mpath = os.path.join(tmp, "xgb.json")
        bst.save_model(mpath)
        depth = max(int(l.split(":")[0].count("\t")) for t in bst.get_dump() for l in t.splitlines())
        de = xgb.DMatrix(Xe)
        t_xgb, c = best_of(3, lambda: bst.predict(de, pred_contribs=True))
        ex = shap.TreeExplainer(bst)
        t_shap, sv = best_of(3, lambda: ex.shap_values(Xe, check_additivity=False))
        out = os.path.join(tmp, "phi.csv")
        e1 = embex_bench(args.embex, mpath, data, out, 1, args.seconds)
        phi = read_phi(out, 1, f)[:, 0, :]
        e2 = embex_bench(args.embex, mpath, data, out, 2, args.seconds)
        ec = embex_bench(args.embex, mpath, data, out, 1, args.seconds, "classic")
        cphi = read_phi(out, 1, f)[:, 0, :]
        ntrees = len(bst.get_dump())
        label = f"XGBoost {name} ({ntrees} trees, depth {depth})"
        lines.append(f"| {label} | embex (1 thread) | {e1:.1f} | 1.0x | |")
        lines.append(f"| {label} | embex (2 threads, rayon) | {e2:.1f} | {e1 / e2:.1f}x vs 1 thread | |")
        lines.append(f"| {label} | embex --algorithm classic (1 thread) | {ec:.1f} | {ec / e1:.1f}x | "
                     f"{rel_err(cphi, c[:, :-1]):.1e} |")
        lines.append(f"| {label} | xgboost {xgb.__version__} pred_contribs nthread=1 | {t_xgb / rows * 1e6:.1f} | "
                     f"{t_xgb / rows * 1e6 / e1:.1f}x | {rel_err(phi, c[:, :-1]):.1e} |")
        lines.append(f"| {label} | shap {shap.__version__} TreeExplainer | {t_shap / rows * 1e6:.1f} | "
                     f"{t_shap / rows * 1e6 / e1:.1f}x | {rel_err(phi, np.asarray(sv)):.1e} |")
        # LightGBM, same shape
        lb = lgb.train(lp, lgb.Dataset(X[:-rows], label=y[:-rows]), num_boost_round=lrounds)
        lpath = os.path.join(tmp, "lgb.txt")
        lb.save_model(lpath)
        t_lgb, lc = best_of(3, lambda: lb.predict(Xe, pred_contrib=True, num_threads=1))
        e3 = embex_bench(args.embex, lpath, data, out, 1, args.seconds)
        lphi = read_phi(out, 1, f)[:, 0, :]
        lc = np.asarray(lc)[:, :-1]
        if lp.get("boosting") == "rf":
            lc = lc / lb.num_trees()  # LightGBM's pred_contrib is not averaged (see tree_fixtures.py)
        llabel = f"LightGBM {name} ({lb.num_trees()} trees)"
        lines.append(f"| {llabel} | embex (1 thread) | {e3:.1f} | 1.0x | |")
        lines.append(f"| {llabel} | lightgbm {lgb.__version__} pred_contrib num_threads=1 | "
                     f"{t_lgb / rows * 1e6:.1f} | {t_lgb / rows * 1e6 / e3:.1f}x | {rel_err(lphi, lc):.1e} |")
        print(f"done: {name}", file=sys.stderr)
    print(f"{rows} rows, {os.cpu_count()} cores; library times best of 3, embex mean over >= {args.seconds} s")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
