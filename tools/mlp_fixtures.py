#!/usr/bin/env python3
"""Reference fixtures for embex's MLP explainers.

Run as:

    /opt/refvenv/bin/python tools/mlp_fixtures.py [--out fixtures/mlp] [--only CASE ...]

Every expected value written here comes from the *reference tools* (shap,
captum, torch autograd, stable-baselines3); nothing here calls embex. The
script is deterministic (fixed seeds, one torch thread, CPU only).

Per case it writes ``fixtures/mlp/<case>/``:

* ``model.safetensors``  state dict (safetensors.torch.save_file) + metadata
* ``background.csv``     header of feature names, one row per background state
* ``inputs.csv``         same header, rows to explain
* ``deepshap.csv``       shap.DeepExplainer(seq, bg).shap_values(x, check_additivity=True)
* ``ig.csv``             captum IntegratedGradients, baseline = background mean,
                         n_steps=50, method="gausslegendre", one call per output
* ``grad.csv``           d output_j / d input at each row (torch autograd)
* ``exact.csv``          (<= 8 features) shap.explainers.Exact with an
                         Independent masker over the whole background
* ``meta.json``

Result CSVs have the embex CLI format:
``row,output,base_value,prediction,<feature...>``, rows outer, outputs inner,
values printed with ``repr(float(v))``.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import math
import os
import platform
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np
import scipy.special
import torch
import torch.nn as nn

torch.set_num_threads(1)
try:
    torch.set_num_interop_threads(1)
except RuntimeError:
    pass

import captum
import gymnasium as gym
import safetensors
import shap
import stable_baselines3
from captum.attr import IntegratedGradients
from safetensors.torch import save_file
from stable_baselines3 import DQN, PPO

try:
    import Box2D  # noqa: F401

    HAVE_BOX2D = True
    BOX2D_VERSION = getattr(Box2D, "__version__", None)
    if BOX2D_VERSION is None:
        from importlib.metadata import version as _v

        BOX2D_VERSION = _v("Box2D")
except Exception:  # pragma: no cover - depends on the environment
    HAVE_BOX2D = False
    BOX2D_VERSION = None

REPO = Path(__file__).resolve().parent.parent
DEEPSHAP_ADDITIVITY_TOL = 1e-4
EXACT_EFFICIENCY_TOL = 1e-5
IG_STEPS = 50
IG_METHOD = "gausslegendre"

VERSIONS = {
    "python": platform.python_version(),
    "torch": torch.__version__,
    "shap": shap.__version__,
    "captum": captum.__version__,
    "stable-baselines3": stable_baselines3.__version__,
    "gymnasium": gym.__version__,
    "numpy": np.__version__,
    "safetensors": safetensors.__version__,
}
if BOX2D_VERSION is not None:
    VERSIONS["box2d"] = BOX2D_VERSION
    try:  # gymnasium.envs.box2d imports pygame (car_racing) even for LunarLander
        import pygame

        VERSIONS["pygame"] = pygame.version.ver
    except Exception:  # pragma: no cover
        HAVE_BOX2D = False

ACTIVATIONS = {
    "relu": (nn.ReLU, lambda z: np.maximum(z, 0.0)),
    "tanh": (nn.Tanh, np.tanh),
    "sigmoid": (nn.Sigmoid, lambda z: 1.0 / (1.0 + np.exp(-z))),
    "identity": (nn.Identity, lambda z: z),
}

# The activations beyond the four above, each as (torch module, numpy float64 function written
# from PyTorch's definition, the spelling embex reads from the safetensors metadata).
SELU_ALPHA, SELU_SCALE = 1.6732632423543772848170429916717, 1.0507009873554804934193349852946
MORE_ACTIVATIONS = {
    "leaky_relu": (lambda: nn.LeakyReLU(0.1), lambda z: np.where(z > 0, z, 0.1 * z), "leaky_relu(0.1)"),
    "elu": (lambda: nn.ELU(0.8), lambda z: np.where(z > 0, z, 0.8 * np.expm1(np.minimum(z, 0))), "elu(0.8)"),
    "selu": (nn.SELU, lambda z: SELU_SCALE * np.where(z > 0, z, SELU_ALPHA * np.expm1(np.minimum(z, 0))), "selu"),
    "silu": (nn.SiLU, lambda z: z / (1.0 + np.exp(-z)), "silu"),
    "gelu": (nn.GELU, lambda z: 0.5 * z * (1.0 + scipy.special.erf(z / np.sqrt(2.0))), "gelu"),
    "gelu_tanh": (
        lambda: nn.GELU(approximate="tanh"),
        lambda z: 0.5 * z * (1.0 + np.tanh(np.sqrt(2.0 / np.pi) * (z + 0.044715 * z**3))),
        "gelu_tanh",
    ),
    "softplus": (
        lambda: nn.Softplus(beta=1.5, threshold=3.0),
        lambda z: np.where(1.5 * z > 3.0, z, np.log1p(np.exp(np.minimum(1.5 * z, 3.0))) / 1.5),
        "softplus(1.5, 3)",
    ),
    "hardtanh": (nn.Hardtanh, lambda z: np.clip(z, -1.0, 1.0), "hardtanh"),
}
# shap 0.51's DeepExplainer lists no handler for these modules (it would warn and pass the
# plain gradient through); the fixtures register shap's own `nonlinear_1d`, the rescale rule it
# applies to every elementwise function it lists, and say so in meta.json.
SHAP_UNLISTED = ("SiLU", "Hardtanh")


class FixtureError(RuntimeError):
    pass


def log(msg: str) -> None:
    print(msg, flush=True)


# --------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------


def fmt(v) -> str:
    return repr(float(v))


def write_matrix_csv(path: Path, names: list[str], x: np.ndarray) -> None:
    lines = [",".join(names)]
    for r in x:
        lines.append(",".join(fmt(v) for v in r))
    path.write_text("\n".join(lines) + "\n")


def write_result_csv(path: Path, names: list[str], base, pred, phi) -> None:
    """base, pred: (rows, outputs); phi: (rows, features, outputs)."""
    base = np.asarray(base)
    pred = np.asarray(pred)
    phi = np.asarray(phi)
    rows, nf, no = phi.shape
    assert base.shape == (rows, no), (base.shape, (rows, no))
    assert pred.shape == (rows, no), (pred.shape, (rows, no))
    assert nf == len(names)
    lines = ["row,output,base_value,prediction," + ",".join(names)]
    for r in range(rows):
        for o in range(no):
            vals = [str(r), str(o), fmt(base[r, o]), fmt(pred[r, o])]
            vals += [fmt(phi[r, i, o]) for i in range(nf)]
            lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")


def linear_layers(seq: nn.Sequential) -> list[nn.Linear]:
    return [m for m in seq if isinstance(m, nn.Linear)]


def numpy_forward_f64(layers, act_np):
    """Float64 forward pass written in numpy (independent of torch).

    ``layers`` is a list of (W, b) float64 arrays (W: out x in). Hidden layers
    use ``act_np``; the output layer is the identity.
    """

    def f(x):
        h = np.asarray(x, dtype=np.float64)
        for k, (w, b) in enumerate(layers):
            h = h @ w.T + b
            if k + 1 < len(layers):
                h = act_np(h)
        return h

    return f


def f64_layers(seq: nn.Sequential):
    return [
        (l.weight.detach().double().numpy().copy(), l.bias.detach().double().numpy().copy())
        for l in linear_layers(seq)
    ]


def canonicalize_safetensors_header(path: Path, tensors: dict, metadata: dict) -> None:
    """safetensors (Rust HashMap) writes the ``__metadata__`` keys in a random
    order, so two runs give byte-different files. Re-serialise the header with
    sorted metadata keys (same length, so tensor data and offsets are
    untouched), then check the file still loads to the same tensors."""
    from safetensors import safe_open

    raw = bytearray(path.read_bytes())
    n = int.from_bytes(raw[:8], "little")
    header_bytes = bytes(raw[8 : 8 + n])
    header = json.loads(header_bytes)
    md = header.pop("__metadata__", None)
    new = {}
    if md is not None:
        new["__metadata__"] = {k: md[k] for k in sorted(md)}
    new.update(header)
    enc = json.dumps(new, separators=(",", ":")).encode()
    if len(enc) <= n:
        raw[8 : 8 + n] = enc + b" " * (n - len(enc))
        path.write_bytes(bytes(raw))
    with safe_open(str(path), "pt") as g:
        if g.metadata() != metadata or set(g.keys()) != set(tensors):
            raise FixtureError(f"{path}: safetensors metadata/keys do not round-trip")
        for k, v in tensors.items():
            t = g.get_tensor(k)
            if t.dtype != v.dtype or not torch.equal(t, v):
                raise FixtureError(f"{path}: tensor {k} does not round-trip")


def short_warning(w: warnings.WarningMessage) -> str:
    msg = str(w.message).strip().splitlines()[0]
    return f"{w.category.__name__}: {msg[:240]}"


# --------------------------------------------------------------------------
# reference computations
# --------------------------------------------------------------------------


def run_deepshap(seq: nn.Sequential, bg: np.ndarray, x: np.ndarray, notes: dict):
    seq = copy.deepcopy(seq).eval()
    bg_t = torch.tensor(bg)
    x_t = torch.tensor(x)
    from shap.explainers._deep import deep_pytorch

    present = {type(m).__name__ for m in seq.modules()}
    registered = [n for n in SHAP_UNLISTED if n in present and n not in deep_pytorch.op_handler]
    for n in registered:
        deep_pytorch.op_handler[n] = deep_pytorch.nonlinear_1d
    if registered:
        notes["deepshap_registered_handlers"] = {n: "shap.explainers._deep.deep_pytorch.nonlinear_1d" for n in registered}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        explainer = shap.DeepExplainer(seq, bg_t)
        sv = explainer.shap_values(x_t, check_additivity=True)
    n_out = seq(x_t[:1]).shape[1]
    # shap >= 0.45: one input + several outputs -> ndarray (rows, features, outputs);
    # older versions returned a list with one (rows, features) array per output.
    if isinstance(sv, list):
        notes["deepshap_return_type"] = f"list of {len(sv)} arrays of shape {tuple(np.shape(sv[0]))}"
        phi = np.stack([np.asarray(s) for s in sv], axis=-1)
    else:
        notes["deepshap_return_type"] = f"ndarray {np.asarray(sv).dtype} shape {tuple(np.shape(sv))}"
        phi = np.asarray(sv)
    if phi.shape != (x.shape[0], x.shape[1], n_out):
        raise FixtureError(f"unexpected DeepSHAP shape {phi.shape}, want {(x.shape[0], x.shape[1], n_out)}")
    expected = np.asarray(explainer.expected_value, dtype=np.float32).reshape(-1)
    if expected.shape != (n_out,):
        raise FixtureError(f"unexpected expected_value shape {expected.shape}")
    with torch.no_grad():
        pred = seq(x_t).numpy()
        bg_mean_out = seq(bg_t).mean(0).numpy()
    if not np.array_equal(bg_mean_out, expected):
        raise FixtureError("DeepExplainer.expected_value differs from mean model output over background")
    base = np.tile(expected, (x.shape[0], 1))
    resid = base.astype(np.float64) + phi.astype(np.float64).sum(axis=1) - pred.astype(np.float64)
    max_resid = float(np.abs(resid).max())
    if max_resid >= DEEPSHAP_ADDITIVITY_TOL:
        raise FixtureError(f"DeepSHAP additivity violated: max |base+sum-pred| = {max_resid}")

    # How often did shap's nonlinear_1d hook take the |delta_in| < 1e-6 gradient fallback?
    fallback = count_rescale_fallbacks(seq, bg, x)
    notes["deepshap"] = {
        "max_additivity_residual": max_resid,
        "phi_dtype": str(phi.dtype),
        "rescale_fallback_hits": fallback,
        "warnings": sorted({short_warning(w) for w in caught}),
    }
    return base, pred, phi


def count_rescale_fallbacks(seq: nn.Sequential, bg: np.ndarray, x: np.ndarray) -> dict:
    """Count (row, background, unit) triples with |z(x) - z(b)| < 1e-6 at a
    nonlinearity input, i.e. where shap uses the plain gradient (taken at the
    background point) instead of the rescale multiplier."""
    hits = 0
    total = 0
    with torch.no_grad():
        hx = torch.tensor(x)
        hb = torch.tensor(bg)
        for m in seq:
            if type(m).__name__ in ("ReLU", "Tanh", "Sigmoid", "LeakyReLU", "ELU", "SELU", "SiLU", "GELU", "Softplus", "Hardtanh"):
                d = (hx[:, None, :] - hb[None, :, :]).abs() < 1e-6
                hits += int(d.sum())
                total += d.numel()
            hx = m(hx)
            hb = m(hb)
    return {"hits": hits, "of": total}


def run_ig(seq: nn.Sequential, bg: np.ndarray, x: np.ndarray, notes: dict):
    seq = copy.deepcopy(seq).eval()
    x_t = torch.tensor(x)
    baseline = torch.tensor(bg).mean(0, keepdim=True)
    with torch.no_grad():
        pred = seq(x_t).numpy()
        base_out = seq(baseline).numpy()[0]
    n_out = pred.shape[1]
    ig = IntegratedGradients(seq)
    phi = np.zeros((x.shape[0], x.shape[1], n_out), dtype=np.float32)
    deltas = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for j in range(n_out):
            attr, delta = ig.attribute(
                x_t,
                baselines=baseline,
                target=j,
                n_steps=IG_STEPS,
                method=IG_METHOD,
                return_convergence_delta=True,
            )
            phi[:, :, j] = attr.detach().numpy()
            deltas.append(delta.detach().abs().max().item())
    base = np.tile(base_out, (x.shape[0], 1))
    notes["ig"] = {
        "baseline": [float(v) for v in baseline[0].numpy()],
        "max_abs_convergence_delta": float(max(deltas)),
        "warnings": sorted({short_warning(w) for w in caught}),
    }
    return base, pred, phi, baseline[0].numpy()


def run_grad(seq: nn.Sequential, bg: np.ndarray, x: np.ndarray):
    seq = copy.deepcopy(seq).eval()
    baseline = torch.tensor(bg).mean(0, keepdim=True)
    x_t = torch.tensor(x).requires_grad_(True)
    out = seq(x_t)
    n_out = out.shape[1]
    phi = np.zeros((x.shape[0], x.shape[1], n_out), dtype=np.float32)
    for j in range(n_out):
        (g,) = torch.autograd.grad(out[:, j].sum(), x_t, retain_graph=True)
        phi[:, :, j] = g.numpy()
    with torch.no_grad():
        base_out = seq(baseline).numpy()[0]
    pred = out.detach().numpy()
    base = np.tile(base_out, (x.shape[0], 1))
    return base, pred, phi


def brute_force_shapley(f, x_row: np.ndarray, bg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interventional Shapley values by enumerating all coalitions (numpy, float64).

    v(S) = mean_b f(x_S, b_rest).  Returns (phi (features, outputs), v(empty)).
    """
    m = x_row.shape[0]
    bg = np.asarray(bg, dtype=np.float64)
    x_row = np.asarray(x_row, dtype=np.float64)
    v = {}
    for size in range(m + 1):
        for s in itertools.combinations(range(m), size):
            z = bg.copy()
            if s:
                z[:, list(s)] = x_row[list(s)]
            v[frozenset(s)] = f(z).mean(axis=0)
    n_out = v[frozenset()].shape[0]
    phi = np.zeros((m, n_out))
    for i in range(m):
        others = [k for k in range(m) if k != i]
        for size in range(m):
            w = math.factorial(size) * math.factorial(m - size - 1) / math.factorial(m)
            for s in itertools.combinations(others, size):
                s = frozenset(s)
                phi[i] += w * (v[s | {i}] - v[s])
    return phi, v[frozenset()]


