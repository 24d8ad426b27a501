"""`embex ... --out X.parquet` read with pyarrow equals the CSV / JSON-lines output.

Runs the `embex` binary named by the environment variable EMBEX_BIN (for example
`EMBEX_BIN=target/release/embex pytest python/tests/test_parquet_cli.py`) on the repository's
fixtures. Every f32 is compared bit for bit: the CSV's and JSON's numbers are the shortest
decimals that round-trip to the f32 embex computed, so parsing them to the nearest float64
(Python's `float`, correctly rounded) and casting to float32 gives back that f32.
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "fixtures"
TOP_K = 3


@pytest.fixture(scope="session")
def embex():
    binary = os.environ.get("EMBEX_BIN")
    if not binary:
        pytest.fail(
            "EMBEX_BIN is not set: point it at the embex binary, e.g. "
            "EMBEX_BIN=target/release/embex (cargo build --release -p embex-host-sim)",
            pytrace=False,
        )
    if not Path(binary).is_file():
        pytest.fail(f"EMBEX_BIN={binary} is not a file", pytrace=False)

    def run(*args, check=True):
        p = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
        if check:
            assert p.returncode == 0, f"embex {' '.join(map(str, args))}: {p.stderr}"
        return p

    return run


def same_f32(a, b):
    """Bit-for-bit equality of float32 arrays (any NaN equals any NaN)."""
    a, b = np.asarray(a, dtype=np.float32), np.asarray(b, dtype=np.float32)
    both_nan = np.isnan(a) & np.isnan(b)
    return a.shape == b.shape and bool(np.all((a.view(np.uint32) == b.view(np.uint32)) | both_nan))


def assert_same_attributions(csv_path, parquet_path):
    csv = pd.read_csv(csv_path, dtype=str, keep_default_na=False)
    table = pq.read_table(parquet_path)
    assert table.column_names == list(csv.columns)
    assert table.column_names[:4] == ["row", "output", "base_value", "prediction"]
    assert table.num_rows == len(csv)
    for i, field in enumerate(table.schema):
        assert field.type == (pa.int64() if i < 2 else pa.float32()), field
        assert not field.nullable, field
        col = table.column(field.name).to_numpy()
        if i < 2:
            np.testing.assert_array_equal(col, csv[field.name].map(int).to_numpy(np.int64))
        else:
            want = csv[field.name].map(float).to_numpy(np.float64).astype(np.float32)
            assert same_f32(col, want), field.name


def run_both(embex, tmp_path, command, args):
    csv, parquet = tmp_path / "phi.csv", tmp_path / "phi.parquet"
    for out in (csv, parquet):
        embex(*command, *args, "--out", out)
    assert_same_attributions(csv, parquet)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["phi.csv", "phi.parquet"]


TREE_CASES = [
    ("lgb_multiclass", "model.txt"),
    ("xgb17_binary_missing", "model.json"),
    ("sk_rf_iris", "model.json"),
    ("cb_multiclass", "model.json"),
]


@pytest.mark.parametrize("case,model", TREE_CASES)
@pytest.mark.parametrize("background", [False, True])
def test_explain_trees(embex, tmp_path, case, model, background):
    data = FIXTURES / "trees" / case / "data.csv"
    args = ["--model", FIXTURES / "trees" / case / model, "--data", data]
    if background:
        args += ["--background", data]
    run_both(embex, tmp_path, ["explain-trees"], args)


@pytest.mark.parametrize("method", ["deepshap", "ig", "grad", "exact"])
def test_explain_mlp(embex, tmp_path, method):
    d = FIXTURES / "mlp" / "random_relu"
    args = ["--model", d / "model.safetensors", "--background", d / "background.csv"]
    run_both(embex, tmp_path, ["explain-mlp"], args + ["--data", d / "inputs.csv", "--method", method])


def test_explain_mlp_sb3(embex, tmp_path):
    d = FIXTURES / "sb3" / "ppo_cartpole"
    args = ["--model", d / "model.zip", "--background", d / "background.csv", "--data", d / "inputs.csv"]
    run_both(embex, tmp_path, ["explain-mlp"], args)


def test_bench_trees(embex, tmp_path):
    d = FIXTURES / "trees" / "lgb_multiclass"
    args = ["--model", d / "model.txt", "--data", d / "data.csv", "--seconds", "0.01"]
    run_both(embex, tmp_path, ["bench", "explain-trees"], args)


def test_bad_out_dir_is_one_line_and_no_file(embex, tmp_path):
    d = FIXTURES / "trees" / "lgb_multiclass"
    out = tmp_path / "no" / "such" / "phi.parquet"
    args = ["--model", d / "model.txt", "--data", d / "data.csv", "--out", out]
    p = embex("explain-trees", *args, check=False)
    assert p.returncode != 0
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert str(out) in p.stderr and "cannot write" in p.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def record_columns(outputs, features):
    names = ["seq", "step", "method", "action"]
    names += [f"output_{j}" for j in range(outputs)] + ["base_value", "prediction"]
    names += [f"phi_{j}" for j in range(features)]
    for i in range(TOP_K):
        names += [f"top_{i}_feature", f"top_{i}_value"]
    return names + ["missing_before", "duplicate"]


def json_f32(values):
    """JSON numbers as float32; null (how JSON lines write NaN and infinities) as NaN."""
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64).astype(np.float32)


def check_decode(embex, tmp_path, frames, clean):
    jsonl, parquet = tmp_path / "records.jsonl", tmp_path / "records.parquet"
    reports = []
    for out in (jsonl, parquet):
        p = embex("decode", frames, "--out", out, check=False)
        assert (p.returncode == 0) == clean, p.stderr
        reports.append(p.stderr)
    assert reports[0] == reports[1]
    records = [json.loads(line) for line in jsonl.read_text().splitlines()]
    table = pq.read_table(parquet)
    k = max((len(r["outputs"]) for r in records), default=0)
    f = max((len(r["attributions"]) for r in records), default=0)
    assert table.column_names == record_columns(k, f)
    assert table.num_rows == len(records)
    schema = table.schema
    for name, ty in [("seq", pa.uint32()), ("step", pa.uint32()), ("action", pa.uint16()),
                     ("method", pa.string()), ("missing_before", pa.uint32()), ("duplicate", pa.bool_())]:
        assert schema.field(name).type == ty and not schema.field(name).nullable, name
    for name in ("seq", "step", "action", "method"):
        assert table.column(name).to_pylist() == [r[name] for r in records], name
    for name in ("base_value", "prediction"):
        values = table.column(name).to_numpy()
        assert same_f32(np.where(np.isfinite(values), values, np.nan), json_f32([r[name] for r in records]))
    for prefix, key, width in (("output_", "outputs", k), ("phi_", "attributions", f)):
        for j in range(width):
            col = table.column(f"{prefix}{j}")
            assert col.type == pa.float32() and schema.field(f"{prefix}{j}").nullable
            present = [len(r[key]) > j for r in records]
            assert col.is_valid().to_pylist() == present, f"{prefix}{j}: null beyond a record's values"
            got = col.filter(pa.array(present)).to_numpy(zero_copy_only=False)
            want = json_f32([r[key][j] for r in records if len(r[key]) > j])
            assert same_f32(np.where(np.isfinite(got), got, np.nan), want), f"{prefix}{j}"
    for i in range(TOP_K):
        feature, value = table.column(f"top_{i}_feature"), table.column(f"top_{i}_value")
        assert feature.type == pa.uint8()
        want = [r["top"][i] if len(r["top"]) > i else None for r in records]
        assert feature.to_pylist() == [None if t is None else t["feature"] for t in want]
        got = value.to_numpy(zero_copy_only=False).astype(np.float32)
        wanted = json_f32([np.nan if t is None else t["value"] for t in want])
        assert same_f32(np.where(np.isfinite(got), got, np.nan), wanted)
    return table


def test_decode_demo_frames(embex, tmp_path):
    demo = tmp_path / "demo"
    small = ["--episodes", "2", "--seed", "5", "--buffer", "16", "--steps", "40"]
    embex("demo", "cartpole", *small, "--out", demo)
    work = tmp_path / "clean"
    work.mkdir()
    table = check_decode(embex, work, demo / "explanations.frames", clean=True)
    assert table.column("missing_before").to_pylist() == [0] * table.num_rows
    assert table.column("duplicate").to_pylist() == [False] * table.num_rows

    # Sequence numbers 0..n in order: lose 2 and 3, repeat 9 after 10, swap 13 and 14.
    frames = [f + b"\0" for f in (demo / "explanations.frames").read_bytes().split(b"\0")[:-1]]
    order = [i for i in range(len(frames)) if i not in (2, 3)]
    order.insert(order.index(10) + 1, 9)
    a, b = order.index(13), order.index(14)
    order[a], order[b] = order[b], order[a]
    faulty = tmp_path / "faulty.frames"
    faulty.write_bytes(b"".join(frames[i] for i in order))
    work = tmp_path / "faulty"
    work.mkdir()
    table = check_decode(embex, work, faulty, clean=False)
    seqs = table.column("seq").to_pylist()
    assert seqs[:12] == [0, 1, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14]
    missing, duplicate = table.column("missing_before").to_pylist(), table.column("duplicate").to_pylist()
    flags = dict(zip(seqs, zip(missing, duplicate)))
    assert {s: v for s, v in flags.items() if v != (0, False)} == {4: (2, False), 9: (0, True)}


@pytest.mark.parametrize("seed,clean", [("clean", True), ("damaged", False)])
def test_decode_ragged_records(embex, tmp_path, seed, clean):
    """Records of 1, 8 and 2 outputs, 1, 32 and 3 attributions, NaN values, damaged frames."""
    table = check_decode(embex, tmp_path, ROOT / "fuzz" / "seeds" / "frame_stream" / seed, clean)
    assert table.num_rows > 0
