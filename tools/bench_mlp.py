#!/usr/bin/env python3
"""Time the reference explainers (shap DeepExplainer, captum IG) against embex.

    /opt/refvenv/bin/python tools/bench_mlp.py [--embex target/release/embex] [--reference-only]

For the ``cartpole_ppo`` (100 background rows) and ``lunarlander_dqn`` (200
background rows) fixtures written by tools/mlp_fixtures.py:

* shap: ``DeepExplainer(seq, background).shap_values(row)`` one input row at a
  time (all outputs), after a warm-up; torch on 1 thread.
* captum: ``IntegratedGradients(seq).attribute(row, baselines=background mean,
  target=j, n_steps=50, method="gausslegendre")`` for every output j, one row at
  a time.
* embex: ``embex bench explain-mlp --model ... --background ... --data ...
  --method deepshap|ig --threads 1 --out /tmp/x.csv``; its last stdout line is
  ``us_per_row=<float>``, its median pass (the reference tools' figure is their median pass
  too).

Prints a markdown table: case, method, reference us/row, embex us/row, speed-up.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np
import torch
import torch.nn as nn

torch.set_num_threads(1)
try:
    torch.set_num_interop_threads(1)
except RuntimeError:
    pass

import shap
from captum.attr import IntegratedGradients
from safetensors.torch import load_file

REPO = Path(__file__).resolve().parent.parent
FIXTURES = REPO / "fixtures" / "mlp"
CASES = ["cartpole_ppo", "lunarlander_dqn"]
METHODS = ["deepshap", "ig"]
ACT = {"tanh": nn.Tanh, "relu": nn.ReLU, "sigmoid": nn.Sigmoid, "identity": nn.Identity}


def read_matrix(path: Path) -> np.ndarray:
    with path.open() as f:
        rows = list(csv.reader(f))
    return np.array([[float(v) for v in r] for r in rows[1:]], dtype=np.float32)


def load_seq(case_dir: Path) -> nn.Sequential:
    """Rebuild the explained Sequential from model.safetensors + meta.json."""
    meta = json.loads((case_dir / "meta.json").read_text())
    sd = load_file(str(case_dir / "model.safetensors"))
    prefixes = meta.get("explained_layers")
    if prefixes is None:  # plain nn.Sequential state dict: 0., 2., 4., ...
        prefixes = sorted({k.rsplit(".", 1)[0] for k in sd}, key=int)
    act = ACT[meta["activation"]]
    mods: list[nn.Module] = []
    for i, p in enumerate(prefixes):
        w, b = sd[p + ".weight"].float(), sd[p + ".bias"].float()
        lin = nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(w)
            lin.bias.copy_(b)
        mods.append(lin)
        if i + 1 < len(prefixes):
            mods.append(act())
    seq = nn.Sequential(*mods).eval()
    sizes = [mods[0].in_features] + [m.out_features for m in mods if isinstance(m, nn.Linear)]
    if sizes != meta["layer_sizes"]:
        raise SystemExit(f"{case_dir}: rebuilt layer sizes {sizes} != meta {meta['layer_sizes']}")
    return seq


def time_per_row(fn, rows: np.ndarray, repeats: int) -> float:
    """Mean microseconds per row over `repeats` passes; fn(row_tensor) explains one row."""
    per_pass = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for r in rows:
            fn(torch.tensor(r[None, :]))
        per_pass.append((time.perf_counter() - t0) / len(rows) * 1e6)
    return statistics.median(per_pass)


def reference_timings(case: str, repeats: int, check_additivity: bool) -> dict:
    d = FIXTURES / case
    seq = load_seq(d)
    bg = read_matrix(d / "background.csv")
    x = read_matrix(d / "inputs.csv")
    n_out = seq(torch.tensor(x[:1])).shape[1]
    out = {"n_background": len(bg), "n_rows": len(x), "n_outputs": n_out}

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        explainer = shap.DeepExplainer(copy.deepcopy(seq), torch.tensor(bg))

        def shap_one(row):
            return explainer.shap_values(row, check_additivity=check_additivity)

        for r in x[:2]:  # warm-up
            shap_one(torch.tensor(r[None, :]))
        out["deepshap"] = time_per_row(shap_one, x, repeats)

        ig = IntegratedGradients(copy.deepcopy(seq))
        baseline = torch.tensor(bg).mean(0, keepdim=True)

        def ig_one(row):
            return [
                ig.attribute(row, baselines=baseline, target=j, n_steps=50, method="gausslegendre")
                for j in range(n_out)
            ]

        for r in x[:2]:
            ig_one(torch.tensor(r[None, :]))
        out["ig"] = time_per_row(ig_one, x, repeats)
    return out


def embex_timing(binary: Path, case: str, method: str) -> float:
    d = FIXTURES / case
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            str(binary),
            "bench",
            "explain-mlp",
            "--model", str(d / "model.safetensors"),
            "--background", str(d / "background.csv"),
            "--data", str(d / "inputs.csv"),
            "--method", method,
            "--threads", "1",
            "--out", str(Path(tmp) / "x.csv"),
        ]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(
            f"embex failed ({proc.returncode}): {' '.join(cmd)}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
        )
    lines = [l.strip() for l in proc.stdout.splitlines() if l.strip()]
    if not lines or not lines[-1].startswith("us_per_row="):
        raise SystemExit(f"embex output does not end with 'us_per_row=<float>': {' '.join(cmd)}\n{proc.stdout}")
    return float(lines[-1].split("=", 1)[1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="shap/captum vs embex timing on the MLP fixtures")
    ap.add_argument("--embex", type=Path, default=REPO / "target" / "release" / "embex", help="embex binary")
    ap.add_argument("--reference-only", action="store_true", help="only time shap/captum (no embex binary needed)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the inputs; the median pass is reported")
    ap.add_argument(
        "--check-additivity",
        action="store_true",
        help="time shap with check_additivity=True (one extra forward pass); default False",
    )
    ap.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    args = ap.parse_args(argv)

    for c in CASES:
        if not (FIXTURES / c / "model.safetensors").exists():
            print(f"error: fixture {FIXTURES / c} missing; run tools/mlp_fixtures.py first", file=sys.stderr)
            return 2
    binary = args.embex if args.embex.is_absolute() else (Path.cwd() / args.embex)
    if not args.reference_only and not (binary.is_file() and os.access(binary, os.X_OK)):
        print(
            f"error: embex binary not found or not executable: {binary}\n"
            "  build it first (e.g. `cargo build --release` for the CLI crate), pass --embex PATH,\n"
            "  or run with --reference-only to time only shap/captum.",
            file=sys.stderr,
        )
        return 2

    results = []
    for c in CASES:
        ref = reference_timings(c, args.repeats, args.check_additivity)
        for m in METHODS:
            emb = None if args.reference_only else embex_timing(binary, c, m)
            results.append(
                {
                    "case": c,
                    "method": m,
                    "n_background": ref["n_background"],
                    "n_outputs": ref["n_outputs"],
                    "reference_us_per_row": ref[m],
                    "embex_us_per_row": emb,
                    "speedup": (ref[m] / emb) if emb else None,
                }
            )

    ref_name = {"deepshap": "shap.DeepExplainer", "ig": "captum IG (50 GL steps, all outputs)"}
    print(
        f"torch {torch.__version__}, shap {shap.__version__}, 1 thread, "
        f"median of {args.repeats} passes, shap check_additivity={args.check_additivity}\n"
    )
    print("| case | method | reference | reference us/row | embex us/row | speed-up |")
    print("|---|---|---|---:|---:|---:|")
    for r in results:
        emb = "n/a" if r["embex_us_per_row"] is None else f"{r['embex_us_per_row']:.1f}"
        sp = "n/a" if r["speedup"] is None else f"{r['speedup']:.1f}x"
        print(
            f"| {r['case']} (bg {r['n_background']}) | {r['method']} | {ref_name[r['method']]} | "
            f"{r['reference_us_per_row']:.0f} | {emb} | {sp} |"
        )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