def run_exact(f_np, bg: np.ndarray, x: np.ndarray, notes: dict):
    bg64 = np.asarray(bg, dtype=np.float64)
    x64 = np.asarray(x, dtype=np.float64)
    masker = shap.maskers.Independent(bg64, max_samples=len(bg64))
    if masker.data.shape[0] != bg64.shape[0]:
        raise FixtureError("Independent masker subsampled the background")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        explainer = shap.explainers.Exact(f_np, masker)
        expl = explainer(x64, silent=True)
    phi = np.asarray(expl.values, dtype=np.float64)
    base = np.asarray(expl.base_values, dtype=np.float64)
    pred = f_np(x64)
    n_out = pred.shape[1]
    if phi.shape != (x.shape[0], x.shape[1], n_out):
        raise FixtureError(f"unexpected Exact shape {phi.shape}")
    if base.shape != (x.shape[0], n_out):
        raise FixtureError(f"unexpected Exact base_values shape {base.shape}")
    mean_bg = f_np(bg64).mean(axis=0)
    if np.abs(base - mean_bg[None, :]).max() > 1e-9:
        raise FixtureError("Exact base_values differ from the mean output over the background")
    eff = np.abs(base + phi.sum(axis=1) - pred).max()
    if eff >= EXACT_EFFICIENCY_TOL:
        raise FixtureError(f"Exact efficiency violated: {eff}")
    # independent brute force over all 2^M coalitions for every row
    max_bf = 0.0
    for r in range(x.shape[0]):
        bf_phi, bf_base = brute_force_shapley(f_np, x64[r], bg64)
        max_bf = max(max_bf, float(np.abs(bf_phi - phi[r]).max()), float(np.abs(bf_base - base[r]).max()))
    # Both are float64 sums of the same terms in other orders: equal to 1e-9 of the outputs'
    # size (a trained Q-network's outputs are in the hundreds).
    if max_bf > 1e-9 * max(1.0, float(np.abs(pred).max())):
        raise FixtureError(f"shap Exact differs from the numpy brute force by {max_bf}")
    notes["exact"] = {
        "arithmetic": "float64 numpy forward pass of the float32 weights (inputs promoted exactly)",
        "max_efficiency_residual": float(eff),
        "max_abs_diff_vs_numpy_brute_force_all_rows": max_bf,
        "warnings": sorted({short_warning(w) for w in caught}),
    }
    return base, pred, phi


