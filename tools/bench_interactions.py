"""Time TreeSHAP interaction values: embex vs XGBoost pred_interactions and shap.

Run: python tools/bench_interactions.py [--embex target/release/embex] [--rows 10] [--runs 5] [--passes 3]

The 500-tree depth-7 XGBoost random forest of tools/bench_trees.py (same data, same
parameters), one thread each: embex by `embex bench explain-trees --interactions --threads 1
--seconds 0`, XGBoost by `Booster.predict(pred_interactions=True)` with nthread=1, shap by
`TreeExplainer.shap_interaction_values`. Passes are interleaved per run (tools/bench_common.py);
each ratio's median (min-max) over the runs is printed, with the agreement of embex's values with
each tool's (max |difference| / max |value|).
"""

import argparse
import os
import statistics
import sys
import tempfile

import numpy as np
import shap
import xgboost as xgb

from bench_common import embex_pass, fmt_spread, interleaved, timed_pass
from bench_trees import models, write_csv


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--embex", default=os.path.join(os.path.dirname(__file__), "..", "target", "release", "embex"))
    ap.add_argument("--rows", type=int, default=10)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--passes", type=int, default=3)
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="embex-bench-interactions-")
    name, X, y, xp, rounds, _, _ = models()[0]
    rows = args.rows
    Xe = X[-rows:]
    data, out, mpath = (os.path.join(tmp, f) for f in ("data.csv", "phi.csv", "xgb.json"))
    write_csv(data, Xe)
    bst = xgb.train(xp, xgb.DMatrix(X[:-rows], label=y[:-rows]), num_boost_round=rounds)
    bst.save_model(mpath)
    de = xgb.DMatrix(Xe)
    ex = shap.TreeExplainer(bst)
    f = X.shape[1]
    cmd = [args.embex, "bench", "explain-trees", "--model", mpath, "--data", data, "--out", out,
           "--interactions", "--threads", "1", "--seconds", "0"]

    embex_pass(cmd)
    mine = np.loadtxt(out, delimiter=",", skiprows=1, usecols=range(3, 3 + f)).reshape(rows, f, f)
    ref = bst.predict(de, pred_interactions=True)[:, :-1, :-1]
    sv = np.asarray(ex.shap_interaction_values(Xe))

    def err(a, b):
        return float(np.abs(a - b).max() / np.abs(b).max())

    sides = {
        "embex": lambda: embex_pass(cmd),
        "xgboost": lambda: timed_pass(lambda: bst.predict(de, pred_interactions=True), rows),
        "shap": lambda: timed_pass(lambda: ex.shap_interaction_values(Xe), rows),
    }
    runs = []
    for r in range(args.runs):
        runs.append(interleaved(sides, args.passes))
        print(f"run {r + 1}/{args.runs}", file=sys.stderr, flush=True)

    def med(tool):
        return statistics.median(run[tool] for run in runs)

    def ratio(a):
        return fmt_spread([run[a] / run["embex"] for run in runs])

    label = f"XGBoost {name} ({len(bst.get_dump())} trees), {f} features"
    print(f"{rows} rows, {os.cpu_count()} cores; {args.runs} runs of {args.passes} interleaved passes per tool")
    print("| model | tool | us/row (median of runs) | tool time / embex time, median (min-max) | max error vs tool |")
    print("|---|---|---:|---:|---:|")
    print(f"| {label} | embex --interactions (1 thread) | {med('embex'):.0f} | 1.0x | |")
    print(f"| {label} | xgboost {xgb.__version__} pred_interactions nthread=1 | {med('xgboost'):.0f} | "
          f"{ratio('xgboost')} | {err(mine, ref):.1e} |")
    print(f"| {label} | shap {shap.__version__} shap_interaction_values | {med('shap'):.0f} | "
          f"{ratio('shap')} | {err(mine, sv):.1e} |")


if __name__ == "__main__":
    main()
