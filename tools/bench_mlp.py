#!/usr/bin/env python3
"""Time the reference explainers (shap DeepExplainer, captum IG) against embex, interleaved.

    python tools/bench_mlp.py [--embex target/release/embex] [--runs 5] [--passes 3] [--cases ...]

Cases (each a trained policy or a fixture network, with its own background and rows):

* ``cartpole_ppo``: SB3 PPO CartPole actor 4-64-64-2 tanh, background 100 (fixtures/mlp)
* ``lunarlander_dqn``: SB3 DQN LunarLander Q-network 8-128-64-32-4 relu, briefly trained, bg 200
* ``lunarlander_dqn_trained``: the same network trained to a mean return >= 200, bg 200, 150 rows
* ``sac_pendulum``: SB3 SAC Pendulum actor 3-64-64-1 relu + tanh squash + rescale, bg 100
  (fixtures/sb3, read by embex from the SB3 zip)
* ``random_relu_deep``, ``random_tanh``, ``random_sigmoid``: the random fixture networks

Sides, one thread each, the same rows of the same model:

* shap: ``DeepExplainer(seq, background).shap_values(rows)``, all outputs, one row per call
* captum: ``IntegratedGradients(seq).attribute(row, baselines=background mean, target=j,
  n_steps=50, method="gausslegendre")`` for every output j, one row per call
* embex: ``embex bench explain-mlp ... --method deepshap|ig --threads 1 --seconds 0`` (a
  quarter of a second of warm-up passes, then three timed passes in the process; it prints
  its median pass)

Per run, the sides take turns pass after pass (tools/bench_common.py), so a slow period of
the machine hits all of them; each side's figure is its median pass, and the run's ratio is
reference / embex. The table gives each side's median over the runs and the ratio's median
(min-max) over the runs.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import os
import statistics
import sys
import tempfile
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

from bench_common import embex_pass, fmt_spread, interleaved, timed_pass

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


CASE_DIRS = {
    "cartpole_ppo": FIXTURES / "cartpole_ppo",
    "lunarlander_dqn": FIXTURES / "lunarlander_dqn",
    "lunarlander_dqn_trained": FIXTURES / "lunarlander_dqn_trained",
    "sac_pendulum": REPO / "fixtures" / "sb3" / "sac_pendulum",
    "random_relu_deep": FIXTURES / "random_relu_deep",
    "random_tanh": FIXTURES / "random_tanh",
    "random_sigmoid": FIXTURES / "random_sigmoid",
}


def load_case(case: str):
    """(model file for embex, the explained Sequential, background, rows) of one case."""
    d = CASE_DIRS[case]
    if (d / "model.zip").exists():  # a stable-baselines3 zip: the module as sb3_fixtures.py builds it
        from stable_baselines3 import SAC

        from sb3_fixtures import explained_module

        model = SAC.load(str(d / "model.zip"), device="cpu")
        seq, path = explained_module(model, "sac"), d / "model.zip"
    else:
        seq, path = load_seq(d), d / "model.safetensors"
    return path, seq, read_matrix(d / "background.csv"), read_matrix(d / "inputs.csv")


def sides(binary: Path, case: str, methods: list[str], check_additivity: bool, out: Path) -> dict:
    """One pass of each side over the case's rows, as functions returning microseconds per row."""
    path, seq, bg, x = load_case(case)
    n_out = seq(torch.tensor(x[:1])).shape[1]
    rows = [torch.tensor(r[None, :]) for r in x]
    result = {}
    for m in methods:
        if m == "deepshap":
            explainer = shap.DeepExplainer(copy.deepcopy(seq), torch.tensor(bg))

            def ref(explainer=explainer):
                for r in rows:
                    explainer.shap_values(r, check_additivity=check_additivity)

        else:
            ig = IntegratedGradients(copy.deepcopy(seq))
            baseline = torch.tensor(bg).mean(0, keepdim=True)

            def ref(ig=ig, baseline=baseline):
                for r in rows:
                    for j in range(n_out):
                        ig.attribute(r, baselines=baseline, target=j, n_steps=50, method="gausslegendre")

        ref()  # warm-up
        cmd = [
            str(binary), "bench", "explain-mlp",
            "--model", str(path),
            "--background", str(CASE_DIRS[case] / "background.csv"),
            "--data", str(CASE_DIRS[case] / "inputs.csv"),
            "--method", m, "--threads", "1", "--seconds", "0",
            "--out", str(out),
        ]  # fmt: skip
        result[(m, "reference")] = lambda ref=ref: timed_pass(ref, len(rows))
        result[(m, "embex")] = lambda cmd=cmd: embex_pass(cmd)
    return {"sides": result, "n_background": len(bg), "n_rows": len(x), "n_outputs": n_out}


REFERENCE = {"deepshap": "shap.DeepExplainer", "ig": "captum IG (50 GL steps, all outputs)"}