# --------------------------------------------------------------------------
# case writer
# --------------------------------------------------------------------------


def write_case(
    out_root: Path,
    case: str,
    *,
    description: str,
    state_dict: dict,
    st_metadata: dict,
    seq: nn.Sequential,
    activation: str,
    dtype: str,
    bg: np.ndarray,
    x: np.ndarray,
    feature_names: list[str],
    output_names: list[str],
    extra_meta: dict,
    methods=("deepshap", "ig", "grad", "exact"),
    f_np=None,
):
    t0 = time.time()
    d = out_root / case
    d.mkdir(parents=True, exist_ok=True)
    for p in d.iterdir():
        if p.is_file():
            p.unlink()
    bg = np.ascontiguousarray(bg, dtype=np.float32)
    x = np.ascontiguousarray(x, dtype=np.float32)
    assert bg.shape[1] == x.shape[1] == len(feature_names)
    layers = linear_layers(seq)
    sizes = [layers[0].in_features] + [l.out_features for l in layers]
    assert sizes[-1] == len(output_names)

    tensors = {k: v.detach().contiguous().clone() for k, v in state_dict.items()}
    save_file(tensors, str(d / "model.safetensors"), metadata=st_metadata)
    canonicalize_safetensors_header(d / "model.safetensors", tensors, st_metadata)
    write_matrix_csv(d / "background.csv", feature_names, bg)
    write_matrix_csv(d / "inputs.csv", feature_names, x)

    # cross-check the float64 numpy forward against the float32 torch model
    if f_np is None:
        f_np = numpy_forward_f64(f64_layers(seq), ACTIVATIONS[activation][1])
    with torch.no_grad():
        y32 = seq(torch.tensor(x)).double().numpy()
    fwd_diff = float(np.abs(f_np(x) - y32).max())
    if fwd_diff > 1e-4:
        raise FixtureError(f"{case}: numpy forward differs from torch by {fwd_diff}")

    notes: dict = {}
    files = ["model.safetensors", "background.csv", "inputs.csv"]
    if "deepshap" in methods:
        base, pred, phi = run_deepshap(seq, bg, x, notes)
        write_result_csv(d / "deepshap.csv", feature_names, base, pred, phi)
        files.append("deepshap.csv")
    if "ig" in methods:
        base, pred, phi, _ = run_ig(seq, bg, x, notes)
        write_result_csv(d / "ig.csv", feature_names, base, pred, phi)
        files.append("ig.csv")
    if "grad" in methods:
        base, pred, phi = run_grad(seq, bg, x)
        write_result_csv(d / "grad.csv", feature_names, base, pred, phi)
        files.append("grad.csv")
    if "exact" in methods and x.shape[1] <= 8:
        base, pred, phi = run_exact(f_np, bg, x, notes)
        write_result_csv(d / "exact.csv", feature_names, base, pred, phi)
        files.append("exact.csv")

    meta = {
        "case": case,
        "description": description,
        "layer_sizes": sizes,
        "activation": activation,
        "dtype": dtype,
        "n_background": int(bg.shape[0]),
        "n_inputs": int(x.shape[0]),
        "output_names": output_names,
        "feature_names": feature_names,
        "versions": VERSIONS,
        "safetensors_metadata": st_metadata,
        "state_dict_keys": sorted(tensors.keys()),
        "files": files,
        "csv_format": "row,output,base_value,prediction,<features>; rows outer, outputs inner; repr(float(v))",
        "methods": {
            "deepshap": "shap.DeepExplainer(seq_model, torch.tensor(background)).shap_values(torch.tensor(inputs), "
            "check_additivity=True); float32; base_value = explainer.expected_value",
            "ig": f"captum IntegratedGradients(seq_model).attribute(inputs, baselines=background.mean(0, keepdim=True), "
            f"target=j, n_steps={IG_STEPS}, method='{IG_METHOD}'); float32; base_value = model(baseline)",
            "grad": "torch.autograd d output_j / d input at each input row; float32; base_value = model(baseline)",
            "exact": "shap.explainers.Exact(f_numpy, shap.maskers.Independent(background, "
            "max_samples=len(background))); only when n_features <= 8",
        },
        "numpy_vs_torch_forward_max_abs_diff": fwd_diff,
        "reference_notes": notes,
    }
    meta.update(extra_meta)
    (d / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=False) + "\n")
    for fn in files + ["meta.json"]:
        size = (d / fn).stat().st_size
        if size >= 200 * 1024:
            raise FixtureError(f"{case}/{fn} is {size} bytes (>= 200 KB)")
    log(f"  {case}: wrote {len(files) + 1} files in {time.time() - t0:.1f}s")
    return meta


