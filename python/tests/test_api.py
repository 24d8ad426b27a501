"""The package's contract beyond the numbers: errors are exceptions with the CLI's one line
(never a crash), the GIL is released while the core works, and read_records decodes the
demo's record frames as `embex decode` does."""

import json
import subprocess
import threading
import time

import numpy as np
import pytest
import torch

import embexplain
from conftest import FIXTURES, read_table

CARTPOLE = FIXTURES / "mlp" / "cartpole_ppo"


def _bg():
    return read_table(CARTPOLE / "background.csv")[1]


@pytest.mark.parametrize(
    "make,exc,text",
    [
        (lambda: embexplain.DeepExplainer("/no/such/model.safetensors", np.zeros((2, 4))), FileNotFoundError, "/no/such/model.safetensors: cannot read"),
        (lambda: embexplain.TreeExplainer("/no/such/model.json"), FileNotFoundError, "/no/such/model.json: cannot read"),
        (lambda: embexplain.TreeExplainer(str(CARTPOLE / "meta.json")), ValueError, "meta.json"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE / "background.csv"), np.zeros((2, 4))), ValueError, "background.csv"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE / "model.safetensors"), np.zeros((2, 5))), ValueError, f"background: 5 columns, but the model ({CARTPOLE / 'model.safetensors'}) takes 4 features"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE / "model.safetensors"), np.zeros((0, 4))), ValueError, "background: no rows"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE / "model.safetensors"), np.full((2, 4), np.nan)), ValueError, "missing or NaN"),
        (lambda: embexplain.DeepExplainer(torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.Softmax(dim=1)), np.zeros((2, 3))), ValueError, "module 1 (Softmax) is not supported"),
        (lambda: embexplain.DeepExplainer(torch.nn.Conv1d(1, 1, 1), np.zeros((2, 3))), ValueError, "not a model embex reads"),
        (lambda: embexplain.TreeExplainer(object()), ValueError, "not a model embex reads"),
        (lambda: embexplain.ExactExplainer(str(FIXTURES / "mlp" / "lunarlander_dqn" / "model.safetensors"), np.zeros((2, 8)), activation="relu").shap_values(np.zeros((1, 8))), None, None),
        (lambda: embexplain.IntegratedGradients(str(CARTPOLE / "model.safetensors")).attribute(np.zeros((1, 4))), ValueError, "pass target=<output index>"),
        (lambda: embexplain.IntegratedGradients(str(CARTPOLE / "model.safetensors")).attribute(np.zeros((1, 4)), target=5), ValueError, "target: expected an output index in 0..1"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE / "model.safetensors"), np.zeros((2, 4)), n_threads=-1), ValueError, "n_threads=-1"),
        (lambda: embexplain.TreeExplainer(str(FIXTURES / "trees" / "xgb_forest" / "model.json"), feature_perturbation="interventional"), ValueError, "needs data"),
    ],
)
def test_bad_input_raises_one_line(make, exc, text):
    if exc is None:  # a case that must work (8 features: exact Shapley is feasible)
        make()
        return
    with pytest.raises(exc) as info:
        make()
    msg = str(info.value)
    assert text in msg, msg
    assert "\n" not in msg, msg


def test_width_of_rows_is_checked():
    e = embexplain.DeepExplainer(str(CARTPOLE / "model.safetensors"), _bg())
    with pytest.raises(ValueError, match=r"X: 3 columns, but the model \(.*model.safetensors\) takes 4 features"):
        e.shap_values(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="line 2, column 'x1': value is missing or NaN"):
        e.shap_values(np.array([[0.0, np.nan, 0.0, 0.0]]))


def test_gil_is_released_while_the_core_works():
    """A Python thread keeps running while another thread is inside shap_values."""
    _, bg = read_table(FIXTURES / "mlp" / "lunarlander_dqn" / "background.csv")
    e = embexplain.DeepExplainer(str(FIXTURES / "mlp" / "lunarlander_dqn" / "model.safetensors"), bg, n_threads=1)
    x = np.repeat(bg, 20, axis=0)  # a call of a good fraction of a second
    span = {}

    def work():
        span["start"] = time.perf_counter()
        e.shap_values(x)
        span["end"] = time.perf_counter()

    ticks = []
    t = threading.Thread(target=work)
    t.start()
    while t.is_alive():
        ticks.append(time.perf_counter())
    t.join()
    inside = [s for s in ticks if span["start"] < s < span["end"]]
    # Holding the GIL, the loop would not run at all during the call (Python switches threads
    # only between bytecodes); released, it spins thousands of times.
    assert len(inside) > 1000, f"{len(inside)} iterations of the other thread during the call"