def work(case: str) -> dict:
    """What DeepSHAP has to compute for a case, from its network, background and rows.

    * ``dense_macs``: multiply-adds per explained row of the dense backward products, every
      (reference, output) row through every layer below the output (a linear output layer
      costs nothing: embex passes it back as its weights): the work of embex's panel path
      without skipping a zero, and the bound a dense method cannot go under.
    * ``disagree``: for ReLU networks, the mean share of hidden units, per (row, reference),
      whose on/off state differs between the row and the reference: the units embex's
      shared-pattern path corrects per reference (it does no work for the others).
    """
    _, seq, bg, x = load_case(case)
    layers = []  # (Linear, the activation module after it: nn.Identity where there is none)
    mods = list(seq)
    for i, m in enumerate(mods):
        if isinstance(m, nn.Linear):
            nxt = mods[i + 1] if i + 1 < len(mods) else None
            layers.append((m, nxt if isinstance(nxt, (nn.ReLU, nn.Tanh, nn.Sigmoid)) else nn.Identity()))
    last, last_act = layers[-1]
    per_row = sum(lin.in_features * lin.out_features for lin, _ in layers)
    if isinstance(last_act, nn.Identity):
        per_row -= last.in_features * last.out_features
    dense = len(bg) * last.out_features * per_row

    def relu_pre_activations(v: np.ndarray) -> list:
        zs, a = [], torch.tensor(v)
        with torch.no_grad():
            for lin, act in layers:
                z = lin(a)
                if isinstance(act, nn.ReLU):
                    zs.append(z.numpy())
                a = act(z)
        return zs

    relu = list(zip(relu_pre_activations(x), relu_pre_activations(bg)))
    disagree = None
    if relu:
        differ = sum(((a[:, None, :] > 0) != (b[None, :, :] > 0)).sum(-1) for a, b in relu)
        units = sum(a.shape[1] for a, _ in relu)
        disagree = {"units": units, "per_reference": float(differ.mean()), "share": float(differ.mean() / units)}
    return {"dense_macs": dense, "disagree": disagree}


def cpu_mhz() -> float | None:
    """The nominal clock /proc/cpuinfo reports (None where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("cpu MHz"):
                return float(line.split(":")[1])
    except OSError:
        pass
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="shap/captum vs embex timing, interleaved, on trained policies")
    ap.add_argument("--embex", type=Path, default=REPO / "target" / "release" / "embex", help="embex binary")
    ap.add_argument("--runs", type=int, default=5, help="runs; the ratio's min, median and max over them")
    ap.add_argument("--passes", type=int, default=3, help="passes of each side per run (their median)")
    ap.add_argument("--cases", nargs="*", choices=list(CASE_DIRS), help="default: every case whose fixture exists")
    ap.add_argument("--methods", nargs="*", choices=METHODS, default=METHODS)
    ap.add_argument(
        "--check-additivity",
        action="store_true",
        help="time shap with check_additivity=True (one extra forward pass); default False",
    )
    ap.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    args = ap.parse_args(argv)

    cases = args.cases or [c for c in CASE_DIRS if (CASE_DIRS[c] / "inputs.csv").exists()]
    for c in cases:
        if not (CASE_DIRS[c] / "inputs.csv").exists():
            print(f"error: fixture {CASE_DIRS[c]} missing; run tools/mlp_fixtures.py first", file=sys.stderr)
            return 2
    binary = args.embex if args.embex.is_absolute() else (Path.cwd() / args.embex)
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        print(
            f"error: embex binary not found or not executable: {binary}\n"
            "  build it first (cargo build --release -p embex-host-sim) or pass --embex PATH",
            file=sys.stderr,
        )
        return 2

    results = []
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for c in cases:
            case = sides(binary, c, args.methods, args.check_additivity, Path(tmp) / "x.csv")
            runs = []
            for r in range(args.runs):
                runs.append(interleaved(case["sides"], args.passes))
                print(f"{c}: run {r + 1}/{args.runs}", file=sys.stderr, flush=True)
            for m in args.methods:
                ref = [run[(m, "reference")] for run in runs]
                emb = [run[(m, "embex")] for run in runs]
                results.append(
                    {
                        "case": c,
                        "method": m,
                        "n_background": case["n_background"],
                        "n_rows": case["n_rows"],
                        "n_outputs": case["n_outputs"],
                        "reference_us_per_row": ref,
                        "embex_us_per_row": emb,
                        "speedup": [a / b for a, b in zip(ref, emb)],
                    }
                )

    print(
        f"torch {torch.__version__}, shap {shap.__version__}, 1 thread, {args.runs} runs of {args.passes} "
        f"interleaved passes, shap check_additivity={args.check_additivity}\n"
    )
    print("| case | method | reference | reference µs/row | embex µs/row | speed-up, median (min-max) of runs |")
    print("|---|---|---|---:|---:|---:|")
    for r in results:
        print(
            f"| {r['case']} (bg {r['n_background']}, {r['n_rows']} rows) | {r['method']} | {REFERENCE[r['method']]} | "
            f"{statistics.median(r['reference_us_per_row']):.0f} | {statistics.median(r['embex_us_per_row']):.1f} | "
            f"{fmt_spread(r['speedup'])} |"
        )
    deepshap = [r for r in results if r["method"] == "deepshap"]
    mhz = cpu_mhz()
    if deepshap:
        clock = f"; multiply-adds per cycle at the nominal {mhz:.0f} MHz" if mhz else ""
        print(f"\nWhere DeepSHAP's time goes (embex's median{clock}):\n")
        print("| case | dense backward, M multiply-adds/row | embex µs/row | G multiply-adds/s | per cycle | ReLU units corrected per reference |")
        print("|---|---:|---:|---:|---:|---:|")
    for r in deepshap:
        w = work(r["case"])
        r["work"] = w
        us = statistics.median(r["embex_us_per_row"])
        rate = w["dense_macs"] / us / 1e3
        per_cycle = f"{rate * 1e3 / mhz:.1f}" if mhz else "-"
        d = w["disagree"]
        corrected = f"{d['per_reference']:.1f} of {d['units']} ({100 * d['share']:.0f}%)" if d else "-"
        print(f"| {r['case']} | {w['dense_macs'] / 1e6:.2f} | {us:.1f} | {rate:.1f} | {per_cycle} | {corrected} |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
