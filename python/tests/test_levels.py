"""The CPU levels from Python: every level this CPU runs gives the same bits, and a bad
EMBEX_LEVEL is a ValueError with the CLI's line (the level is chosen once per process, so each
case runs in a fresh interpreter)."""

import json
import os
import subprocess
import sys

import embexplain
import pytest

RUN = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
import embexplain
from conftest import FIXTURES, read_table
d = FIXTURES / "mlp" / "cartpole_ppo"
_, bg = read_table(d / "background.csv")
_, x = read_table(d / "inputs.csv")
deep = embexplain.DeepExplainer(str(d / "model.safetensors"), bg).shap_values(x)
t = FIXTURES / "trees" / "xgb_forest"
_, xt = read_table(t / "data.csv")
tree = embexplain.TreeExplainer(str(t / "model.json")).shap_values(xt)
print(json.dumps({"level": embexplain.cpu_level(), "deep": np.asarray(deep, np.float32).tobytes().hex(),
                  "tree": np.asarray(tree, np.float32).tobytes().hex()}))
"""


def run(level):
    env = dict(os.environ, EMBEX_LEVEL=level)
    tests = os.path.dirname(os.path.abspath(__file__))
    return subprocess.run([sys.executable, "-c", RUN, tests], capture_output=True, text=True, env=env)


def test_levels_are_cumulative_and_named():
    levels = embexplain.cpu_levels()
    assert levels == ["baseline", "v3", "v4"][: len(levels)]
    assert embexplain.cpu_level() in levels


def test_every_level_gives_the_same_bits():
    runs = {}
    for level in embexplain.cpu_levels():
        out = run(level)
        assert out.returncode == 0, out.stderr
        runs[level] = json.loads(out.stdout)
        assert runs[level]["level"] == level
    want = runs["baseline"]
    for level, got in runs.items():
        assert got["deep"] == want["deep"], f"DeepExplainer at {level}"
        assert got["tree"] == want["tree"], f"TreeExplainer at {level}"


@pytest.mark.parametrize("level", ["avx9000"] + [l for l in ["v3", "v4"] if l not in embexplain.cpu_levels()])
def test_a_bad_level_raises_the_cli_line(level):
    out = run(level)
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"ValueError: EMBEX_LEVEL={level}") or last.startswith(f'ValueError: EMBEX_LEVEL="{level}"'), last