def test_concurrent_calls_from_threads_agree():
    e = embexplain.DeepExplainer(str(CARTPOLE / "model.safetensors"), _bg())
    x = np.random.default_rng(0).normal(size=(300, 4))
    want = e.shap_values(x)
    results = [None] * 4

    def work(i):
        results[i] = e.shap_values(x)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        np.testing.assert_array_equal(r, want)


@pytest.fixture(scope="module")
def demo_frames(tmp_path_factory, request):
    import os

    exe = os.environ.get("EMBEX_BIN")
    if not exe:
        pytest.fail("EMBEX_BIN is not set: run the tests with `cargo xtask test`, or set it to target/release/embex")
    out = tmp_path_factory.mktemp("demo")
    subprocess.run([exe, "demo", "cartpole", "--out", str(out)], check=True, capture_output=True)
    return exe, out / "explanations.frames"


def test_read_records_equals_embex_decode(demo_frames):
    exe, frames = demo_frames
    lines = subprocess.run([exe, "decode", str(frames)], check=True, capture_output=True, text=True).stdout.splitlines()
    want = [json.loads(line) for line in lines]
    names = ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"]
    table = embexplain.read_records(frames, feature_names=names)
    assert table.num_rows == len(want) > 0
    assert table.column_names[:4] == ["seq", "step", "method", "action"]
    assert table.column_names[-2:] == ["missing_before", "duplicate"]
    assert table.column_names[4:6] == ["output_0", "output_1"] and table.column_names[8:12] == names
    cols = table.to_pydict()
    for i, w in enumerate(want):
        assert cols["seq"][i] == w["seq"] and cols["step"][i] == w["step"] and cols["action"][i] == w["action"]
        assert cols["method"][i] == w["method"]
        for j, v in enumerate(w["outputs"]):
            assert np.float32(cols[f"output_{j}"][i]) == np.float32(v)
        assert np.float32(cols["base_value"][i]) == np.float32(w["base_value"])
        for k, v in enumerate(w["attributions"]):
            assert np.float32(cols[names[k]][i]) == np.float32(v)
    assert not any(cols["missing_before"]) and not any(cols["duplicate"])
    assert json.loads(table.schema.metadata[b"embex.missing"]) == []


def test_read_records_reports_lost_frames(demo_frames, tmp_path):
    _, frames = demo_frames
    data = frames.read_bytes()
    # Drop the frames of records 3 and 4: a COBS frame ends at each zero byte.
    ends = [i for i, b in enumerate(data) if b == 0]
    cut = data[: ends[2] + 1] + data[ends[4] + 1 :]
    damaged = tmp_path / "lost.frames"
    damaged.write_bytes(cut)
    with pytest.warns(UserWarning, match=r"missing sequence numbers: \[3, 4\]"):
        table = embexplain.read_records(damaged)
    cols = table.to_pydict()
    i = cols["seq"].index(5)
    assert cols["missing_before"][i] == 2 and sum(cols["missing_before"]) == 2
    assert json.loads(table.schema.metadata[b"embex.missing"]) == [3, 4]
    with pytest.raises(ValueError, match=r"lost.frames: 0 damaged frames, 0 trailing bytes; missing sequence numbers: \[3, 4\]"):
        embexplain.read_records(damaged, strict=True)


def test_read_records_equals_decode_parquet(demo_frames, tmp_path):
    """One implementation of the record columns: read_records' table is the one `embex decode
    --out records.parquet` writes."""
    import pyarrow.parquet as pq

    exe, frames = demo_frames
    out = tmp_path / "records.parquet"
    subprocess.run([exe, "decode", str(frames), "--out", str(out)], check=True, capture_output=True)
    want = pq.read_table(out)
    got = embexplain.read_records(frames)
    assert got.column_names == want.column_names
    assert got.schema.remove_metadata().equals(want.schema.remove_metadata())
    assert got.to_pydict() == want.to_pydict()