# --------------------------------------------------------------------------
# rollouts
# --------------------------------------------------------------------------


def rollout(env_id: str, policy_fn, seed: int, max_steps: int | None = None):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    states = [np.asarray(obs, dtype=np.float32)]
    total = 0.0
    steps = 0
    while True:
        obs, r, term, trunc, _ = env.step(policy_fn(obs))
        total += float(r)
        steps += 1
        if term or trunc or (max_steps is not None and steps >= max_steps):
            break
        states.append(np.asarray(obs, dtype=np.float32))
    env.close()
    return np.stack(states), total


def collect_background(env_id, policy_fn, n, first_seed=1000, n_episodes=5, pick_seed=0):
    """States of n_episodes deterministic rollouts (seeds first_seed, ...),
    then n of them picked without replacement (fixed rng), in rollout order."""
    pool = []
    seeds = []
    seed = first_seed
    while len(seeds) < n_episodes or sum(len(p) for p in pool) < 2 * n:
        s, _ = rollout(env_id, policy_fn, seed)
        pool.append(s)
        seeds.append(seed)
        seed += 1
    pool = np.concatenate(pool)
    idx = np.sort(np.random.default_rng(pick_seed).choice(len(pool), size=n, replace=False))
    return pool[idx], {"rollout_seeds": seeds, "pool_size": int(len(pool)), "pick_rng_seed": pick_seed}


def collect_inputs(env_id, policy_fn, n, seed=2000):
    s, ret = rollout(env_id, policy_fn, seed)
    idx = np.unique(np.linspace(0, len(s) - 1, n).round().astype(int))
    if len(idx) < n:
        raise FixtureError(f"rollout seed {seed} too short ({len(s)} states) for {n} inputs")
    return s[idx], {"rollout_seed": seed, "episode_length": int(len(s)), "state_indices": idx.tolist()}


def evaluate(env_id, policy_fn, n=20, first_seed=3000):
    rets = [rollout(env_id, policy_fn, first_seed + k)[1] for k in range(n)]
    return float(np.mean(rets)), float(np.std(rets)), rets


# --------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------

CARTPOLE_FEATURES = ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"]
LUNAR_FEATURES = ["x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg_contact", "right_leg_contact"]


def ppo_actor(model: PPO, probe_seed: int = 5):
    """Actor of a two-hidden-layer tanh SB3 PPO MlpPolicy as an nn.Sequential
    (policy_net[0], Tanh, policy_net[2], Tanh, action_net), checked bit-for-bit
    against SB3's own forward and argmax against model.predict.
    Returns (policy, seq, act) with act(obs) -> deterministic action."""
    pol = model.policy.eval()
    pn = pol.mlp_extractor.policy_net
    seq = nn.Sequential(
        copy.deepcopy(pn[0]), nn.Tanh(), copy.deepcopy(pn[2]), nn.Tanh(), copy.deepcopy(pol.action_net)
    ).eval()
    assert isinstance(pn[1], nn.Tanh) and isinstance(pn[3], nn.Tanh) and len(pn) == 4

    def act(obs):
        with torch.no_grad():
            return int(seq(torch.as_tensor(obs, dtype=torch.float32)[None]).argmax(1).item())

    # the extracted actor must match SB3's own forward
    probe = np.random.default_rng(probe_seed).normal(size=(64, 4)).astype(np.float32)
    with torch.no_grad():
        pt = torch.tensor(probe)
        lat = pol.mlp_extractor.forward_actor(pol.extract_features(pt, pol.pi_features_extractor))
        sb3_logits = pol.action_net(lat)
        if not torch.allclose(sb3_logits, seq(pt), atol=0, rtol=0):
            raise FixtureError("extracted actor differs from SB3 policy")
    sb3_act = model.predict(probe, deterministic=True)[0]
    if not np.array_equal(sb3_act, seq(pt).argmax(1).numpy()):
        raise FixtureError("extracted actor argmax differs from model.predict")
    return pol, seq, act


