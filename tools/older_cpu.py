#!/usr/bin/env python3
"""Checks that the installed embexplain runs on an older x86-64 CPU, with the same bits.

    python tools/older_cpu.py [--embex target/debug/embex] [--qemu qemu-x86_64] [--cpu Nehalem]

Run by the interpreter of the environment the wheel is installed into (`cargo xtask test` runs
it after the pytest suite). The check runs twice: natively (the kernels at the best level this
CPU has) and under Debian's qemu-user as an older CPU (`qemu-x86_64 -cpu Nehalem`: SSE4.2, no
AVX, so the baseline kernels). Each run explains fixtures against the reference values
committed with them (made by shap, see tools/; the project's tolerance): DeepExplainer and
ExactExplainer on the CartPole PPO actor, DeepExplainer on the trained LunarLander DQN,
TreeExplainer on an XGBoost forest, and prints a digest of every value it computed. The two
runs' digests must be equal: every level computes the same bits. With `--embex`, the CLI the
same way: DeepSHAP, integrated gradients and exact Shapley values of the CartPole actor, DeepSHAP
of the DQN, TreeSHAP of the forest, every output file byte for byte the native run's; `bench`
reports `level=baseline` as the older CPU, and `EMBEX_LEVEL=v3` there is a one-line error, not
an illegal instruction. Exits non-zero if anything differs or fails.
"""

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[1]

CHECK = r"""
import hashlib, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
import embexplain
from conftest import FIXTURES, assert_close_to_reference, read_expected, read_table

digest = hashlib.sha256()
def check(got, want, what):
    got = np.ascontiguousarray(got, dtype=np.float32)
    assert_close_to_reference(got.reshape(want.shape), want, what)
    digest.update(got.tobytes())

for case in ["cartpole_ppo", "lunarlander_dqn_trained"]:
    d = FIXTURES / "mlp" / case
    _, bg = read_table(d / "background.csv")
    _, x = read_table(d / "inputs.csv")
    x = x[:8]
    want, _, _ = read_expected(d / "deepshap.csv")
    check(embexplain.DeepExplainer(str(d / "model.safetensors"), bg).shap_values(x), want[:8], case + " deepshap")
d = FIXTURES / "mlp" / "cartpole_ppo"
_, bg = read_table(d / "background.csv")
_, x = read_table(d / "inputs.csv")
want, _, _ = read_expected(d / "exact.csv")
check(embexplain.ExactExplainer(str(d / "model.safetensors"), bg).shap_values(x), want, "cartpole_ppo exact")
t = FIXTURES / "trees" / "xgb_forest"
_, xt = read_table(t / "data.csv")
want, _, _ = read_expected(t / "expected.csv")
check(embexplain.TreeExplainer(str(t / "model.json")).shap_values(xt), want, "xgb_forest treeshap")
print("digest", digest.hexdigest())
"""


def cli_commands(out):
    """The CLI's fixture commands (`out` the output file)."""
    f = REPO / "fixtures"
    cmds = []
    for case, methods in [("cartpole_ppo", ["deepshap", "ig", "exact"]), ("lunarlander_dqn_trained", ["deepshap"])]:
        d = f / "mlp" / case
        for m in methods:
            cmds.append(["explain-mlp", "--model", d / "model.safetensors", "--background", d / "background.csv",
                         "--data", d / "inputs.csv", "--method", m, "--out", out])
    t = f / "trees" / "xgb_forest"
    cmds.append(["explain-trees", "--model", t / "model.json", "--data", t / "data.csv", "--out", out])
    return [[str(a) for a in c] for c in cmds]


def check_cli(embex, older):
    """The CLI's outputs natively and as the older CPU (`older`: the emulator's command)."""
    with tempfile.TemporaryDirectory(prefix="embex-older-cpu-") as tmp:
        out = os.path.join(tmp, "out.csv")
        for cmd in cli_commands(out):
            got = []
            for prefix in [[], older]:
                r = subprocess.run(prefix + [embex] + cmd, capture_output=True, text=True)
                if r.returncode != 0:
                    print(f"older_cpu: {' '.join(prefix + cmd[:1])}: exit {r.returncode}: {r.stderr.strip()}",
                          file=sys.stderr)
                    return False
                got.append(pathlib.Path(out).read_bytes())
                os.remove(out)
            if got[0] != got[1]:
                print(f"older_cpu: {' '.join(cmd[:2] + cmd[-3:-2])}: the older CPU's output differs", file=sys.stderr)
                return False
            what = [cmd[0], pathlib.Path(cmd[2]).parent.name] + ([cmd[-3]] if cmd[0] == "explain-mlp" else [])
            print(f"older_cpu: embex {' '.join(what)}: {len(got[0])} bytes, the same as the older CPU")
        bench = ["bench"] + cli_commands(out)[-1] + ["--threads", "1", "--seconds", "0"]
        r = subprocess.run(older + [embex] + bench, capture_output=True, text=True)
        if r.returncode != 0 or " level=baseline " not in r.stdout:
            print(f"older_cpu: bench as the older CPU did not run the baseline level: {r.stdout}{r.stderr}",
                  file=sys.stderr)
            return False
        os.remove(out)
        r = subprocess.run(older + [embex] + cli_commands(out)[-1], capture_output=True, text=True,
                           env=dict(os.environ, EMBEX_LEVEL="v3"))
        lines = r.stderr.strip().splitlines()
        if r.returncode == 0 or len(lines) != 1 or "lacks" not in lines[0] or os.path.exists(out):
            print(f"older_cpu: EMBEX_LEVEL=v3 as the older CPU: exit {r.returncode}, stderr {r.stderr!r}",
                  file=sys.stderr)
            return False
        print(f"older_cpu: EMBEX_LEVEL=v3 as the older CPU: {lines[0]}")
    return True


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--embex", help="also check this embex binary (the CLI)")
    p.add_argument("--qemu", default="qemu-x86_64", help="Debian's qemu-user emulator for x86-64")
    p.add_argument("--cpu", default="Nehalem", help="the older CPU it emulates (default: Nehalem, no AVX)")
    args = p.parse_args(argv)
    tests = str(REPO / "python" / "tests")
    runs = {}
    for name, prefix in [("native", []), (f"{args.qemu} -cpu {args.cpu}", [args.qemu, "-cpu", args.cpu])]:
        cmd = prefix + [sys.executable, "-c", CHECK, tests]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            print(f"older_cpu: {name}: exit {out.returncode}\n{out.stderr.strip()}", file=sys.stderr)
            return 1
        runs[name] = out.stdout.strip().splitlines()[-1]
        print(f"older_cpu: {name}: {runs[name]}")
    if len(set(runs.values())) != 1:
        print("older_cpu: the runs computed different bits", file=sys.stderr)
        return 1
    if args.embex and not check_cli(args.embex, [args.qemu, "-cpu", args.cpu]):
        return 1
    print(f"older_cpu: ok, the same bits natively and as {args.cpu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
