"""Bad input through the Python API: every hostile input of the CLI's bad-input tables
(host-sim/tests/bad_input.rs, trees_bad_input.rs and reader_limits.rs), passed to the package
as a path, as model bytes or as arrays, raises a Python exception (ValueError, or OSError for a
file that cannot be opened) with the one line the ``embex`` CLI prints for the same files:
never an abort, a pyo3 ``PanicException`` or an allocation failure.

The files are rebuilt here as the Rust tables build them. With the CLI binary of the same
sources (``EMBEX_BIN``, as ``cargo xtask test`` sets it), each case also runs through ``embex
explain-mlp`` / ``explain-trees`` / ``decode`` and the two messages must be the same line;
without it only the expected fragment is checked. A table given as an array instead of a CSV
is named ``X`` / ``background`` / ``data`` instead of its file, and its columns ``x0, x1, ...``
instead of the header's names, the rest of the line being the CLI's. The inputs built to
amplify (reader_limits.rs) run in a child interpreter, and every CLI run in a child, under a
1.5 GiB address-space limit, so that a reader reserving memory by what a file claims fails the
test instead of taking the machine's memory.
"""

import base64
import io
import json
import os
import pathlib
import re
import struct
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest

import embexplain
from conftest import FIXTURES

ALLOWED = (ValueError, OSError)
CEILING = 1536 << 20  # bytes of address space for the amplifying cases


CLI = os.environ.get("EMBEX_BIN") or None


def _ceiling():
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (CEILING, CEILING))


def _run_cli(args):
    return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True, preexec_fn=_ceiling, timeout=120)

# ---- files, built as host-sim/tests/bad_input.rs builds them ----


def f32s(n):
    return b"".join(struct.pack("<f", 0.1 * (i % 7) - 0.3) for i in range(n))


def safetensors(tensors, activation="relu", patch=None):
    """tensors: (name, dtype, shape, bytes); patch: (from, to) applied to the JSON header."""
    header = "{"
    if activation:
        header += f'"__metadata__":{{"activation":"{activation}"}},'
    data, entries = b"", []
    for name, dtype, shape, raw in tensors:
        start = len(data)
        data += raw
        entries.append(f'"{name}":{{"dtype":"{dtype}","shape":{list(shape)},"data_offsets":[{start},{len(data)}]}}')
    header += ",".join(entries) + "}"
    if patch:
        assert patch[0] in header, header
        header = header.replace(patch[0], patch[1])
    return struct.pack("<Q", len(header)) + header.encode() + data


def net(skip=None, extra=None, shape_of=None):
    """The good 2-3-1 relu network, with a tensor left out, one added, or one reshaped."""
    t = [["0.weight", "F32", [3, 2], f32s(6)], ["0.bias", "F32", [3], f32s(3)], ["2.weight", "F32", [1, 3], f32s(3)], ["2.bias", "F32", [1], f32s(1)]]
    t = [x for x in t if x[0] != skip]
    if extra:
        t.append([extra, "F32", [1], f32s(1)])
    if shape_of:
        for x in t:
            if x[0] == shape_of[0]:
                x[2] = list(shape_of[1])
                x[3] = f32s(int(np.prod(shape_of[1])))
    return safetensors(t)


def varint(v):
    out = bytearray()
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


def pb_int(tag, v):
    return varint(tag << 3) + varint(v & ((1 << 64) - 1))


def pb_float(tag, v):
    return varint((tag << 3) | 5) + struct.pack("<f", v)


def pb_bytes(tag, data):
    return varint((tag << 3) | 2) + varint(len(data)) + data


def onnx_node(op, name, inputs, output, attrs=()):
    n = b"".join(pb_bytes(1, i.encode()) for i in inputs) + pb_bytes(2, output.encode()) + pb_bytes(3, name.encode()) + pb_bytes(4, op.encode())
    for key, v in attrs:
        if isinstance(v, int):
            body = pb_bytes(1, key.encode()) + pb_int(3, v) + pb_int(20, 2)
        else:
            body = pb_bytes(1, key.encode()) + pb_float(2, v) + pb_int(20, 1)
        n += pb_bytes(5, body)
    return n