def case_cartpole_ppo(out_root: Path):
    timesteps = 60_000
    t0 = time.time()
    model = PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=timesteps)
    train_s = time.time() - t0
    log(f"  PPO trained {model.num_timesteps} steps in {train_s:.0f}s")
    pol, seq, act = ppo_actor(model)
    mean_ret, std_ret, rets = evaluate("CartPole-v1", act)
    log(f"  PPO mean return over 20 episodes: {mean_ret:.1f} +- {std_ret:.1f}")
    bg, bg_info = collect_background("CartPole-v1", act, 100)
    x, x_info = collect_inputs("CartPole-v1", act, 16)
    return write_case(
        out_root,
        "cartpole_ppo",
        description="Actor of a stable-baselines3 PPO MlpPolicy trained on CartPole-v1; "
        "explained network = Sequential(policy_net[0], Tanh, policy_net[2], Tanh, action_net), "
        "outputs are the action logits.",
        state_dict=pol.state_dict(),
        st_metadata={"format": "stable-baselines3", "algo": "ppo", "activation": "tanh"},
        seq=seq,
        activation="tanh",
        dtype="float32",
        bg=bg,
        x=x,
        feature_names=CARTPOLE_FEATURES,
        output_names=["push_left", "push_right"],
        extra_meta={
            "explained_layers": ["mlp_extractor.policy_net.0", "mlp_extractor.policy_net.2", "action_net"],
            "training": {
                "algo": "PPO",
                "constructor": 'PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu")',
                "requested_timesteps": timesteps,
                "num_timesteps": int(model.num_timesteps),
                "eval_episodes": 20,
                "eval_seeds": "3000..3019",
                "eval_policy": "deterministic (argmax logits)",
                "mean_return": mean_ret,
                "std_return": std_ret,
                "returns": rets,
            },
            "background_source": {"env": "CartPole-v1", "policy": "deterministic", **bg_info},
            "inputs_source": {"env": "CartPole-v1", "policy": "deterministic", **x_info},
        },
    )


SMALL_PPO_NET_ARCH = dict(pi=[32, 32], vf=[64, 64])
SMALL_PPO_TARGET_RETURN = 475.0
SMALL_PPO_CHUNK = 20_000
SMALL_PPO_MAX_TIMESTEPS = 200_000


def case_cartpole_ppo_small(out_root: Path):
    """PPO with a 4-32-32-2 actor (for a 32-row microcontroller background
    buffer). Trained in chunks of SMALL_PPO_CHUNK steps, evaluated after each
    chunk (20 deterministic episodes, seeds 3000..3019); stops at the first
    chunk with mean return >= SMALL_PPO_TARGET_RETURN, else after
    SMALL_PPO_MAX_TIMESTEPS keeping the best evaluated policy."""
    t0 = time.time()
    model = PPO(
        "MlpPolicy", "CartPole-v1", seed=0, device="cpu", verbose=0, policy_kwargs=dict(net_arch=SMALL_PPO_NET_ARCH)
    )
    history = []
    best = None  # (mean_return, num_timesteps, policy state dict)
    while model.num_timesteps < SMALL_PPO_MAX_TIMESTEPS:
        model.learn(total_timesteps=SMALL_PPO_CHUNK, reset_num_timesteps=False)
        _, _, act = ppo_actor(model)
        mean_ret, std_ret, _ = evaluate("CartPole-v1", act)
        history.append({"num_timesteps": int(model.num_timesteps), "mean_return": mean_ret, "std_return": std_ret})
        log(f"  PPO-small {model.num_timesteps} steps ({time.time() - t0:.0f}s): mean return {mean_ret:.1f} +- {std_ret:.1f}")
        if best is None or mean_ret > best[0]:
            best = (mean_ret, int(model.num_timesteps), copy.deepcopy(model.policy.state_dict()))
        if mean_ret >= SMALL_PPO_TARGET_RETURN:
            break
    train_s = time.time() - t0
    reached = best[0] >= SMALL_PPO_TARGET_RETURN
    if best[1] != model.num_timesteps:
        model.policy.load_state_dict(best[2])
    if not reached:
        log(f"  WARNING: PPO-small did not reach {SMALL_PPO_TARGET_RETURN}; keeping best ({best[0]:.1f} at {best[1]} steps)")
    pol, seq, act = ppo_actor(model)
    sizes = [seq[0].in_features, seq[0].out_features, seq[2].out_features, seq[4].out_features]
    if sizes != [4, 32, 32, 2]:
        raise FixtureError(f"unexpected actor sizes {sizes}")

    mean_ret, std_ret, rets = evaluate("CartPole-v1", act)
    if mean_ret != best[0]:
        raise FixtureError(f"re-evaluation of the kept policy gives {mean_ret}, recorded {best[0]}")
    log(f"  PPO-small mean return over 20 episodes: {mean_ret:.1f} +- {std_ret:.1f} ({train_s:.0f}s training)")
    bg, bg_info = collect_background("CartPole-v1", act, 32)
    x, x_info = collect_inputs("CartPole-v1", act, 16)
    return write_case(
        out_root,
        "cartpole_ppo_small",
        description="Actor of a stable-baselines3 PPO MlpPolicy (net_arch pi=[32, 32], vf=[64, 64]) trained on "
        "CartPole-v1; explained network = Sequential(policy_net[0], Tanh, policy_net[2], Tanh, action_net) "
        "(4-32-32-2), outputs are the action logits. Background of 32 rollout states, sized for a "
        "microcontroller background buffer of 32 rows.",
        state_dict=pol.state_dict(),
        st_metadata={"format": "stable-baselines3", "algo": "ppo", "activation": "tanh"},
        seq=seq,
        activation="tanh",
        dtype="float32",
        bg=bg,
        x=x,
        feature_names=CARTPOLE_FEATURES,
        output_names=["push_left", "push_right"],
        extra_meta={
            "explained_layers": ["mlp_extractor.policy_net.0", "mlp_extractor.policy_net.2", "action_net"],
            "training": {
                "algo": "PPO",
                "constructor": 'PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu", '
                "policy_kwargs=dict(net_arch=dict(pi=[32, 32], vf=[64, 64])))",
                "schedule": f"model.learn(total_timesteps={SMALL_PPO_CHUNK}, reset_num_timesteps=False) repeated; "
                f"evaluated after each chunk; stop at the first mean return >= {SMALL_PPO_TARGET_RETURN} or at "
                f"{SMALL_PPO_MAX_TIMESTEPS} steps, keeping the best evaluated policy",
                "target_mean_return": SMALL_PPO_TARGET_RETURN,
                "target_reached": bool(reached),
                "num_timesteps": best[1],
                "history": history,
                "eval_episodes": 20,
                "eval_seeds": "3000..3019",
                "eval_policy": "deterministic (argmax logits)",
                "mean_return": mean_ret,
                "std_return": std_ret,
                "returns": rets,
            },
            "background_source": {"env": "CartPole-v1", "policy": "deterministic", **bg_info},
            "inputs_source": {"env": "CartPole-v1", "policy": "deterministic", **x_info},
        },
    )


