#!/usr/bin/env python3
"""ONNX fixtures for embex's ONNX reader of dense networks (io/src/mlp/onnx.rs).

Run as:

    /opt/refvenv/bin/python tools/onnx_fixtures.py [--out fixtures/onnx]

Packages (pinned; installed into /opt/refvenv next to torch 2.15.0 / shap 0.51.0):

    onnx==1.23.2  onnxruntime==1.32.0  onnxscript==0.7.2  (torch.onnx's dynamo exporter)

Every expected value comes from the reference tools: attributions from
``shap.DeepExplainer`` on the torch model that was exported, predictions from
``onnxruntime`` on the exported file. Nothing here calls embex. Deterministic:
fixed seeds, one thread, CPU only.

Per case it writes ``fixtures/onnx/<case>/``:

* ``model.onnx``         ``torch.onnx.export`` of the torch model (exporter per case in meta.json)
* ``model.safetensors``  the same weights as an nn.Sequential state dict (new cases only; the
                         two trained policies already have theirs in fixtures/mlp/<case>/)
* ``background.csv``, ``inputs.csv``  (new cases only; the trained policies reuse
                         fixtures/mlp/<case>/{background,inputs}.csv, named in meta.json)
* ``deepshap.csv``       shap.DeepExplainer(net, bg).shap_values(x, check_additivity=True),
                         in embex's CLI format ``row,output,base_value,prediction,<features>``.
                         With a Softmax at the end, ``net`` is the network *before* the softmax:
                         embex explains the logits.
* ``predictions.csv``    ``row,output,prediction[,probability]``: onnxruntime's value of the
                         softmax's input (logits) or of the graph output, and with a softmax
                         its output (probabilities).
* ``meta.json``          versions, exporter, ops in the graph, sources of the CSVs.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import sys
import warnings
from pathlib import Path

os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch
import torch.nn as nn

torch.set_num_threads(1)

import onnx
import onnxruntime as ort
import onnxscript
import safetensors
import shap
from onnx import helper, numpy_helper
from safetensors.torch import save_file

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mlp import load_seq as rebuild_seq  # noqa: E402  (the explained Sequential of a fixtures/mlp case)

REPO = Path(__file__).resolve().parent.parent
ADDITIVITY_TOL = 1e-4

VERSIONS = {
    "python": platform.python_version(),
    "torch": torch.__version__,
    "shap": shap.__version__,
    "numpy": np.__version__,
    "onnx": onnx.__version__,
    "onnxruntime": ort.__version__,
    "onnxscript": onnxscript.__version__,
    "safetensors": safetensors.__version__,
}



def fmt(v) -> str:
    return repr(float(v))


def write_matrix_csv(path: Path, names, x) -> None:
    lines = [",".join(names)] + [",".join(fmt(v) for v in r) for r in x]
    path.write_text("\n".join(lines) + "\n")


def read_matrix_csv(path: Path):
    lines = path.read_text().strip().splitlines()
    names = lines[0].split(",")
    x = np.array([[float(v) for v in l.split(",")] for l in lines[1:]], dtype=np.float32)
    return names, x


def write_result_csv(path: Path, names, base, pred, phi) -> None:
    """base, pred: (rows, outputs); phi: (rows, features, outputs)."""
    rows, nf, no = phi.shape
    lines = ["row,output,base_value,prediction," + ",".join(names)]
    for r in range(rows):
        for o in range(no):
            vals = [str(r), str(o), fmt(base[r, o]), fmt(pred[r, o])] + [fmt(phi[r, i, o]) for i in range(nf)]
            lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")


class MatMulAdd(nn.Module):
    """``x @ w + b`` (or ``b + x @ w``): exported as ONNX MatMul + Add instead of Gemm."""

    def __init__(self, inputs: int, outputs: int, bias_first: bool):
        super().__init__()
        lin = nn.Linear(inputs, outputs)  # torch's default init, as nn.Linear
        self.w = nn.Parameter(lin.weight.detach().t().contiguous())
        self.b = nn.Parameter(lin.bias.detach().clone())
        self.bias_first = bias_first

    def forward(self, x):
        return self.b + x @ self.w if self.bias_first else x @ self.w + self.b


def export(net: nn.Module, n_in: int, path: Path, dynamo: bool) -> dict:
    """torch.onnx.export with a dynamic batch axis; returns how it was called."""
    x = torch.zeros(3, n_in)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if dynamo:
            batch = torch.export.Dim("batch")
            prog = torch.onnx.export(
                net, (x,), dynamo=True, input_names=["obs"], output_names=["out"],
                dynamic_shapes=({0: batch},), external_data=False,
            )
            prog.save(str(path), external_data=False)
            call = "torch.onnx.export(net, (x,), dynamo=True, dynamic_shapes=({0: batch},)).save(path)"
        else:
            torch.onnx.export(
                net, (x,), str(path), dynamo=False, input_names=["obs"], output_names=["out"],
                dynamic_axes={"obs": {0: "batch"}, "out": {0: "batch"}},
            )
            call = "torch.onnx.export(net, (x,), path, dynamo=False, dynamic_axes={'obs': {0: 'batch'}})"
    model = onnx.load(str(path))
    onnx.checker.check_model(model, full_check=True)
    return {
        "exporter": "dynamo (torch.export + onnxscript)" if dynamo else "torchscript (dynamo=False)",
        "call": call,
        "opset": [[o.domain, o.version] for o in model.opset_import],
        "ir_version": model.ir_version,
        "nodes": [[n.op_type, n.name] for n in model.graph.node],
        "initializers": {i.name: list(i.dims) for i in model.graph.initializer},
    }


def ort_outputs(path: Path, x: np.ndarray, softmax_at_end: bool):
    """onnxruntime's prediction (the softmax's input when there is one) and probabilities."""
    model = onnx.load(str(path))
    probs = None
    if softmax_at_end:
        last = model.graph.node[-1]
        assert last.op_type == "Softmax", last.op_type
        logits = last.input[0]
        model.graph.output.append(helper.make_empty_tensor_value_info(logits))
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(model.SerializeToString(), opts, providers=["CPUExecutionProvider"])
    outs = sess.run(None, {sess.get_inputs()[0].name: x})
    if softmax_at_end:
        return outs[1], outs[0]
    return outs[0], probs


# shap 0.51 lists no DeepExplainer handler for these modules; its own rescale rule for
# elementwise functions (nonlinear_1d) is registered for them, as tools/mlp_fixtures.py does.
SHAP_UNLISTED = ("SiLU", "Hardtanh")


def deepshap(net: nn.Module, bg: np.ndarray, x: np.ndarray):
    from shap.explainers._deep import deep_pytorch

    for m in net.modules():
        if type(m).__name__ in SHAP_UNLISTED:
            deep_pytorch.op_handler.setdefault(type(m).__name__, deep_pytorch.nonlinear_1d)
    net = copy.deepcopy(net).eval()
    bg_t, x_t = torch.tensor(bg), torch.tensor(x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        e = shap.DeepExplainer(net, bg_t)
        phi = np.asarray(e.shap_values(x_t, check_additivity=True))
    with torch.no_grad():
        pred = net(x_t).numpy()
    base = np.tile(np.asarray(e.expected_value, dtype=np.float32).reshape(-1), (x.shape[0], 1))
    resid = float(np.abs(base + phi.sum(axis=1) - pred).max())
    assert resid < ADDITIVITY_TOL, resid
    return base, pred, phi, resid


def write_case(out: Path, case: str, *, net, explained, bg, x, names, dynamo, description,
               data_from=None, state_dict=None, st_metadata=None, softmax=False, onnx_model=None,
               extra=None):
    d = out / case
    d.mkdir(parents=True, exist_ok=True)
    for p in d.iterdir():
        p.unlink()
    if onnx_model is None:
        info = export(net, x.shape[1], d / "model.onnx", dynamo)
    else:  # built with onnx.helper: torch does not export these attributes
        onnx.checker.check_model(onnx_model, full_check=True)
        onnx.save(onnx_model, str(d / "model.onnx"))
        info = {
            "exporter": "onnx.helper (hand-built graph)",
            "opset": [[o.domain, o.version] for o in onnx_model.opset_import],
            "ir_version": onnx_model.ir_version,
            "nodes": [[n.op_type, n.name] for n in onnx_model.graph.node],
            "initializers": {i.name: list(i.dims) for i in onnx_model.graph.initializer},
        }
    files = ["model.onnx"]
    if data_from is None:
        write_matrix_csv(d / "background.csv", names, bg)
        write_matrix_csv(d / "inputs.csv", names, x)
        files += ["background.csv", "inputs.csv"]
    if state_dict is not None:
        tensors = {k: v.detach().contiguous().clone() for k, v in state_dict.items()}
        save_file(tensors, str(d / "model.safetensors"), metadata=st_metadata)
        files.append("model.safetensors")

    base, pred, phi, resid = deepshap(explained, bg, x)
    write_result_csv(d / "deepshap.csv", names, base, pred, phi)
    ort_pred, ort_prob = ort_outputs(d / "model.onnx", x, softmax)
    lines = ["row,output,prediction" + (",probability" if softmax else "")]
    for r in range(x.shape[0]):
        for o in range(ort_pred.shape[1]):
            vals = [str(r), str(o), fmt(ort_pred[r, o])] + ([fmt(ort_prob[r, o])] if softmax else [])
            lines.append(",".join(vals))
    (d / "predictions.csv").write_text("\n".join(lines) + "\n")
    files += ["deepshap.csv", "predictions.csv"]
    torch_vs_ort = float(np.abs(pred.astype(np.float64) - ort_pred).max())
    assert torch_vs_ort < 1e-5, torch_vs_ort

    meta = {
        "case": case,
        "description": description,
        "versions": VERSIONS,
        "export": info,
        "softmax_at_end": softmax,
        "explained_outputs": "logits (the Softmax's input)" if softmax else "the graph output",
        "feature_names": names,
        "n_background": int(bg.shape[0]),
        "n_inputs": int(x.shape[0]),
        "background": f"fixtures/{data_from}/background.csv" if data_from else f"fixtures/onnx/{case}/background.csv",
        "inputs": f"fixtures/{data_from}/inputs.csv" if data_from else f"fixtures/onnx/{case}/inputs.csv",
        "safetensors": f"fixtures/{data_from}/model.safetensors" if data_from else
        (f"fixtures/onnx/{case}/model.safetensors" if state_dict is not None else None),
        "files": files + ["meta.json"],
        "methods": {
            "deepshap": "shap.DeepExplainer(net, torch.tensor(background)).shap_values(torch.tensor(inputs), "
            "check_additivity=True), net = the exported torch module without a final Softmax; "
            "base_value = explainer.expected_value; prediction = net(inputs) in torch",
            "predictions": "onnxruntime.InferenceSession(model.onnx, CPUExecutionProvider, 1 thread).run on "
            "inputs.csv as float32; with a final Softmax its input is added as a graph output (logits) and "
            "'probability' is the graph's own output",
        },
        "deepshap_max_additivity_residual": resid,
        "torch_vs_onnxruntime_max_abs_diff": torch_vs_ort,
    }
    meta.update(extra or {})
    (d / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    for f in files:
        assert (d / f).stat().st_size < 200 * 1024, f
    print(f"{case}: {[n[0] for n in info['nodes']]}, additivity {resid:.1e}, torch vs ort {torch_vs_ort:.1e}")


def case_policy(out: Path, case: str, dynamo: bool):
    src = REPO / "fixtures" / "mlp" / case
    seq = rebuild_seq(src)
    names, bg = read_matrix_csv(src / "background.csv")
    _, x = read_matrix_csv(src / "inputs.csv")
    write_case(
        out, case, net=seq, explained=seq, bg=bg, x=x, names=names, dynamo=dynamo,
        description=f"fixtures/mlp/{case}'s explained nn.Sequential (rebuilt from its model.safetensors "
        "as tools/bench_mlp.py's load_seq does) exported to ONNX; background and inputs are that case's CSVs.",
        data_from=f"mlp/{case}",
    )


def case_softmax_sigmoid(out: Path):
    """Sigmoid hidden layers, a Softmax at the end; Gemm, MatMul+Add and Add(bias, MatMul) layers."""
    torch.manual_seed(11)
    body = nn.Sequential(
        nn.Linear(6, 16), nn.Sigmoid(), MatMulAdd(16, 12, bias_first=False), nn.Sigmoid(),
        MatMulAdd(12, 5, bias_first=True),
    ).eval()
    net = nn.Sequential(*body, nn.Softmax(dim=-1)).eval()
    rng = np.random.default_rng(11)
    bg = rng.standard_normal((40, 6)).astype(np.float32)
    x = (rng.standard_normal((12, 6)) * 1.5).astype(np.float32)
    sd = {
        "0.weight": body[0].weight, "0.bias": body[0].bias,
        "2.weight": body[2].w.t(), "2.bias": body[2].b,
        "4.weight": body[4].w.t(), "4.bias": body[4].b,
    }
    write_case(
        out, "softmax_sigmoid", net=net, explained=body, bg=bg, x=x, names=[f"f{i}" for i in range(6)],
        dynamo=True, softmax=True, state_dict=sd, st_metadata={"activation": "sigmoid"},
        description="Random 6-16-12-5 network, sigmoid hidden layers, Softmax at the end (torch.manual_seed(11)); "
        "layer 0 nn.Linear (Gemm), layer 2 x @ w + b (MatMul, Add), layer 4 b + x @ w (MatMul, Add(bias, .)); "
        "background 40 rows N(0,1), inputs 12 rows N(0,1)*1.5 (numpy default_rng(11)); model.safetensors: "
        "the same weights as an nn.Sequential state dict (the logits network).",
    )


def case_flatten(out: Path):
    torch.manual_seed(12)
    body = nn.Sequential(nn.Linear(5, 10), nn.ReLU(), nn.Linear(10, 3)).eval()
    net = nn.Sequential(nn.Flatten(), *body).eval()
    rng = np.random.default_rng(12)
    bg = rng.standard_normal((30, 5)).astype(np.float32)
    x = (rng.standard_normal((10, 5)) * 1.5).astype(np.float32)
    sd = {"0.weight": body[0].weight, "0.bias": body[0].bias, "2.weight": body[2].weight, "2.bias": body[2].bias}
    write_case(
        out, "flatten_relu", net=net, explained=net, bg=bg, x=x, names=[f"f{i}" for i in range(5)],
        dynamo=False, state_dict=sd, st_metadata={"activation": "relu"},
        description="nn.Sequential(nn.Flatten(), Linear(5, 10), ReLU, Linear(10, 3)), torch.manual_seed(12), "
        "exported with the TorchScript exporter (dynamo=False), which keeps the Flatten node (the dynamo "
        "exporter drops it); background 30 rows N(0,1), inputs 10 rows N(0,1)*1.5 (default_rng(12)).",
    )


def case_gemm_attrs(out: Path):
    """Gemm with alpha, beta and transB=0, which torch never writes: built with onnx.helper."""
    rng = np.random.default_rng(13)
    sizes = [4, 7, 2]
    alpha, beta = 0.5, 2.0
    nodes, inits = [], []
    value = "obs"
    # layer 0: Gemm(alpha, beta, transB=0), B is [in, out]; layer 1: Gemm(transB=1) then Identity
    b0 = rng.standard_normal((4, 7)).astype(np.float32)
    c0 = (rng.standard_normal(7) * 0.1).astype(np.float32)
    b1 = rng.standard_normal((2, 7)).astype(np.float32)
    c1 = (rng.standard_normal((1, 2)) * 0.1).astype(np.float32)
    inits += [numpy_helper.from_array(b0, "B0"), numpy_helper.from_array(c0, "C0"),
              numpy_helper.from_array(b1, "B1"), numpy_helper.from_array(c1, "C1")]
    nodes.append(helper.make_node("Gemm", ["obs", "B0", "C0"], ["h0"], name="gemm0", alpha=alpha, beta=beta, transB=0))
    nodes.append(helper.make_node("Tanh", ["h0"], ["a0"], name="tanh0"))
    nodes.append(helper.make_node("Gemm", ["a0", "B1", "C1"], ["h1"], name="gemm1", transB=1))
    nodes.append(helper.make_node("Identity", ["h1"], ["out"], name="id"))
    graph = helper.make_graph(
        nodes, "gemm_attrs",
        [helper.make_tensor_value_info("obs", onnx.TensorProto.FLOAT, ["batch", 4])],
        [helper.make_tensor_value_info("out", onnx.TensorProto.FLOAT, ["batch", 2])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="onnx.helper")
    model.ir_version = 8
    # The same network in torch: weight = alpha * B^T, bias = beta * C (both exact: powers of two).
    l0, l1 = nn.Linear(4, 7), nn.Linear(7, 2)
    with torch.no_grad():
        l0.weight.copy_(torch.tensor(alpha * b0.T))
        l0.bias.copy_(torch.tensor(beta * c0))
        l1.weight.copy_(torch.tensor(b1))
        l1.bias.copy_(torch.tensor(c1.reshape(-1)))
    seq = nn.Sequential(l0, nn.Tanh(), l1).eval()
    bg = rng.standard_normal((30, 4)).astype(np.float32)
    x = (rng.standard_normal((10, 4)) * 1.5).astype(np.float32)
    write_case(
        out, "gemm_attrs", net=None, explained=seq, bg=bg, x=x, names=[f"f{i}" for i in range(4)],
        dynamo=False, onnx_model=model, state_dict=seq.state_dict(), st_metadata={"activation": "tanh"},
        description="Hand-built 4-7-2 graph: Gemm(alpha=0.5, beta=2, transB=0, C [7]), Tanh, Gemm(transB=1, "
        "C [1, 2]), Identity; weights N(0,1), biases N(0,0.01) (default_rng(13)). DeepSHAP on the torch "
        "nn.Sequential with weight = alpha * B^T, bias = beta * C (exact in float32: powers of two).",
        extra={"gemm": {"alpha": alpha, "beta": beta, "transB": 0}},
    )


MIXED_CASES = {
    # name: (seed, exporter is dynamo, hidden modules)
    "mixed_leaky_silu_gelu_hardtanh": (21, True, lambda: [nn.LeakyReLU(0.1), nn.SiLU(), nn.GELU(), nn.Hardtanh()]),
    "mixed_elu_selu_gelu_tanh_softplus": (
        22, True, lambda: [nn.ELU(0.8), nn.SELU(), nn.GELU(approximate="tanh"), nn.Softplus()]),
    "mixed_torchscript": (23, False, lambda: [nn.LeakyReLU(0.2), nn.Softplus(), nn.SiLU(), nn.ELU()]),
}


def case_mixed(out: Path, case: str):
    """A 6-16-16-12-8-3 network with a different activation after each hidden layer."""
    seed, dynamo, acts = MIXED_CASES[case]
    torch.manual_seed(seed)
    sizes = [6, 16, 16, 12, 8, 3]
    mods = []
    for k, act in enumerate(acts()):
        mods += [nn.Linear(sizes[k], sizes[k + 1]), act]
    net = nn.Sequential(*mods, nn.Linear(sizes[-2], sizes[-1])).eval()
    rng = np.random.default_rng(seed)
    bg = rng.standard_normal((30, 6)).astype(np.float32)
    x = (rng.standard_normal((12, 6)) * 1.5).astype(np.float32)
    x[1] = bg[4]  # a reference equal to an input: shap's gradient fallback
    write_case(
        out, case, net=net, explained=net, bg=bg, x=x, names=[f"f{i}" for i in range(6)], dynamo=dynamo,
        description=f"nn.Sequential {'-'.join(map(str, sizes))}, hidden activations "
        f"{', '.join(repr(a) for a in acts())} (torch.manual_seed({seed})), exported with the "
        f"{'dynamo' if dynamo else 'TorchScript'} exporter; background 30 rows N(0,1), inputs 12 rows N(0,1)*1.5 "
        f"(default_rng({seed})), input 1 equal to background row 4. DeepSHAP: shap registers no handler for "
        f"{', '.join(SHAP_UNLISTED)}; its nonlinear_1d rescale rule is registered for them.",
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=REPO / "fixtures" / "onnx")
    cases = {
        "cartpole_ppo": lambda: case_policy(args.out, "cartpole_ppo", dynamo=True),
        "lunarlander_dqn": lambda: case_policy(args.out, "lunarlander_dqn", dynamo=False),
        "softmax_sigmoid": lambda: case_softmax_sigmoid(args.out),
        "flatten_relu": lambda: case_flatten(args.out),
        "gemm_attrs": lambda: case_gemm_attrs(args.out),
        **{c: (lambda c=c: case_mixed(args.out, c)) for c in MIXED_CASES},
    }
    ap.add_argument("--only", nargs="*", choices=list(cases), help="only these cases")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for c in args.only or cases:
        cases[c]()


if __name__ == "__main__":
    main()
