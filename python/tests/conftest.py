"""Shared helpers: the repository's fixtures (made by the reference tools, see tools/) and
their expected attributions."""

import csv
import os
import pathlib

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = REPO / "fixtures"


def read_table(path):
    """A numeric CSV (header of names; empty or nan = missing) as (names, float64 array)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    names = [n.strip() for n in rows[0]]
    vals = [[float(c) if c.strip() and c.strip().lower() != "nan" else np.nan for c in r] for r in rows[1:]]
    return names, np.array(vals, dtype=np.float64).reshape(len(vals), len(names))


def read_expected(path):
    """An attribution CSV (`row,output,base_value,prediction,<features>`) as phi (rows,
    features, outputs), base (rows, outputs), prediction (rows, outputs)."""
    names, t = read_table(path)
    rows = int(t[:, 0].max()) + 1
    outs = int(t[:, 1].max()) + 1
    f = len(names) - 4
    phi = np.zeros((rows, f, outs))
    base = np.zeros((rows, outs))
    pred = np.zeros((rows, outs))
    for line in t:
        r, o = int(line[0]), int(line[1])
        base[r, o], pred[r, o] = line[2], line[3]
        phi[r, :, o] = line[4:]
    return phi, base, pred


def assert_close_to_reference(got, want, what, rel=1e-4):
    """Within `rel` of the largest reference attribution (the project's tolerance)."""
    got, want = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    assert got.shape == want.shape, f"{what}: shape {got.shape}, reference {want.shape}"
    scale = max(float(np.abs(want).max()), 1e-12)
    err = float(np.abs(got - want).max()) / scale
    assert err <= rel, f"{what}: max error {err:.3e} of the largest attribution (allowed {rel:g})"


@pytest.fixture
def embex_bin():
    path = os.environ.get("EMBEX_BIN")
    if not path:
        pytest.fail("EMBEX_BIN is not set: run the tests with `cargo xtask test`, or set it to target/release/embex")
    return path