def dqn_q_net(model: DQN) -> nn.Sequential:
    """The explained Sequential of a DQN with net_arch [128, 64, 32] (q_net.q_net), checked to
    equal SB3's QNetwork and model.predict on random probes."""
    pol = model.policy.eval()
    seq = copy.deepcopy(pol.q_net.q_net).eval()
    if [type(m) for m in seq] != [nn.Linear, nn.ReLU] * 3 + [nn.Linear]:
        raise FixtureError(f"unexpected q_net layout {seq}")
    probe = np.random.default_rng(6).normal(size=(64, seq[0].in_features)).astype(np.float32)
    with torch.no_grad():
        pt = torch.tensor(probe)
        if not torch.allclose(pol.q_net(pt), seq(pt), atol=0, rtol=0):
            raise FixtureError("extracted q_net differs from SB3 QNetwork")
    if not np.array_equal(model.predict(probe, deterministic=True)[0], seq(pt).argmax(1).numpy()):
        raise FixtureError("q_net argmax differs from model.predict")
    return seq


def case_lunarlander_dqn(out_root: Path):
    timesteps = 50_000
    env_id = "LunarLander-v3" if HAVE_BOX2D else "CartPole-v1"
    t0 = time.time()
    model = DQN(
        "MlpPolicy", env_id, policy_kwargs=dict(net_arch=[128, 64, 32]), seed=0, device="cpu", verbose=0
    )
    model.learn(total_timesteps=timesteps)
    log(f"  DQN trained {model.num_timesteps} steps on {env_id} in {time.time() - t0:.0f}s")
    pol = model.policy.eval()
    seq = dqn_q_net(model)

    def act(obs):
        with torch.no_grad():
            return int(seq(torch.as_tensor(obs, dtype=torch.float32)[None]).argmax(1).item())

    mean_ret, std_ret, rets = evaluate(env_id, act)
    log(f"  DQN mean return over 20 episodes: {mean_ret:.1f} +- {std_ret:.1f}")
    bg, bg_info = collect_background(env_id, act, 200)
    x, x_info = collect_inputs(env_id, act, 16)
    if HAVE_BOX2D:
        features = LUNAR_FEATURES
        outputs = ["noop", "fire_left", "fire_main", "fire_right"]
        note = None
    else:  # pragma: no cover
        features = CARTPOLE_FEATURES
        outputs = ["push_left", "push_right"]
        note = "Box2D could not be installed: this is the same DQN recipe on CartPole-v1, NOT LunarLander."
    extra = {
        "explained_layers": ["q_net.q_net.0", "q_net.q_net.2", "q_net.q_net.4", "q_net.q_net.6"],
        "training": {
            "algo": "DQN",
            "env": env_id,
            "constructor": f'DQN("MlpPolicy", "{env_id}", policy_kwargs=dict(net_arch=[128, 64, 32]), seed=0, device="cpu")',
            "requested_timesteps": timesteps,
            "num_timesteps": int(model.num_timesteps),
            "eval_episodes": 20,
            "eval_seeds": "3000..3019",
            "eval_policy": "deterministic (argmax Q)",
            "mean_return": mean_ret,
            "std_return": std_ret,
            "returns": rets,
            "note": "briefly trained; quality is not the point",
        },
        "background_source": {"env": env_id, "policy": "deterministic", **bg_info},
        "inputs_source": {"env": env_id, "policy": "deterministic", **x_info},
    }
    if note:
        extra["env_fallback_note"] = note
    return write_case(
        out_root,
        "lunarlander_dqn",
        description=f"Q-network of a stable-baselines3 DQN (net_arch [128, 64, 32], relu) trained briefly on {env_id}; "
        "explained network = q_net.q_net, outputs are Q-values.",
        state_dict=pol.state_dict(),
        st_metadata={"format": "stable-baselines3", "algo": "dqn", "activation": "relu"},
        seq=seq,
        activation="relu",
        dtype="float32",
        bg=bg,
        x=x,
        feature_names=features,
        output_names=outputs,
        extra_meta=extra,
    )


# A DQN trained as a user deploys one: rl-baselines3-zoo's DQN hyperparameters for LunarLander
# with the shipped network's shape, trained in chunks until the deterministic policy's mean
# return over 20 evaluation episodes reaches the target, then judged on 100 fresh episodes.
TRAINED_DQN_TARGET_RETURN = 230.0
TRAINED_DQN_CHUNK = 50_000
TRAINED_DQN_MAX_TIMESTEPS = 1_000_000
TRAINED_DQN_KWARGS = dict(
    learning_rate=6.3e-4,
    batch_size=128,
    buffer_size=50_000,
    learning_starts=0,
    gamma=0.99,
    target_update_interval=250,
    train_freq=4,
    gradient_steps=-1,
    exploration_fraction=0.12,
    exploration_final_eps=0.1,
)


