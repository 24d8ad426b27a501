#!/usr/bin/env python3
"""Checks that the one abi3 wheel of python/ works on every CPython given (3.9 and later).

The wheel is built once (`pip wheel ./python`, maturin), then for each interpreter a fresh
virtual environment gets numpy, pytest (for the test helpers) and the wheel, and explains three
fixtures there against the reference values committed with them (made by shap, see tools/):
DeepExplainer and ExactExplainer on the CartPole PPO actor, TreeExplainer on a LightGBM model
with values at its thresholds. It also checks that a bad path raises the CLI's one line.

    python tools/check_abi3.py python3.9 python3.10 python3.12 python3.13
    python tools/check_abi3.py --installed target/python-venv/lib/python3.11/site-packages/embexplain python3.9

The pytest suite (python/tests, run by `cargo xtask test`) needs torch, shap and the tree
libraries, which do not all ship wheels for every CPython; this check needs numpy only.
Exits non-zero if any interpreter fails.
"""

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[1]

CHECK = r"""
import sys, platform
sys.path.insert(0, sys.argv[1])
import numpy as np
import embexplain
from conftest import FIXTURES, assert_close_to_reference, read_expected, read_table

d = FIXTURES / "mlp" / "cartpole_ppo"
_, bg = read_table(d / "background.csv")
_, x = read_table(d / "inputs.csv")
e = embexplain.DeepExplainer(str(d / "model.safetensors"), bg)
want, _, _ = read_expected(d / "deepshap.csv")
assert_close_to_reference(e.shap_values(x), want, "cartpole_ppo deepshap")
want, _, _ = read_expected(d / "exact.csv")
assert_close_to_reference(embexplain.ExactExplainer(str(d / "model.safetensors"), bg).shap_values(x), want, "exact")

t = FIXTURES / "trees" / "boundary_lgb_cancer"
_, xt = read_table(t / "data.csv")
want, _, _ = read_expected(t / "expected.csv")
got = embexplain.TreeExplainer(str(t / "model.txt")).shap_values(xt)
assert_close_to_reference(got.reshape(want.shape), want, "boundary_lgb_cancer treeshap")

try:
    embexplain.TreeExplainer("/no/such/model.json")
except FileNotFoundError as err:
    assert str(err).startswith("/no/such/model.json: cannot read"), str(err)
else:
    raise AssertionError("a missing model file did not raise")
print(f"ok: CPython {platform.python_version()}, numpy {np.__version__}, embexplain {embexplain.__version__}")
"""


def run(cmd, **kw):
    shown = ["<the check>" if a is CHECK else str(a) for a in cmd]
    print("+", " ".join(shown), flush=True)
    return subprocess.run(cmd, check=True, **kw)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("pythons", nargs="+", help="interpreters to check, e.g. python3.9")
    p.add_argument("--wheel", help="a wheel already built (default: build one from ./python)")
    p.add_argument(
        "--installed",
        metavar="DIR",
        help="instead of a wheel, an installed embexplain package directory (site-packages/embexplain), "
        "put on PYTHONPATH: the very .so another interpreter already runs",
    )
    args = p.parse_args(argv)
    failed = []
    with tempfile.TemporaryDirectory(prefix="embex-abi3-") as tmp:
        tmp = pathlib.Path(tmp)
        wheel, env = args.wheel, None
        if args.installed:
            pkg = tmp / "pkg"
            shutil.copytree(args.installed, pkg / "embexplain", ignore=shutil.ignore_patterns("__pycache__"))
            env = dict(os.environ, PYTHONPATH=str(pkg))
            print(f"package: {args.installed}")
        elif wheel is None:
            run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", tmp / "wheels", REPO / "python"])
            wheel = str(next((tmp / "wheels").glob("embexplain-*.whl")))
        if wheel:
            print(f"wheel: {pathlib.Path(wheel).name}")
        for i, py in enumerate(args.pythons):
            venv = tmp / f"venv{i}"
            try:
                run([py, "-m", "venv", venv])
                pip = [venv / "bin" / "python", "-m", "pip", "install", "-q", "--disable-pip-version-check"]
                run(pip + ["numpy", "pytest"] + ([wheel] if wheel else []))
                run([venv / "bin" / "python", "-c", CHECK, REPO / "python" / "tests"], cwd=tmp, env=env)
            except (subprocess.CalledProcessError, FileNotFoundError) as err:
                print(f"FAILED: {py}: {err}", file=sys.stderr)
                failed.append(py)
    if failed:
        print(f"failed on: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
