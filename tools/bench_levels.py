"""Time embex's kernels at every CPU level this machine has (EMBEX_LEVEL), interleaved.

Run: python tools/bench_levels.py [--embex target/release/embex] [--runs 5] [--passes 3]

The portable build (x86-64 baseline, what users get) chooses its kernels at run time; this
measures what each level gives on the same work, one thread: DeepSHAP of the trained policies
(SB3 PPO CartPole, the LunarLander DQN trained to a return >= 200, SAC Pendulum), integrated
gradients of the CartPole actor, and TreeSHAP of the two XGBoost models of tools/bench_trees.py
(trained here the same way). Per run the levels take turns pass after pass
(tools/bench_common.py); each level's figure is its median pass, the speed-up over the baseline
level is formed per run, and the table gives the median (min-max) over the runs.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile

from bench_common import embex_pass, fmt_spread, interleaved

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def levels(embex):
    """The levels this CPU runs, from `embex bench`'s level line at each one."""
    found = []
    d = os.path.join(REPO, "fixtures", "mlp", "cartpole_ppo")
    for level in ["baseline", "v3", "v4"]:
        out = subprocess.run(
            [embex, "bench", "explain-mlp", "--model", os.path.join(d, "model.safetensors"),
             "--background", os.path.join(d, "background.csv"), "--data", os.path.join(d, "inputs.csv"),
             "--threads", "1", "--seconds", "0", "--warmup", "0", "--out", os.devnull],
            capture_output=True, text=True, env=dict(os.environ, EMBEX_LEVEL=level))  # fmt: skip
        if out.returncode == 0:
            found.append(level)
    return found


def mlp_cases():
    for case, method in [("mlp/cartpole_ppo", "deepshap"), ("mlp/lunarlander_dqn_trained", "deepshap"),
                         ("sb3/sac_pendulum", "deepshap"), ("mlp/cartpole_ppo", "ig")]:
        d = os.path.join(REPO, "fixtures", case)
        model = os.path.join(d, "model.zip" if case.startswith("sb3") else "model.safetensors")
        yield f"{case.split('/')[1]} {method}", ["explain-mlp", "--model", model,
                                                  "--background", os.path.join(d, "background.csv"),
                                                  "--data", os.path.join(d, "inputs.csv"), "--method", method]


def tree_cases(tmp, rows):
    import numpy as np
    import xgboost as xgb

    from bench_trees import models, write_csv

    for k, (name, X, y, xp, rounds, _, _) in enumerate(models()):
        bst = xgb.train(xp, xgb.DMatrix(X[:-rows], label=y[:-rows]), num_boost_round=rounds)
        model, data = os.path.join(tmp, f"xgb{k}.json"), os.path.join(tmp, f"data{k}.csv")
        bst.save_model(model)
        write_csv(data, np.asarray(X[-rows:]))
        yield f"XGBoost {name}", ["explain-trees", "--model", model, "--data", data]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--embex", default=os.path.join(REPO, "target", "release", "embex"))
    ap.add_argument("--rows", type=int, default=200, help="rows of the tree models' data")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--passes", type=int, default=3)
    args = ap.parse_args()
    have = levels(args.embex)
    if have[:1] != ["baseline"]:
        sys.exit(f"{args.embex}: does not run at the baseline level")
    lines = ["| case | " + " | ".join(f"{l} µs/row" for l in have) + " | "
             + " | ".join(f"{l} / baseline, median (min-max)" for l in have[1:]) + " |",
             "|---|" + "---:|" * (2 * len(have) - 1)]
    with tempfile.TemporaryDirectory(prefix="embex-levels-") as tmp:
        out = os.path.join(tmp, "phi.csv")
        cases = list(mlp_cases()) + list(tree_cases(tmp, args.rows))
        for name, cmd in cases:
            bench = [args.embex, "bench"] + cmd + ["--threads", "1", "--seconds", "0", "--out", out]

            def side(level, bench=bench):
                env = dict(os.environ, EMBEX_LEVEL=level)
                return lambda: embex_pass(bench, env)

            runs = []
            for r in range(args.runs):
                runs.append(interleaved({l: side(l) for l in have}, args.passes))
                print(f"{name}: run {r + 1}/{args.runs}", file=sys.stderr, flush=True)
            med = [statistics.median(run[l] for run in runs) for l in have]
            gains = [fmt_spread([run["baseline"] / run[l] for run in runs]) for l in have[1:]]
            lines.append(f"| {name} | " + " | ".join(f"{m:.1f}" for m in med) + " | " + " | ".join(gains) + " |")
    print(f"one thread; {args.runs} runs of {args.passes} interleaved passes per level")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