def case_lunarlander_dqn_trained(out_root: Path):
    if not HAVE_BOX2D:
        raise FixtureError("lunarlander_dqn_trained needs Box2D (pip install Box2D pygame)")
    env_id = "LunarLander-v3"
    # Epsilon falls over the zoo's first 12,000 steps as it does there. SB3 measures the
    # schedule's progress within each learn() call (the first chunk runs from 1 to 0; later ones
    # start below 0.5, past the exploration phase), so the fraction is of the first chunk.
    kwargs = dict(TRAINED_DQN_KWARGS)
    kwargs["exploration_fraction"] = kwargs["exploration_fraction"] * 100_000 / TRAINED_DQN_CHUNK
    model = DQN(
        "MlpPolicy", env_id, policy_kwargs=dict(net_arch=[128, 64, 32]), seed=0, device="cpu", verbose=0, **kwargs
    )
    t0 = time.time()
    history = []
    pol = model.policy.eval()

    def act(obs):
        with torch.no_grad():
            return int(pol.q_net(torch.as_tensor(obs, dtype=torch.float32)[None]).argmax(1).item())

    while model.num_timesteps < TRAINED_DQN_MAX_TIMESTEPS:
        # total_timesteps is the end of the whole schedule: chunks continue one run.
        model.learn(total_timesteps=TRAINED_DQN_CHUNK, reset_num_timesteps=False)
        pol.eval()
        mean_ret, std_ret, _ = evaluate(env_id, act)
        history.append({"timesteps": int(model.num_timesteps), "mean_return_20": mean_ret, "std": std_ret})
        log(f"  DQN {model.num_timesteps} steps ({time.time() - t0:.0f}s): mean return {mean_ret:.1f} +- {std_ret:.1f}")
        if mean_ret >= TRAINED_DQN_TARGET_RETURN:
            break
    else:
        raise FixtureError(f"DQN did not reach a mean return of {TRAINED_DQN_TARGET_RETURN} in {TRAINED_DQN_MAX_TIMESTEPS} steps")
    seq = dqn_q_net(model)
    # Judged on 100 episodes the training never saw.
    final_mean, final_std, final_rets = evaluate(env_id, act, n=100, first_seed=5000)
    log(f"  DQN mean return over 100 fresh episodes: {final_mean:.1f} +- {final_std:.1f}")
    if final_mean < 200.0:
        raise FixtureError(f"DQN mean return over 100 episodes is {final_mean:.1f} < 200")
    bg, bg_info = collect_background(env_id, act, 200)
    x, x_info = collect_inputs(env_id, act, 150)
    zoo = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
    return write_case(
        out_root,
        "lunarlander_dqn_trained",
        description="Q-network of a stable-baselines3 DQN (net_arch [128, 64, 32], relu) trained on LunarLander-v3 "
        "to a mean return >= 200 (rl-baselines3-zoo hyperparameters); explained network = q_net.q_net, "
        "outputs are Q-values.",
        state_dict=pol.state_dict(),
        st_metadata={"format": "stable-baselines3", "algo": "dqn", "activation": "relu"},
        seq=seq,
        activation="relu",
        dtype="float32",
        bg=bg,
        x=x,
        feature_names=LUNAR_FEATURES,
        output_names=["noop", "fire_left", "fire_main", "fire_right"],
        extra_meta={
            "explained_layers": ["q_net.q_net.0", "q_net.q_net.2", "q_net.q_net.4", "q_net.q_net.6"],
            "training": {
                "algo": "DQN",
                "env": env_id,
                "constructor": f'DQN("MlpPolicy", "{env_id}", policy_kwargs=dict(net_arch=[128, 64, 32]), '
                f'seed=0, device="cpu", {zoo})',
                "chunks": f"learn({TRAINED_DQN_CHUNK}, reset_num_timesteps=False) until the 20-episode mean "
                f">= {TRAINED_DQN_TARGET_RETURN}",
                "num_timesteps": int(model.num_timesteps),
                "seconds": round(time.time() - t0),
                "history": history,
                "eval_episodes": 100,
                "eval_seeds": "5000..5099",
                "eval_policy": "deterministic (argmax Q)",
                "mean_return": final_mean,
                "std_return": final_std,
                "returns": final_rets,
            },
            "background_source": {"env": env_id, "policy": "deterministic", **bg_info},
            "inputs_source": {"env": env_id, "policy": "deterministic", **x_info},
        },
    )


RANDOM_CASES = {
    # name: (seed, sizes, activation)
    "random_relu": (101, [6, 32, 16, 3], "relu"),
    "random_tanh": (102, [5, 24, 24, 24, 2], "tanh"),
    "random_sigmoid": (103, [7, 16, 4], "sigmoid"),
    "random_relu_deep": (104, [10, 20, 20, 20, 20, 3], "relu"),
    "random_identity": (105, [4, 8, 2], "identity"),
}


def build_random(name: str):
    seed, sizes, activation = RANDOM_CASES[name]
    torch.manual_seed(seed)
    act_cls = ACTIVATIONS[activation][0]
    mods: list[nn.Module] = []
    for k in range(len(sizes) - 1):
        mods.append(nn.Linear(sizes[k], sizes[k + 1]))
        if k + 2 < len(sizes):
            mods.append(act_cls())
    seq = nn.Sequential(*mods).eval()
    rng = np.random.default_rng(seed)
    bg = rng.standard_normal((30, sizes[0])).astype(np.float32)
    x = (rng.standard_normal((12, sizes[0])) * 1.5).astype(np.float32)
    return seq, bg, x, seed, sizes, activation


def case_random(out_root: Path, name: str):
    seq, bg, x, seed, sizes, activation = build_random(name)
    return write_case(
        out_root,
        name,
        description=f"Random nn.Sequential MLP {'-'.join(map(str, sizes))} ({activation}), torch default init "
        f"after torch.manual_seed({seed}); background = 30 rows N(0,1), inputs = 12 rows N(0,1)*1.5 "
        f"(numpy default_rng({seed})).",
        state_dict=seq.state_dict(),
        st_metadata={"activation": activation},
        seq=seq,
        activation=activation,
        dtype="float32",
        bg=bg,
        x=x,
        feature_names=[f"f{i}" for i in range(sizes[0])],
        output_names=[f"y{i}" for i in range(sizes[-1])],
        extra_meta={"torch_seed": seed, "data_seed": seed},
    )


def numpy_forward_modules(seq: nn.Sequential):
    """Float64 numpy forward pass of every module of ``seq`` (Linear, eval-mode BatchNorm1d,
    the activations of MORE_ACTIVATIONS and ReLU), written from PyTorch's definitions."""
    by_class = {type(MORE_ACTIVATIONS[k][0]()).__name__: MORE_ACTIVATIONS[k][1] for k in MORE_ACTIVATIONS}
    by_class["ReLU"] = ACTIVATIONS["relu"][1]
    steps = []
    for m in seq:
        name = type(m).__name__
        if name == "Linear":
            w, b = m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy()
            steps.append(lambda h, w=w, b=b: h @ w.T + b)
        elif name == "BatchNorm1d":
            mean, var = m.running_mean.double().numpy().copy(), m.running_var.double().numpy().copy()
            g, beta = m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy()
            steps.append(lambda h, mean=mean, var=var, g=g, beta=beta, eps=m.eps: (h - mean) / np.sqrt(var + eps) * g + beta)
        elif name == "GELU":
            steps.append(MORE_ACTIVATIONS["gelu_tanh" if m.approximate == "tanh" else "gelu"][1])
        else:
            steps.append(by_class[name])

    def f(x):
        h = np.asarray(x, dtype=np.float64)
        for step in steps:
            h = step(h)
        return h

    return f


MORE_CASES = {
    # name: (seed, sizes, activation key of MORE_ACTIVATIONS)
    "random_leaky_relu": (111, [6, 24, 16, 3], "leaky_relu"),
    "random_elu": (112, [5, 20, 20, 2], "elu"),
    "random_selu": (113, [5, 16, 16, 2], "selu"),
    "random_silu": (114, [6, 20, 12, 2], "silu"),
    "random_gelu": (115, [5, 24, 12, 3], "gelu"),
    "random_gelu_tanh": (116, [5, 24, 12, 3], "gelu_tanh"),
    "random_softplus": (117, [6, 16, 16, 2], "softplus"),
    "random_hardtanh": (118, [5, 16, 16, 2], "hardtanh"),
}