def onnx_tensor(name, dims, data_type, external):
    t = b"".join(pb_int(1, d) for d in dims) + pb_int(2, data_type) + pb_bytes(8, name.encode())
    if external:
        t += pb_bytes(13, pb_bytes(1, b"location") + pb_bytes(2, b"weights.bin")) + pb_int(14, 1)
    else:
        width = 8 if data_type == 7 else 4
        t += pb_bytes(9, f32s(int(np.prod(dims))) * (width // 4))
    return t


def onnx_value(name, features):
    dims = pb_bytes(1, pb_bytes(2, b"batch")) + pb_bytes(1, pb_int(1, features))
    tensor = pb_int(1, 1) + pb_bytes(2, dims)
    return pb_bytes(1, name.encode()) + pb_bytes(2, pb_bytes(1, tensor))


def onnx_net(edit=lambda nodes, inits: None):
    """The 2-3-1 network as torch.onnx.export writes it (Gemm, Relu, Gemm), edited."""

    def gemm(name, x, w, b, y):
        return onnx_node("Gemm", name, [x, w, b], y, [("transB", 1), ("alpha", 1.0)])

    nodes = [gemm("/0/Gemm", "obs", "0.weight", "0.bias", "h"), onnx_node("Relu", "/1/Relu", ["h"], "a"), gemm("/2/Gemm", "a", "2.weight", "2.bias", "out")]
    inits = [["0.weight", [3, 2], 1, False], ["0.bias", [3], 1, False], ["2.weight", [1, 3], 1, False], ["2.bias", [1], 1, False]]
    edit(nodes, inits)
    g = b"".join(pb_bytes(1, n) for n in nodes) + b"".join(pb_bytes(5, onnx_tensor(*i)) for i in inits)
    g += pb_bytes(11, onnx_value("obs", 2)) + pb_bytes(12, onnx_value("out", 1))
    return pb_int(1, 8) + pb_bytes(2, b"hand") + pb_bytes(7, g) + pb_bytes(8, pb_int(2, 17))


def rezip(data, edit):
    zin = zipfile.ZipFile(io.BytesIO(data))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            new = edit(info.filename, zin.read(info.filename))
            if new is not None:
                zout.writestr(info.filename, new)
    return out.getvalue()


def zip_of(entries):
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:
        for name, data in entries:
            z.writestr(name, data)
    return out.getvalue()


def sb3_zip(edit=lambda name, data: data):
    return rezip((FIXTURES / "sb3" / "ppo_cartpole" / "model.zip").read_bytes(), edit)


def sb3_patch_pkl(old, new):
    def pkl(name, d):
        if not name.endswith("data.pkl"):
            return d
        assert old in d
        return d.replace(old, new, 1)

    return sb3_zip(lambda name, d: rezip(d, pkl) if name == "policy.pth" else d)


def sb3_serialized(key, pickle):
    def edit(name, d):
        if name != "data":
            return d
        j = json.loads(d)
        j[key][":serialized:"] = base64.b64encode(pickle).decode()
        return json.dumps(j).encode()

    return sb3_zip(edit)


def pickled_global(module, name):
    p = b"\x80\x04"
    for s in (module, name):
        p += bytes([0x8C, len(s)]) + s.encode()
    return p + b"\x93."


def xgb():
    return json.loads((FIXTURES / "trees" / "xgb_binary_missing" / "model.json").read_bytes())


def xgb_with(edit, path=("learner", "gradient_booster", "model", "trees", 0)):
    m = xgb()
    node = m
    for k in path:
        node = node[k]
    edit(node)
    return json.dumps(m).encode()


def xgb_tree(tree):
    def put(t):
        t.clear()
        t.update(tree)

    return xgb_with(put)


def lgb_with(old, new):
    text = (FIXTURES / "trees" / "lgb_binary_missing" / "model.txt").read_text()
    assert old in text, old
    return text.replace(old, new, 1).encode()


def json_with(fixture, edit):
    m = json.loads((FIXTURES / "trees" / fixture / "model.json").read_bytes())
    edit(m)
    return json.dumps(m).encode()


BLOB_HEAD = b"EMBXTREE" + struct.pack("<H", 2)


def chain(splits):
    """A tree of `splits` chained splits (node 2k: children 2k+1, a leaf, and 2k+2)."""
    n = 2 * splits + 1
    left, right = [-1] * n, [-1] * n
    for k in range(splits):
        left[2 * k], right[2 * k] = 2 * k + 1, 2 * k + 2
    return n, left, right


def deep_tree(splits=40):
    n, left, right = chain(splits)
    return {
        "left_children": left, "right_children": right, "split_indices": [0] * n, "split_conditions": [0.5] * n,
        "default_left": [0] * n, "sum_hessian": [1.0] * n, "split_type": [0] * n, "categories": [],
        "categories_nodes": [], "categories_segments": [], "categories_sizes": [], "id": 0,
        "tree_param": {"num_feature": "30", "num_nodes": str(n), "size_leaf_vector": "1"},
    }


def ubj():
    return (FIXTURES / "trees" / "xgb_ubj_binary_missing" / "model.ubj").read_bytes()


def ubj_patch(marker, at_offset, value):
    b = bytearray(ubj())
    at = b.index(marker) + len(marker) + at_offset
    b[at : at + len(value)] = value
    return bytes(b)


# ---- the table: (name, command, files, blamed file, fragment) ----


def mlp(name, files, blame, fragment):
    return ("mlp", name, files, blame, fragment)


def trees(name, files, blame, fragment):
    return ("trees", name, files, blame, fragment)


def cases():
    vecnorm = (FIXTURES / "mlp" / "sb3_ppo_cartpole_vecnorm" / "vec_normalize.pkl").read_bytes()
    norm_obs_off = (FIXTURES / "mlp" / "bad" / "vec_normalize_norm_obs_false.pkl").read_bytes()
    good = net()
    hn = struct.unpack("<Q", good[:8])[0]
    xgb_good = json.dumps(xgb()).encode()
    cb = FIXTURES / "trees" / "cb_regression"
    hgb = FIXTURES / "trees" / "sk_hgb_binary_missing"
    cb_data = ("x.csv", (cb / "data.csv").read_bytes())
    hgb_data = ("x.csv", (hgb / "data.csv").read_bytes())
    ubj_data = ("x.csv", (FIXTURES / "trees" / "xgb_ubj_binary_missing" / "data.csv").read_bytes())
    lgb_data = ("x.csv", (FIXTURES / "trees" / "lgb_binary_missing" / "data.csv").read_bytes())
    blob_feature_bomb = BLOB_HEAD + bytes(
        [0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x12, 0x02, 0x02, 0x03, 0x02, 0xFF, 0x76, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
         0x00, 0x02, 0x00, 0x93, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00]
    )
    return [
        # VecNormalize pickles.
        mlp("truncated VecNormalize pickle", {"vn.pkl": vecnorm[: len(vecnorm) // 2]}, "vn.pkl", "byte"),
        mlp("pickle that is not a VecNormalize", {"vn.pkl": b"\x80\x04\x95\x0a\x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x01a\x94K\x01s."}, "vn.pkl", "not a stable-baselines3 VecNormalize pickle (found dict)"),
        mlp("VecNormalize of another observation size", {"vn.pkl": vecnorm}, "vn.pkl", "normalizes 4 features but the model"),
        mlp("VecNormalize without norm_obs", {"vn.pkl": norm_obs_off}, "vn.pkl", "norm_obs is False"),
        mlp("pickle with an unknown opcode", {"vn.pkl": b"\x80\x04K\x01\xff."}, "vn.pkl", "unsupported opcode 0xff (opcode at byte 4)"),
        mlp("pickle cycle", {"vn.pkl": b"\x80\x02]q\x00h\x00a."}, "vn.pkl", "nested deeper"),
        mlp("pickle stack underflow", {"vn.pkl": b"\x80\x04a."}, "vn.pkl", "stack underflow"),
        mlp("pickle memo key never stored", {"vn.pkl": b"\x80\x04h\x07."}, "vn.pkl", "memo key 7 was never stored"),
        mlp("empty pickle", {"vn.pkl": b""}, "vn.pkl", "truncated"),
        # stable-baselines3 model.zip files.
        mlp("truncated sb3 zip", {"m.zip": sb3_zip()[: len(sb3_zip()) // 2]}, "m.zip", "not a readable zip archive"),
        mlp("sb3 zip without policy.pth", {"m.zip": sb3_zip(lambda n, d: None if n == "policy.pth" else d)}, "m.zip", "without 'policy.pth'"),
        mlp("sb3 tensor of the wrong shape", {"m.zip": sb3_patch_pkl(b"QK\x00K\x02K@\x86qIK@K\x01", b"QK\x00K\x02K \x86qIK K\x01")}, "m.zip", "tensor action_net.weight takes 32 inputs but the layer before it has 64 outputs"),
        mlp("sb3 tensor larger than its storage", {"m.zip": sb3_patch_pkl(b"QK\x00K\x02K@\x86qI", b"QK\x00K\x03K@\x86qI")}, "m.zip", "tensor action_net.weight: offset 0 + 192 values runs past the storage's 128 values"),
        mlp("sb3 CnnPolicy", {"m.zip": sb3_serialized("policy_class", pickled_global("stable_baselines3.common.policies", "ActorCriticCnnPolicy"))}, "m.zip", "CnnPolicy"),
        mlp("sb3 Dict observation space", {"m.zip": sb3_serialized("observation_space", b"\x80\x04\x8c\x15gymnasium.spaces.dict\x8c\x04Dict\x93)\x81}b.")}, "m.zip", "Dict observation spaces are not supported"),
        mlp("sb3 pickle with an unknown opcode", {"m.zip": sb3_serialized("observation_space", b"\x80\x04K\x01\xff.")}, "m.zip", "unsupported opcode 0xff (opcode at byte 4)"),
        mlp("sb3 unknown algorithm", {"m.zip": sb3_serialized("policy_class", pickled_global("sb3_contrib.qrdqn.policies", "QRDQNPolicy"))}, "m.zip", "is not supported (stable-baselines3 PPO, A2C, DQN, SAC or TD3"),
        # Tables.
        mlp("nan input", {"x.csv": b"a,b\n0.5,nan\n"}, "x.csv", "missing or NaN"),
        mlp("empty cell input", {"x.csv": b"a,b\n0.5,\n"}, "x.csv", "missing or NaN"),
        mlp("inf input", {"x.csv": b"a,b\ninf,1\n"}, "x.csv", "infinite"),
        mlp("-inf background", {"bg.csv": b"a,b\n-inf,1\n"}, "bg.csv", "infinite"),
        mlp("nan background", {"bg.csv": b"a,b\n1,NaN\n"}, "bg.csv", "missing or NaN"),
        mlp("csv wider than model", {"x.csv": b"a,b,c\n1,2,3\n"}, "x.csv", "3 columns, but the model"),
        mlp("csv narrower than model", {"bg.csv": b"a\n1\n"}, "bg.csv", "1 columns, but the model"),
        mlp("ragged csv row", {"x.csv": b"a,b\n1,2,3\n"}, "x.csv", "line 2: 3 values"),
        mlp("not a number", {"x.csv": b"a,b\n1,x\n"}, "x.csv", "'x' is not a number"),
        mlp("empty background", {"bg.csv": b"a,b\n"}, "bg.csv", "no rows"),
        mlp("empty background file", {"bg.csv": b""}, "bg.csv", "empty file"),
        # Networks.
        mlp("unknown tensor key", {"m.safetensors": net(extra="extra")}, "m.safetensors", "unknown tensor 'extra'"),
        mlp("missing tensor key", {"m.safetensors": net(skip="2.bias")}, "m.safetensors", "missing tensor 2.bias"),
        mlp("inconsistent layer shapes", {"m.safetensors": net(shape_of=("2.weight", [1, 4]))}, "m.safetensors", "takes 4 inputs but the layer before it has 3 outputs"),
        mlp("bias shape", {"m.safetensors": net(shape_of=("0.bias", [2]))}, "m.safetensors", "tensor 0.bias has shape [2], expected [3]"),
        mlp("weight rank", {"m.safetensors": net(shape_of=("0.weight", [6]))}, "m.safetensors", "expected [outputs, inputs]"),
        mlp("truncated header", {"m.safetensors": good[:20]}, "m.safetensors", "not a valid safetensors file"),
        mlp("truncated data", {"m.safetensors": good[:-1]}, "m.safetensors", "not a valid safetensors file"),
        mlp("empty model file", {"m.safetensors": b""}, "m.safetensors", "not a valid safetensors file"),
        mlp("header length past the end", {"m.safetensors": struct.pack("<Q", hn + 1000) + good[8:]}, "m.safetensors", "not a valid safetensors file"),
        mlp("header length of 2^63", {"m.safetensors": struct.pack("<Q", 1 << 63) + good[8:]}, "m.safetensors", "not a valid safetensors file"),
        mlp("offsets past the end", {"m.safetensors": safetensors([("0.weight", "F32", [1, 2], f32s(2)), ("0.bias", "F32", [1], f32s(1))], patch=('"data_offsets":[8,12]', '"data_offsets":[8,4000]'))}, "m.safetensors", "not a valid safetensors file"),
        mlp("huge dims", {"m.safetensors": safetensors([("0.weight", "F32", [1 << 40, 1 << 40], f32s(2)), ("0.bias", "F32", [1], f32s(1))])}, "m.safetensors", "not a valid safetensors file"),
        mlp("unsupported dtype", {"m.safetensors": safetensors([("0.weight", "I64", [1, 2], bytes(16)), ("0.bias", "F32", [1], f32s(1))])}, "m.safetensors", "dtype I64"),
        mlp("nan weight", {"m.safetensors": safetensors([("0.weight", "F32", [1, 2], struct.pack("<2f", float("nan"), 1.0)), ("0.bias", "F32", [1], f32s(1))])}, "m.safetensors", "tensor 0.weight: value 0 is NaN or infinite"),
        mlp("truncated onnx", {"m.onnx": onnx_net()[: len(onnx_net()) // 2]}, "m.onnx", "not a valid ONNX file"),
        mlp("empty onnx", {"m.onnx": b""}, "m.onnx", "no graph"),
        mlp("onnx unknown op", {"m.onnx": onnx_net(lambda n, t: n.__setitem__(1, onnx_node("Conv", "Conv_3", ["h"], "a")))}, "m.onnx", "node 'Conv_3': op Conv is not supported"),
        mlp("onnx external data", {"m.onnx": onnx_net(lambda n, t: t[2].__setitem__(3, True))}, "m.onnx", "initializer '2.weight' keeps its data in an external file"),
        mlp("onnx shapes do not chain", {"m.onnx": onnx_net(lambda n, t: t[2].__setitem__(1, [1, 4]))}, "m.onnx", "weight '2.weight' takes 4 inputs but 'a' has 3 features"),
        mlp("onnx bias shape", {"m.onnx": onnx_net(lambda n, t: t[1].__setitem__(1, [2]))}, "m.onnx", "bias '0.bias' has shape [2], which does not broadcast to [batch, 3]"),
        mlp("onnx int64 weights", {"m.onnx": onnx_net(lambda n, t: t[0].__setitem__(2, 7))}, "m.onnx", "initializer '0.weight' has data type INT64; expected FLOAT"),
        mlp("onnx gemm transA", {"m.onnx": onnx_net(lambda n, t: n.__setitem__(0, onnx_node("Gemm", "/0/Gemm", ["obs", "0.weight", "0.bias"], "h", [("transA", 1)])))}, "m.onnx", "Gemm with transA = 1 is not supported"),
        mlp("onnx softmax in the middle", {"m.onnx": onnx_net(lambda n, t: n.__setitem__(1, onnx_node("Softmax", "sm", ["h"], "a")))}, "m.onnx", "op Gemm follows the Softmax"),
        mlp("onnx branch", {"m.onnx": onnx_net(lambda n, t: n.__setitem__(1, onnx_node("Relu", "r", ["obs"], "a")))}, "m.onnx", "the graph is not a single chain"),
        mlp("onnx output not at the end", {"m.onnx": onnx_net(lambda n, t: n.pop())}, "m.onnx", "the graph output 'out' is not the end of the chain of nodes"),
        mlp("onnx weight not an initializer", {"m.onnx": onnx_net(lambda n, t: t[0].__setitem__(0, "w0"))}, "m.onnx", "reads '0.weight', which is neither the value before it ('obs') nor an initializer"),
        # Tree models.
        trees("truncated json", {"m.json": xgb_good[: len(xgb_good) // 2]}, "m.json", "invalid JSON"),
        trees("truncated lightgbm", {"m.txt": lgb_with("", "")[:300]}, "m.txt", "truncated"),
        trees("unknown format", {"m.bin": b"\x01\x02garbage"}, "m.bin", "cannot tell the model format"),
        trees("invalid blob", {"m.embex": BLOB_HEAD + b"\xff\xff"}, "m.embex", "invalid blob"),
        trees("blob of an older layout", {"m.embex": b"EMBXTREE\x01\x00\xff\xff"}, "m.embex", "blob version [1, 0], expected 2"),
        trees("blob with an absurd feature count", {"m.embex": blob_feature_bomb}, "m.embex", "more than the limit of 16777216"),
        trees("csv width differs from num_feature", {"x.csv": b"a,b\n1,2\n"}, "x.csv", "30"),
        trees("child out of range", {"m.json": xgb_with(lambda t: t["left_children"].__setitem__(0, 999))}, "m.json", "tree 0 node 0: left child 999 out of range"),
        trees("cycle", {"m.json": xgb_with(lambda t: t["left_children"].__setitem__(2, 0))}, "m.json", "reached twice (a cycle or a shared child)"),
        trees("negative feature", {"m.json": xgb_with(lambda t: t["split_indices"].__setitem__(0, -3))}, "m.json", "feature index -3 out of range"),
        trees("huge feature", {"m.json": xgb_with(lambda t: t["split_indices"].__setitem__(0, 10**12))}, "m.json", "feature index 1000000000000 out of range"),
        trees("infinite threshold", {"m.json": xgb_with(lambda t: t["split_conditions"].__setitem__(0, 1e39))}, "m.json", "is NaN or infinite"),
        trees("negative cover", {"m.json": xgb_with(lambda t: t["sum_hessian"].__setitem__(3, -1.0))}, "m.json", "tree 0 node 3: cover -1 is negative or not finite"),
        trees("absurd depth", {"m.json": xgb_tree(deep_tree())}, "m.json", "depth exceeds the limit of 32"),
        trees("xgboost absurd num_class", {"m.json": xgb_with(lambda p: p.__setitem__("num_class", "1e300"), ("learner", "learner_model_param"))}, "m.json", "more than the limit of 65536 outputs"),
        trees("nan threshold (lightgbm)", {"m.txt": lgb_with("threshold=113.14999771118165", "threshold=nan")}, "m.txt", "threshold NaN is NaN or infinite"),
        trees("lightgbm child out of range", {"m.txt": lgb_with("right_child=2 3 -4", "right_child=2 3 -40")}, "m.txt", "tree 0 node 2: right child 46 out of range"),
        trees("lightgbm max_feature_idx overflow", {"m.txt": lgb_with("max_feature_idx=29", "max_feature_idx=18446744073709551615")}, "m.txt", "'max_feature_idx' is too large"),
        trees("lightgbm absurd num_class", {"m.txt": lgb_with("num_class=1", "num_class=99999999999999")}, "m.txt", "more than the limit of 65536 outputs"),
        trees("lightgbm leaf index overflow", {"m.txt": lgb_with("left_child=1 4 6", "left_child=1 4 -9223372036854775808")}, "m.txt", "out of range"),
        trees("lightgbm num_cat overflow", {"m.txt": lgb_with("num_cat=0", "num_cat=18446744073709551615")}, "m.txt", "cat_boundaries"),
        trees("lightgbm cycle", {"m.txt": lgb_with("left_child=1 4 6", "left_child=1 4 0")}, "m.txt", "reached twice"),
        trees("lightgbm negative feature", {"m.txt": lgb_with("split_feature=22 27", "split_feature=22 -27")}, "m.txt", "feature index -27 out of range"),
        # trees_bad_input.rs: CatBoost, UBJSON, scikit-learn.
        trees("catboost leaf_values short", {"m.json": json_with("cb_regression", lambda m: m["oblivious_trees"][0]["leaf_values"].pop()), "x.csv": cb_data[1]}, "m.json", "tree 0: leaf_values has 63 entries, expected 64"),
        trees("catboost 33 splits", {"m.json": json_with("cb_regression", lambda m: m["oblivious_trees"][0].__setitem__("splits", [m["oblivious_trees"][0]["splits"][0]] * 33)), "x.csv": cb_data[1]}, "m.json", "tree 0: depth 33 exceeds the limit of 32"),
        trees("catboost categorical feature", {"m.json": json_with("cb_regression", lambda m: m["features_info"].__setitem__("categorical_features", [{"feature_id": "c", "feature_index": 0, "flat_feature_index": 6}])), "x.csv": cb_data[1]}, "m.json", "1 categorical feature(s): only float features are supported"),
        trees("catboost loss", {"m.json": json_with("cb_regression", lambda m: m["model_info"]["params"]["loss_function"].__setitem__("type", "YetiRank")), "x.csv": cb_data[1]}, "m.json", "loss function 'YetiRank' is not supported"),
        trees("ubjson truncated", {"m.ubj": ubj()[: len(ubj()) // 2], "x.csv": ubj_data[1]}, "m.ubj", "file ends"),
        trees("ubjson count past the end", {"m.ubj": ubj_patch(b"[$d#L", 0, struct.pack(">Q", 1 << 40)), "x.csv": ubj_data[1]}, "m.ubj", "1099511627776 elements of 4 bytes do not fit"),
        trees("ubjson unknown type", {"m.ubj": ubj_patch(b"[$", 0, b"q"), "x.csv": ubj_data[1]}, "m.ubj", "typed containers of 'q' are not supported"),
        trees("ubjson not a model", {"m.ubj": b"{i\x05modelSi\x01x}", "x.csv": ubj_data[1]}, "m.ubj", "XGBoost model: missing key 'learner'"),
        trees("sklearn threshold short", {"m.json": json_with("sk_hgb_binary_missing", lambda m: m["trees"][0]["threshold"].pop()), "x.csv": hgb_data[1]}, "m.json", "'threshold' has"),
        trees("sklearn version 3", {"m.json": json_with("sk_hgb_binary_missing", lambda m: m.__setitem__("version", 3)), "x.csv": hgb_data[1]}, "m.json", "version 3: expected embex-sklearn-trees 1 or 2"),
        trees("sklearn cycle", {"m.json": json_with("sk_hgb_binary_missing", lambda m: m["trees"][0]["children_left"].__setitem__(1, 0)), "x.csv": hgb_data[1]}, "m.json", "reached twice"),
        trees("lightgbm truncated half", {"m.txt": lgb_with("", "")[: len(lgb_with("", "")) // 2], "x.csv": lgb_data[1]}, "m.txt", "truncated"),
    ]


CASES = cases()


def _write(dir, kind, files):
    p = lambda n: dir / n  # noqa: E731
    p("m.safetensors").write_bytes(net())
    p("bg.csv").write_text("a,b\n0.1,0.2\n-0.3,0.4\n")
    p("x.csv").write_text("a,b\n1,2\n")
    model = p("m.safetensors")
    if kind == "trees":
        p("x.csv").write_bytes((FIXTURES / "trees" / "xgb_binary_missing" / "data.csv").read_bytes())
        model = p("m.json")
        p("m.json").write_bytes(json.dumps(xgb()).encode())
    for name, data in files.items():
        p(name).write_bytes(data)
        if name.startswith("m."):
            model = p(name)
    return model


def _cli_message(kind, dir, model, vn):
    if CLI is None:
        return None
    if kind == "mlp":
        args = ["explain-mlp", "--model", model, "--background", dir / "bg.csv", "--data", dir / "x.csv", "--out", dir / "phi.csv"]
        if vn:
            args += ["--obs-normalization", vn]
    else:
        args = ["explain-trees", "--model", model, "--data", dir / "x.csv", "--out", dir / "phi.csv"]
    r = _run_cli(args)
    assert r.returncode == 1, r
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("error: "), r.stderr
    return line[len("error: ") :]


def _table(path):
    """A CSV as a float array, or None when it has no array form (ragged, text, empty)."""
    text = path.read_text()
    lines = [l for l in text.splitlines() if l.strip()]
    if not lines:
        return None
    width = len(lines[0].split(","))
    rows = []
    for l in lines[1:]:
        cells = l.split(",")
        if len(cells) != width:
            return None
        try:
            rows.append([float(c) if c.strip() and c.strip().lower() != "nan" else np.nan for c in cells])
        except ValueError:
            return None
    return np.array(rows, dtype=np.float64).reshape(len(rows), width)


def _python_call(kind, dir, model, vn):
    if kind == "mlp":
        bg, x = _table(dir / "bg.csv"), _table(dir / "x.csv")
        if bg is None or x is None:
            return None
        return lambda: embexplain.DeepExplainer(str(model), bg, obs_normalization=None if vn is None else str(vn)).shap_values(x)
    x = _table(dir / "x.csv")
    return lambda: embexplain.TreeExplainer(str(model)).shap_values(x)


def _as_array_message(msg, blame):
    """The CLI's message about table `blame` as the API words it for an array: the file is
    named X / background, its columns x0, x1, ..."""
    label = {"x.csv": "X", "bg.csv": "background"}[blame]
    msg = re.sub(r"^\S*" + re.escape(blame) + ":", label + ":", msg)
    return re.sub(r"column '[^']*'", "column '?'", msg)


@pytest.mark.parametrize("case", CASES, ids=[c[1] for c in CASES])
def test_every_bad_input_raises_the_cli_line(case, tmp_path):
    kind, name, files, blame, fragment = case
    model = _write(tmp_path, kind, files)
    vn = tmp_path / "vn.pkl" if "vn.pkl" in files else None
    cli = _cli_message(kind, tmp_path, model, vn)
    if cli is not None:
        assert blame in cli and fragment in cli, cli
    call = _python_call(kind, tmp_path, model, vn)
    if call is None:
        # A CSV with no array form (ragged rows, text, no header): the API takes arrays, whose
        # own checks are in test_array_inputs_raise.
        assert blame.endswith(".csv")
        return
    if name == "empty background":
        fragment = "background: no rows"  # an array of no rows: the API's own line
    with pytest.raises(ALLOWED) as info:
        call()
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert fragment in msg, msg
    if cli is None or name == "empty background":
        return
    if blame.endswith(".csv"):
        assert re.sub(r"column '[^']*'", "column '?'", msg) == _as_array_message(cli, blame)
    else:
        assert msg == cli


def test_the_table_covers_every_reader():
    kinds = {pathlib.Path(next(iter(c[2]), "x.csv")).suffix for c in CASES}
    assert {".pkl", ".zip", ".csv", ".safetensors", ".onnx", ".json", ".txt", ".embex", ".ubj"} <= kinds, kinds
    assert len(CASES) >= 70


# ---- model bytes and paths ----


@pytest.mark.parametrize("case", [c for c in CASES if c[0] == "trees" and c[3].startswith("m.")], ids=lambda c: c[1])
def test_hostile_model_bytes_raise_the_line_of_the_file(case, tmp_path):
    """The same bytes handed over in memory (as a library's save_raw gives them) fail with the
    line of the file, the label in place of the path."""
    kind, name, files, blame, fragment = case
    model = _write(tmp_path, kind, files)
    data = model.read_bytes()
    with pytest.raises(ALLOWED) as info:
        embexplain._embex.Trees.load(str(model))
    want = str(info.value)
    fmt = {".json": None, ".txt": "lightgbm", ".embex": "embex", ".ubj": "xgboost", ".bin": None}[model.suffix]
    if fmt is None:
        # What the file's content says it is (a JSON model names its library inside it).
        fmt = "catboost" if b'"features_info"' in data[:4096] else "sklearn" if b"embex-sklearn-trees" in data[:4096] else "xgboost"
    with pytest.raises(ALLOWED) as info:
        embexplain._embex.Trees.parse("<bytes>", data, fmt)
    got = str(info.value)
    assert "\n" not in got
    if name != "unknown format":
        assert got == want.replace(str(model), "<bytes>"), (got, want)


@pytest.mark.parametrize(
    "path,exc",
    [
        ("/no/such/model.safetensors", FileNotFoundError),
        ("", FileNotFoundError),
        ("bad\0path", FileNotFoundError),
        (str(FIXTURES), ValueError),  # a directory
        ("/dev/null", ValueError),  # empty: no model (and an empty log of no records)
    ],
)
def test_hostile_paths_raise(path, exc):
    cartpole = str(FIXTURES / "mlp" / "cartpole_ppo" / "model.safetensors")
    loads = [
        lambda: embexplain.DeepExplainer(path, np.zeros((1, 4))),
        lambda: embexplain.TreeExplainer(path),
        lambda: embexplain.DeepExplainer(cartpole, np.zeros((1, 4)), obs_normalization=path),
    ]
    if path != "/dev/null":
        loads.append(lambda: embexplain.read_records(path))
    for load in loads:
        with pytest.raises(exc) as info:
            load()
        assert "\n" not in str(info.value)


# ---- arrays ----

CARTPOLE = FIXTURES / "mlp" / "cartpole_ppo" / "model.safetensors"
XGB = FIXTURES / "trees" / "xgb_binary_missing" / "model.json"


@pytest.mark.parametrize(
    "make,text",
    [
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.zeros((2, 5))), f"background: 5 columns, but the model ({CARTPOLE}) takes 4 features"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.zeros((1, 3_000_001))), f"background: 3000001 columns, but the model ({CARTPOLE}) takes 4 features"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.zeros((2, 4))).shap_values(np.zeros((1, 3_000_001))), f"X: 3000001 columns, but the model ({CARTPOLE}) takes 4 features"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.zeros((2, 0))), "background: 0 columns"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.zeros((2, 4, 1))), "expected a 2-D array"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), [[1, 2], [3]]), ""),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.array([["a", "b", "c", "d"]])), "could not convert"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.array([[object()] * 4])), "array of Python objects"),
        (lambda: embexplain.DeepExplainer(str(CARTPOLE), np.zeros((2, 4)), n_threads=10**6), "n_threads=1000000: at most 1024"),
        (lambda: embexplain.IntegratedGradients(str(CARTPOLE), baseline=np.zeros((1, 5))), f"baseline: 5 columns, but the model ({CARTPOLE}) takes 4 features"),
        (lambda: embexplain.IntegratedGradients(str(CARTPOLE), steps=10**9), "--steps 1000000000: expected 1 to"),
        (lambda: embexplain.IntegratedGradients(str(CARTPOLE), steps=0), "--steps 0"),
        (lambda: embexplain.TreeExplainer(str(XGB)).shap_values(np.zeros((1, 3_000_001))), f"X: 3000001 columns, but the model ({XGB}) takes 30 features"),
        (lambda: embexplain.TreeExplainer(str(XGB), data=np.zeros((3, 7))), f"data: 7 columns, but the model ({XGB}) takes 30 features"),
        (lambda: embexplain.TreeExplainer(str(XGB), data=np.zeros((0, 30))), "data: no rows"),
    ],
)
def test_array_inputs_raise(make, text):
    with pytest.raises(ALLOWED) as info:
        make()
    assert text in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_low_level_calls_check_widths_before_copying():
    """The native methods check what the Python layer checks, for callers that skip it."""
    net = embexplain._embex.Network.load(str(CARTPOLE))
    wide = np.zeros((1, 3_000_001), dtype=np.float32)
    ok = np.zeros((1, 4), dtype=np.float32)
    for args, label in [((wide, ok), "background"), ((ok, wide), "X")]:
        with pytest.raises(ValueError, match=f"^{label}: 3000001 columns, but the model"):
            net.explain("deepshap", *args)
    with pytest.raises(ValueError, match="^X: 3 columns, but the model"):
        net.forward(np.zeros((2, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="wrong size"):
        embexplain._embex.Network.from_sb3("<p>", "PPO", 4, 2, None, None, {"w": ([1 << 33, 1 << 33, 1 << 2], np.zeros(4, dtype=np.float32))}, [], None)


# ---- inputs built to amplify (reader_limits.rs), in a child under a memory ceiling ----

AMPLIFY = {
    "VecNormalize pickle of 30 million EMPTY_LISTs": (
        "vn.pkl", lambda: b"\x80\x04" + b"]" * 30_000_000 + b".", "too large for a VecNormalize pickle",
        "embexplain.DeepExplainer(CARTPOLE, np.zeros((1, 4)), obs_normalization=PATH)",
    ),
    "pickle flood in a model.zip": (
        "m.zip", lambda: sb3_serialized("observation_space", b"\x80\x04" + b"]" * 1_200_000 + b"."), "more than 1048576 objects",
        "embexplain.DeepExplainer(PATH, np.zeros((1, 4)))",
    ),
    "ONNX of ten million empty nodes": (
        "m.onnx", lambda: b"\x08\x08\x3a" + varint(20_000_000) + b"\x0a\x00" * 10_000_000, "times the file's",
        "embexplain.DeepExplainer(PATH, np.zeros((1, 4)))",
    ),
    "safetensors header of a million tensors": (
        "m.safetensors", lambda: (lambda h: struct.pack("<Q", len(h)) + h)(("{" + ",".join(f'"t{i}":{{"dtype":"F32","shape":[0],"data_offsets":[0,0]}}' for i in range(1_000_000)) + "}").encode()),
        "is larger than the 4194304 accepted", "embexplain.DeepExplainer(PATH, np.zeros((1, 4)))",
    ),
    "XGBoost category bitset bomb": (
        "m.json", lambda: _category_bomb(), "category sets take more bitset words than its file size allows", "embexplain.TreeExplainer(PATH)",
    ),
    "CatBoost of ten million empty splits": (
        "m.json", lambda: ('{"features_info":{"float_features":[{"feature_index":0,"flat_feature_index":0}]},"model_info":{"params":{"loss_function":{"type":"RMSE"}}},"oblivious_trees":[{"leaf_values":[0],"leaf_weights":[1],"splits":[' + ",".join(["{}"] * 10_000_000) + "]}]}").encode(),
        "depth 10000000 exceeds the limit of 32", "embexplain.TreeExplainer(PATH)",
    ),
    "UBJSON count bomb": (
        "m.ubj", lambda: b"{i\x07learner[$d#L" + struct.pack(">Q", 1 << 40) + b"\x00" * 4 + b"}", "do not fit in the", "embexplain.TreeExplainer(PATH)",
    ),
    "blob of 30 million empty feature names": (
        "m.embex", lambda: BLOB_HEAD + b"\x00\x01" + varint(30_000_000) + bytes(30_000_000) + bytes(64), "feature names would take", "embexplain.TreeExplainer(PATH)",
    ),
    "frames with a gap of four billion": (
        "log.frames", lambda: _frames_with_a_gap(), "missing sequence numbers: [1, 2, 3,", "embexplain.read_records(PATH, strict=True)",
    ),
}


def _category_bomb():
    k = 2000
    n, left, right = chain(k)
    tree = deep_tree(k)
    tree.update({"split_type": [1 if i % 2 == 0 and i < 2 * k else 0 for i in range(n)], "categories": [16_777_215],
                 "categories_nodes": [2 * s for s in range(k)], "categories_segments": [0] * k, "categories_sizes": [1] * k})
    return xgb_tree(tree)


def _cobs(data):
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes([len(block) + 1]) + block
            block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out += b"\xff" + block
                block = bytearray()
    return bytes(out + bytes([len(block) + 1]) + block)


def _frame(seq):
    """A record frame (embex_core::explain::frame): COBS(postcard((seq, record)) ++ CRC-32 LE)
    ++ 0, of a DeepSHAP record with one output (0.5), base value 0.25, one attribution 0.25."""
    import zlib

    f = struct.Struct("<f").pack
    body = varint(seq) + varint(seq) + b"\x00\x00" + b"\x01" + f(0.5) + f(0.25) + b"\x01" + f(0.25) + b"\x01\x00" + f(0.25)
    return _cobs(body + struct.pack("<I", zlib.crc32(body))) + b"\x00"


def _frames_with_a_gap():
    """Two intact records numbered 0 and 2^32 - 1: 4,294,967,294 numbers missing between."""
    return _frame(0) + _frame(2**32 - 1)


@pytest.mark.parametrize("name", list(AMPLIFY))
def test_amplifying_inputs_fail_under_a_memory_ceiling(name, tmp_path):
    file, make, fragment, call = AMPLIFY[name]
    path = tmp_path / file
    path.write_bytes(make())
    code = textwrap.dedent(
        f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, ({CEILING}, {CEILING}))
        import numpy as np
        import embexplain
        CARTPOLE, PATH = {str(CARTPOLE)!r}, {str(path)!r}
        try:
            {call}
        except (ValueError, OSError) as e:
            print(type(e).__name__ + "\\t" + str(e))
            sys.exit(0)
        print("no error")
        """
    )
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONWARNINGS="ignore")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, f"status {r.returncode}\n{r.stdout}\n{r.stderr[-3000:]}"
    kind, msg = r.stdout.strip().split("\t", 1)
    assert fragment in msg and str(path) in msg and "\n" not in msg, msg
    if CLI is not None and file == "log.frames":
        # The CLI's `decode` ends with the same line (its report lines come before it).
        cli = _run_cli(["decode", path])
        assert cli.returncode == 1 and cli.stderr.strip().splitlines()[-1] == "error: " + msg, cli.stderr
