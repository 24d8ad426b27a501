"""Time TreeSHAP: embex vs XGBoost pred_contribs, LightGBM pred_contrib, shap.TreeExplainer.

Run: python tools/bench_trees.py [--embex target/release/embex] [--rows 200] [--runs 5] [--passes 3]

Trains, in a temporary folder, the two models the issue's target names (a 500-tree depth-7
XGBoost random forest, num_parallel_tree=500, and a 200-tree depth-10 XGBoost regression), plus
LightGBM models of the same shape, on fetch-free synthetic data. Every tool explains the same
rows of the same model, one thread each; embex is timed by `embex bench explain-trees --threads
1 --seconds 0` (and --threads 2 for the batch figure, --algorithm classic beside it). Per run the
tools take turns pass after pass (tools/bench_common.py), so a slow period of the machine hits
each of them; each tool's figure is its median pass, and a ratio is formed per run. The table
gives each tool's median over the runs and each ratio's median (min-max) over the runs, and the
agreement of embex's attributions with each library's (max |difference| / max |attribution|).
"""

import argparse
import os
import statistics
import sys
import tempfile

import lightgbm as lgb
import numpy as np
import shap
import xgboost as xgb
from sklearn import datasets

from bench_common import embex_pass, fmt_spread, interleaved, timed_pass


def embex_cmd(embex, model, data, out, threads, algorithm="fast"):
    return [embex, "bench", "explain-trees", "--model", model, "--data", data, "--out", out,
            "--threads", str(threads), "--seconds", "0", "--algorithm", algorithm]


def write_csv(path, X):
    with open(path, "w") as f:
        f.write(",".join(f"f{i}" for i in range(X.shape[1])) + "\n")
        for row in X:
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def read_phi(path, k, f):
    a = np.loadtxt(path, delimiter=",", skiprows=1)
    return a[:, 4:].reshape(-1, k, f)


def rel_err(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))


def models():
    """The benchmark's models: (name, X, y, XGBoost params, rounds, LightGBM params, rounds)."""
    Xc, yc = datasets.make_classification(n_samples=6000, n_features=20, n_informative=12, random_state=0)
    Xr, yr = datasets.make_friedman1(n_samples=6000, n_features=20, noise=1.0, random_state=0)
    Xc = Xc.astype(np.float32).astype(np.float64)
    Xr = Xr.astype(np.float32).astype(np.float64)

    return [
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--embex", default=os.path.join(os.path.dirname(__file__), "..", "target", "release", "embex"))
    ap.add_argument("--rows", type=int, default=200)
    ap.add_argument("--runs", type=int, default=5, help="runs; each ratio's min, median and max over them")
    ap.add_argument("--passes", type=int, default=3, help="passes of each tool per run (their median)")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="embex-bench-")
    rows = args.rows

    configs = models()
    lines = ["| model | tool | us/row (median of runs) | tool time / embex time, median (min-max) of runs "
             "| max error vs tool |",
             "|---|---|---:|---:|---:|"]
    for name, X, y, xp, rounds, lp, lrounds in configs:
        Xe = X[-rows:]
        data = os.path.join(tmp, "data.csv")
        write_csv(data, Xe)
        f = X.shape[1]
        out = os.path.join(tmp, "phi.csv")
        bst = xgb.train(xp, xgb.DMatrix(X[:-rows], label=y[:-rows]), num_boost_round=rounds)
        mpath = os.path.join(tmp, "xgb.json")
        bst.save_model(mpath)
        depth = max(int(l.split(":")[0].count("\t")) for t in bst.get_dump() for l in t.splitlines())
        de = xgb.DMatrix(Xe)
        ex = shap.TreeExplainer(bst)
        lb = lgb.train(lp, lgb.Dataset(X[:-rows], label=y[:-rows]), num_boost_round=lrounds)
        lpath = os.path.join(tmp, "lgb.txt")
        lb.save_model(lpath)

        # Agreement, once: each tool's attributions beside embex's.
        c = bst.predict(de, pred_contribs=True)
        sv = np.asarray(ex.shap_values(Xe, check_additivity=False))
        embex_pass(embex_cmd(args.embex, mpath, data, out, 1))
        phi = read_phi(out, 1, f)[:, 0, :]
        embex_pass(embex_cmd(args.embex, mpath, data, out, 1, "classic"))
        cphi = read_phi(out, 1, f)[:, 0, :]
        lc = np.asarray(lb.predict(Xe, pred_contrib=True, num_threads=1))[:, :-1]
        if lp.get("boosting") == "rf":
            lc = lc / lb.num_trees()  # LightGBM's pred_contrib is not averaged (see tree_fixtures.py)
        embex_pass(embex_cmd(args.embex, lpath, data, out, 1))
        lphi = read_phi(out, 1, f)[:, 0, :]

        sides = {
            "embex": lambda: embex_pass(embex_cmd(args.embex, mpath, data, out, 1)),
            "xgboost": lambda: timed_pass(lambda: bst.predict(de, pred_contribs=True), rows),
            "embex2": lambda: embex_pass(embex_cmd(args.embex, mpath, data, out, 2)),
            "shap": lambda: timed_pass(lambda: ex.shap_values(Xe, check_additivity=False), rows),
            "classic": lambda: embex_pass(embex_cmd(args.embex, mpath, data, out, 1, "classic")),
            "embex_lgb": lambda: embex_pass(embex_cmd(args.embex, lpath, data, out, 1)),
            "lightgbm": lambda: timed_pass(lambda: lb.predict(Xe, pred_contrib=True, num_threads=1), rows),
        }
        runs = []
        for r in range(args.runs):
            runs.append(interleaved(sides, args.passes))
            print(f"{name}: run {r + 1}/{args.runs}", file=sys.stderr, flush=True)

        def med(tool):
            return statistics.median(run[tool] for run in runs)

        def ratio(a, b):
            return fmt_spread([run[a] / run[b] for run in runs])

        ntrees = len(bst.get_dump())
        label = f"XGBoost {name} ({ntrees} trees, depth {depth})"
        lines.append(f"| {label} | embex (1 thread) | {med('embex'):.1f} | 1.0x | |")
        lines.append(f"| {label} | embex (2 threads, rayon) | {med('embex2'):.1f} | "
                     f"{ratio('embex', 'embex2')} = 1-thread / 2-thread | |")
        lines.append(f"| {label} | embex --algorithm classic (1 thread) | {med('classic'):.1f} | "
                     f"{ratio('classic', 'embex')} | {rel_err(cphi, c[:, :-1]):.1e} |")
        lines.append(f"| {label} | xgboost {xgb.__version__} pred_contribs nthread=1 | {med('xgboost'):.1f} | "
                     f"{ratio('xgboost', 'embex')} | {rel_err(phi, c[:, :-1]):.1e} |")
        lines.append(f"| {label} | shap {shap.__version__} TreeExplainer | {med('shap'):.1f} | "
                     f"{ratio('shap', 'embex')} | {rel_err(phi, sv):.1e} |")
        llabel = f"LightGBM {name} ({lb.num_trees()} trees)"
        lines.append(f"| {llabel} | embex (1 thread) | {med('embex_lgb'):.1f} | 1.0x | |")
        lines.append(f"| {llabel} | lightgbm {lgb.__version__} pred_contrib num_threads=1 | "
                     f"{med('lightgbm'):.1f} | {ratio('lightgbm', 'embex_lgb')} | {rel_err(lphi, lc):.1e} |")
        print(f"done: {name}", file=sys.stderr)
    print(f"{rows} rows, {os.cpu_count()} cores; {args.runs} runs of {args.passes} interleaved passes per tool")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