def case_more(out_root: Path, name: str):
    seed, sizes, key = MORE_CASES[name]
    make, _, spelling = MORE_ACTIVATIONS[key]
    torch.manual_seed(seed)
    mods: list[nn.Module] = []
    for k in range(len(sizes) - 1):
        mods.append(nn.Linear(sizes[k], sizes[k + 1]))
        if k + 2 < len(sizes):
            mods.append(make())
    seq = nn.Sequential(*mods).eval()
    rng = np.random.default_rng(seed)
    bg = rng.standard_normal((30, sizes[0])).astype(np.float32)
    x = (rng.standard_normal((12, sizes[0])) * 1.5).astype(np.float32)
    # Exact zeros and a repeated background row: units at the kinks, references equal to inputs.
    x[0, :2] = 0.0
    x[1] = bg[3]
    return write_case(
        out_root,
        name,
        description=f"Random nn.Sequential MLP {'-'.join(map(str, sizes))} ({mods[1]!r}), torch default init "
        f"after torch.manual_seed({seed}); background = 30 rows N(0,1), inputs = 12 rows N(0,1)*1.5 "
        f"(numpy default_rng({seed})), input 0 with two zeros, input 1 equal to background row 3.",
        state_dict=seq.state_dict(),
        st_metadata={"activation": spelling},
        seq=seq,
        activation=spelling,
        dtype="float32",
        bg=bg,
        x=x,
        feature_names=[f"f{i}" for i in range(sizes[0])],
        output_names=[f"y{i}" for i in range(sizes[-1])],
        extra_meta={"torch_seed": seed, "data_seed": seed, "exact_forward": "numpy_forward_modules (float64)"},
        f_np=numpy_forward_modules(seq),
    )


def case_batchnorm(out_root: Path):
    """BatchNorm1d in all three places a policy has one: on the raw input, right after a Linear
    (before its activation) and after an activation; eval mode, running statistics set."""
    seed = 119
    torch.manual_seed(seed)
    seq = nn.Sequential(
        nn.BatchNorm1d(6),
        nn.Linear(6, 16),
        nn.BatchNorm1d(16),
        nn.ReLU(),
        nn.Linear(16, 12),
        nn.ReLU(),
        nn.BatchNorm1d(12),
        nn.Linear(12, 3),
    )
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in seq:
            if isinstance(m, nn.BatchNorm1d):
                n = m.num_features
                m.running_mean.copy_(torch.randn(n, generator=gen) * 0.7)
                m.running_var.copy_(torch.rand(n, generator=gen) * 1.5 + 0.25)
                m.weight.copy_(torch.rand(n, generator=gen) + 0.5)
                m.bias.copy_(torch.randn(n, generator=gen) * 0.3)
                m.num_batches_tracked.fill_(100)
    seq.eval()
    rng = np.random.default_rng(seed)
    bg = rng.standard_normal((30, 6)).astype(np.float32)
    x = (rng.standard_normal((12, 6)) * 1.5).astype(np.float32)
    return write_case(
        out_root,
        "random_batchnorm",
        description="nn.Sequential BatchNorm1d(6), Linear(6,16), BatchNorm1d(16), ReLU, Linear(16,12), ReLU, "
        f"BatchNorm1d(12), Linear(12,3) in eval mode; torch.manual_seed({seed}) init, running statistics and affine "
        "parameters drawn from torch.Generator(seed); background 30 rows N(0,1), inputs 12 rows N(0,1)*1.5.",
        state_dict=seq.state_dict(),
        st_metadata={"activation": "relu"},
        seq=seq,
        activation="relu",
        dtype="float32",
        bg=bg,
        x=x,
        feature_names=[f"f{i}" for i in range(6)],
        output_names=[f"y{i}" for i in range(3)],
        extra_meta={"torch_seed": seed, "data_seed": seed, "batch_norm_eps": 1e-5, "exact_forward": "numpy_forward_modules (float64)"},
        f_np=numpy_forward_modules(seq),
    )


DTYPE_VARIANTS = {
    "random_tanh_f64": torch.float64,
    "random_tanh_f16": torch.float16,
    "random_tanh_bf16": torch.bfloat16,
}


def case_dtype_variant(out_root: Path, name: str):
    dtype = DTYPE_VARIANTS[name]
    seq, bg, x, seed, sizes, activation = build_random("random_tanh")
    stored = {k: v.detach().to(dtype) for k, v in seq.state_dict().items()}
    rounded = copy.deepcopy(seq)
    rounded.load_state_dict({k: v.to(torch.float32) for k, v in stored.items()})
    rounded.eval()
    n_changed = sum(
        int((a != b).sum()) for a, b in zip(seq.state_dict().values(), rounded.state_dict().values())
    )
    dname = str(dtype).replace("torch.", "")
    return write_case(
        out_root,
        name,
        description=f"random_tanh (same seed, same background/inputs) with its weights stored as {dname}; expected "
        f"values computed with the weights rounded to {dname} and cast back to float32, so they describe exactly "
        "the weights in the file.",
        state_dict=stored,
        st_metadata={"activation": activation},
        seq=rounded,
        activation=activation,
        dtype=dname,
        bg=bg,
        x=x,
        feature_names=[f"f{i}" for i in range(sizes[0])],
        output_names=[f"y{i}" for i in range(sizes[-1])],
        extra_meta={
            "base_case": "random_tanh",
            "torch_seed": seed,
            "data_seed": seed,
            "weights_changed_by_rounding": n_changed,
            "expected_values_model": f"float32 model with weights = float32({dname}(random_tanh weights))",
        },
        methods=("deepshap",),
    )


ALL_CASES = (
    ["cartpole_ppo", "cartpole_ppo_small", "lunarlander_dqn", "lunarlander_dqn_trained"]
    + list(RANDOM_CASES)
    + list(DTYPE_VARIANTS)
    + list(MORE_CASES)
    + ["random_batchnorm"]
)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "fixtures" / "mlp")
    ap.add_argument("--only", nargs="*", choices=ALL_CASES, help="only these cases")
    args = ap.parse_args(argv)
    cases = args.only or ALL_CASES
    args.out.mkdir(parents=True, exist_ok=True)
    log(f"versions: {json.dumps(VERSIONS)}; box2d available: {HAVE_BOX2D}")
    t0 = time.time()
    for c in cases:
        log(f"[{c}]")
        if c == "cartpole_ppo":
            case_cartpole_ppo(args.out)
        elif c == "cartpole_ppo_small":
            case_cartpole_ppo_small(args.out)
        elif c == "lunarlander_dqn":
            case_lunarlander_dqn(args.out)
        elif c == "lunarlander_dqn_trained":
            case_lunarlander_dqn_trained(args.out)
        elif c in RANDOM_CASES:
            case_random(args.out, c)
        elif c in MORE_CASES:
            case_more(args.out, c)
        elif c == "random_batchnorm":
            case_batchnorm(args.out)
        else:
            case_dtype_variant(args.out, c)
    log(f"done in {time.time() - t0:.0f}s")


if __name__ == "__main__":
    try:
        main()
    except FixtureError as e:
        print(f"FIXTURE CHECK FAILED: {e}", file=sys.stderr)
        sys.exit(1)
