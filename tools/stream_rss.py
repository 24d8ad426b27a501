#!/usr/bin/env python3
"""Peak memory (max RSS) and time of `embex explain-trees`, `explain-mlp` and `predict` on a
long generated table, to check that reading and writing in chunks keeps memory bounded.

    cargo build --release -p embex-host-sim
    python tools/stream_rss.py --embex target/release/embex --rows 10000000 --cases trees-csv

Writes `data.csv` (`--rows` rows of 30 features, the column names of
fixtures/trees/xgb_binary_missing, values drawn once for a block of 10,000 rows and repeated)
into `--dir` (default: a new temporary folder, removed at the end unless --keep), then runs
each case as a child process and reads its peak resident set size from `os.wait4` (the
kernel's `ru_maxrss` of that child alone: no /usr/bin/time needed). Prints one line per case:

    case=trees-csv rows=10000000 features=30 seconds=... max_rss_mib=... out_mib=...

Cases: trees-csv, trees-parquet (explain-trees on the fixture's 20-tree XGBoost model, CSV or
Parquet out), predict (the same model), mlp-csv (explain-mlp, DeepSHAP, a 30-16-2 ReLU
network written here, background of 100 rows). Standard library only.
"""

import argparse
import json
import os
import random
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TREES = ROOT / "fixtures" / "trees" / "xgb_binary_missing"
BLOCK = 10_000


def write_data(path: Path, rows: int, names: list) -> None:
    rng = random.Random(0)
    block = "".join(
        ",".join(f"{rng.gauss(0.0, 1.0) * 10 ** rng.randint(-2, 3):.7g}" for _ in names) + "\n"
        for _ in range(min(rows, BLOCK))
    )
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for _ in range(rows // BLOCK):
            f.write(block)
        rest = rows % BLOCK if rows >= BLOCK else 0
        if rest:
            f.write("".join(block.splitlines(keepends=True)[:rest]))


def write_network(path: Path, inputs: int, hidden: int, outputs: int) -> None:
    """A safetensors nn.Sequential (Linear, ReLU, Linear) with seeded weights."""
    rng = random.Random(1)
    tensors = [
        ("0.weight", [hidden, inputs]),
        ("0.bias", [hidden]),
        ("2.weight", [outputs, hidden]),
        ("2.bias", [outputs]),
    ]
    header = {"__metadata__": {"activation": "relu"}}
    data = b""
    for name, shape in tensors:
        n = 1
        for d in shape:
            n *= d
        values = struct.pack(f"<{n}f", *(rng.uniform(-0.3, 0.3) for _ in range(n)))
        header[name] = {"dtype": "F32", "shape": shape, "data_offsets": [len(data), len(data) + len(values)]}
        data += values
    text = json.dumps(header).encode()
    path.write_bytes(struct.pack("<Q", len(text)) + text + data)


def measure(cmd: list) -> tuple:
    """Runs `cmd`; returns (seconds, peak RSS in MiB) of that child, or exits on failure."""
    start = time.monotonic()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    stderr = child.stderr.read()
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.monotonic() - start
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(cmd)} failed: {stderr.decode(errors='replace')}")
    return seconds, usage.ru_maxrss / 1024.0  # Linux reports KiB


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--embex", required=True, help="the embex binary (a release build)")
    p.add_argument("--rows", type=int, default=10_000_000)
    p.add_argument("--cases", default="trees-csv,trees-parquet,predict,mlp-csv")
    p.add_argument("--chunk-rows", type=int, help="passed on as --chunk-rows")
    p.add_argument("--dir", type=Path, help="work folder (default: a new temporary one)")
    p.add_argument("--keep", action="store_true", help="keep the work folder")
    p.add_argument("--reuse-data", action="store_true", help="use the data.csv already in --dir")
    args = p.parse_args()
    work = args.dir or Path(tempfile.mkdtemp(prefix="embex-rss-"))
    work.mkdir(parents=True, exist_ok=True)
    names = (TREES / "data.csv").read_text().splitlines()[0].split(",")
    data = work / "data.csv"
    t0 = time.monotonic()
    if not (args.reuse_data and data.exists()):
        write_data(data, args.rows, names)
    print(f"wrote {data} ({data.stat().st_size / 2**20:.0f} MiB) in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    net = work / "net30.safetensors"
    write_network(net, len(names), 16, 2)
    background = work / "background.csv"
    with open(data) as f:
        background.write_text("".join(next(f) for _ in range(101)))
    model = str(TREES / "model.json")
    cases = {
        "trees-csv": (["explain-trees", "--model", model], "phi.csv"),
        "trees-parquet": (["explain-trees", "--model", model], "phi.parquet"),
        "predict": (["predict", "--model", model], "pred.csv"),
        "mlp-csv": (["explain-mlp", "--model", str(net), "--background", str(background)], "phi.csv"),
    }
    try:
        for case in args.cases.split(","):
            sub, out_name = cases[case]
            out = work / out_name
            cmd = [args.embex, *sub, "--data", str(data), "--out", str(out)]
            if args.chunk_rows:
                cmd += ["--chunk-rows", str(args.chunk_rows)]
            seconds, rss = measure(cmd)
            size = out.stat().st_size / 2**20
            out.unlink()
            print(
                f"case={case} rows={args.rows} features={len(names)} seconds={seconds:.1f} "
                f"max_rss_mib={rss:.1f} out_mib={size:.0f}",
                flush=True,
            )
    finally:
        if not args.keep and args.dir is None:
            shutil.rmtree(work)


if __name__ == "__main__":
    main()
