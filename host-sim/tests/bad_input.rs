//! The bad-input corpus: one table of (case, files, the file to blame, expected message
//! fragment), covering the MLP inputs and the tree models. Every case runs
//! the CLI's command function on files in a fresh directory and must fail with one line that
//! names the blamed file and says the fragment, without writing any output.
//!
//! More detailed cases (exact messages per tree and node) are in `trees_bad_input.rs` and
//! `host-sim/tests/cli_mlp.rs`; this table is the one place to add a new hostile input.

use embex_host_sim::cmd::explain_mlp::{self, ExplainMlpArgs};
use embex_host_sim::cmd::explain_trees::{self, ExplainTreesArgs};
use embex_io::explain::{MlpMethod, TreeAlgorithm as Algorithm};
/// The repository's `fixtures/` folder.
fn fixtures() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("fixtures")
}
use std::path::Path;

/// The blob's magic and the current layout version.
fn blob_head() -> Vec<u8> {
    [embex_io::trees::BLOB_MAGIC.as_slice(), &embex_io::trees::BLOB_VERSION.to_le_bytes()].concat()
}

/// A safetensors file written by hand: `tensors` are (name, dtype, shape, bytes); `patch`
/// rewrites the JSON header (for offsets past the end).
fn safetensors(
    tensors: &[(&str, &str, &[usize], Vec<u8>)],
    activation: Option<&str>,
    patch: Option<(&str, &str)>,
) -> Vec<u8> {
    let mut header = String::from("{");
    if let Some(a) = activation {
        header.push_str(&format!("\"__metadata__\":{{\"activation\":\"{a}\"}},"));
    }
    let mut data = Vec::new();
    let entries: Vec<String> = tensors
        .iter()
        .map(|(name, dtype, shape, bytes)| {
            let start = data.len();
            data.extend_from_slice(bytes);
            format!(
                "\"{name}\":{{\"dtype\":\"{dtype}\",\"shape\":{shape:?},\"data_offsets\":[{start},{}]}}",
                data.len()
            )
        })
        .collect();
    header.push_str(&entries.join(","));
    header.push('}');
    if let Some((from, to)) = patch {
        assert!(header.contains(from), "{header}");
        header = header.replace(from, to);
    }
    let mut out = (header.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(&data);
    out
}

fn f32s(n: usize) -> Vec<u8> {
    (0..n).flat_map(|i| (0.1f32 * (i % 7) as f32 - 0.3).to_le_bytes()).collect()
}

/// A good 2-3-1 relu network: 0.weight [3,2], 0.bias [3], 2.weight [1,3], 2.bias [1].
fn net(skip: Option<&str>, extra: Option<&str>, shape_of: Option<(&str, &'static [usize])>) -> Vec<u8> {
    let mut t: Vec<(&str, &str, &[usize], Vec<u8>)> = vec![
        ("0.weight", "F32", &[3, 2], f32s(6)),
        ("0.bias", "F32", &[3], f32s(3)),
        ("2.weight", "F32", &[1, 3], f32s(3)),
        ("2.bias", "F32", &[1], f32s(1)),
    ];
    t.retain(|(n, ..)| Some(*n) != skip);
    if let Some(e) = extra {
        t.push((e, "F32", &[1], f32s(1)));
    }
    if let Some((name, shape)) = shape_of {
        for x in t.iter_mut().filter(|x| x.0 == name) {
            x.2 = shape;
            x.3 = f32s(shape.iter().product());
        }
    }
    safetensors(&t, Some("relu"), None)
}

/// A minimal protobuf writer for hand-made ONNX files (field numbers of `onnx.proto`).
mod pb {
    fn varint(mut v: u64, out: &mut Vec<u8>) {
        while v >= 0x80 {
            out.push((v as u8) | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }
    /// A varint field.
    pub fn int(tag: u64, v: i64) -> Vec<u8> {
        let mut out = Vec::new();
        varint(tag << 3, &mut out);
        varint(v as u64, &mut out);
        out
    }
    /// A float field.
    pub fn float(tag: u64, v: f32) -> Vec<u8> {
        let mut out = Vec::new();
        varint((tag << 3) | 5, &mut out);
        out.extend_from_slice(&v.to_le_bytes());
        out
    }
    /// A length-delimited field (bytes, string or message).
    pub fn bytes(tag: u64, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        varint((tag << 3) | 2, &mut out);
        varint(data.len() as u64, &mut out);
        out.extend_from_slice(data);
        out
    }
}

/// An ONNX attribute: (name, int or float).
enum OnnxAttr {
    Int(&'static str, i64),
    Float(&'static str, f32),
}

/// An ONNX `NodeProto`.
fn onnx_node(op: &str, name: &str, inputs: &[&str], output: &str, attrs: &[OnnxAttr]) -> Vec<u8> {
    let mut n = Vec::new();
    for i in inputs {
        n.extend(pb::bytes(1, i.as_bytes()));
    }
    n.extend(pb::bytes(2, output.as_bytes()));
    n.extend(pb::bytes(3, name.as_bytes()));
    n.extend(pb::bytes(4, op.as_bytes()));
    for a in attrs {
        let body = match a {
            OnnxAttr::Int(k, v) => [pb::bytes(1, k.as_bytes()), pb::int(3, *v), pb::int(20, 2)].concat(),
            OnnxAttr::Float(k, v) => [pb::bytes(1, k.as_bytes()), pb::float(2, *v), pb::int(20, 1)].concat(),
        };
        n.extend(pb::bytes(5, &body));
    }
    n
}

/// An ONNX float `TensorProto` with raw data; `external` moves its data to another file.
fn onnx_tensor(name: &str, dims: &[i64], data_type: i64, external: bool) -> Vec<u8> {
    let count: i64 = dims.iter().product();
    let mut t = Vec::new();
    for &d in dims {
        t.extend(pb::int(1, d));
    }
    t.extend(pb::int(2, data_type));
    t.extend(pb::bytes(8, name.as_bytes()));
    if external {
        let entry = [pb::bytes(1, b"location"), pb::bytes(2, b"weights.bin")].concat();
        t.extend(pb::bytes(13, &entry));
        t.extend(pb::int(14, 1));
    } else {
        let width = if data_type == 7 { 8 } else { 4 };
        t.extend(pb::bytes(9, &f32s(count as usize).repeat(width / 4)));
    }
    t
}

/// An ONNX `ValueInfoProto` of a float tensor `[batch, features]`.
fn onnx_value(name: &str, features: i64) -> Vec<u8> {
    let dims = [pb::bytes(1, &pb::bytes(2, b"batch")), pb::bytes(1, &pb::int(1, features))].concat();
    let tensor = [pb::int(1, 1), pb::bytes(2, &dims)].concat();
    [pb::bytes(1, name.as_bytes()), pb::bytes(2, &pb::bytes(1, &tensor))].concat()
}

/// A 2-3-1 network as `torch.onnx.export` writes it: Gemm, Relu, Gemm. `edit` may change the
/// nodes and the initializers (name, dims, data type, external) before they are written.
#[allow(clippy::type_complexity)]
fn onnx_net(edit: impl FnOnce(&mut Vec<Vec<u8>>, &mut Vec<(&'static str, Vec<i64>, i64, bool)>)) -> Vec<u8> {
    let gemm = |name: &str, x: &str, w: &str, b: &str, y: &str| {
        onnx_node("Gemm", name, &[x, w, b], y, &[OnnxAttr::Int("transB", 1), OnnxAttr::Float("alpha", 1.0)])
    };
    let mut nodes = vec![
        gemm("/0/Gemm", "obs", "0.weight", "0.bias", "h"),
        onnx_node("Relu", "/1/Relu", &["h"], "a", &[]),
        gemm("/2/Gemm", "a", "2.weight", "2.bias", "out"),
    ];
    let mut inits = vec![
        ("0.weight", vec![3, 2], 1, false),
        ("0.bias", vec![3], 1, false),
        ("2.weight", vec![1, 3], 1, false),
        ("2.bias", vec![1], 1, false),
    ];
    edit(&mut nodes, &mut inits);
    let mut g = Vec::new();
    for n in &nodes {
        g.extend(pb::bytes(1, n));
    }
    for (name, dims, dt, ext) in &inits {
        g.extend(pb::bytes(5, &onnx_tensor(name, dims, *dt, *ext)));
    }
    g.extend(pb::bytes(11, &onnx_value("obs", 2)));
    g.extend(pb::bytes(12, &onnx_value("out", 1)));
    [pb::int(1, 8), pb::bytes(2, b"hand"), pb::bytes(7, &g), pb::bytes(8, &pb::int(2, 17))].concat()
}

/// The PPO CartPole `model.zip` fixture rebuilt with `edit` applied to each entry (name, bytes)
/// -> new bytes, or `None` to leave the entry out; entries stay stored, as SB3 writes them.
fn sb3_zip(edit: impl Fn(&str, Vec<u8>) -> Option<Vec<u8>>) -> Vec<u8> {
    rezip(std::fs::read(fixtures().join("sb3/ppo_cartpole/model.zip")).unwrap(), edit)
}

/// `policy.pth` of the fixture with `data.pkl` patched (`from` -> `to`, once).
fn sb3_patch_pkl(from: &[u8], to: &[u8]) -> Vec<u8> {
    sb3_zip(|name, data| {
        if name != "policy.pth" {
            return Some(data);
        }
        let patch = |n: &str, d: Vec<u8>| {
            if !n.ends_with("data.pkl") {
                return Some(d);
            }
            let at = d.windows(from.len()).position(|w| w == from).expect("pattern in data.pkl");
            Some([&d[..at], to, &d[at + from.len()..]].concat())
        };
        Some(rezip(data, patch))
    })
}

/// A zip archive's bytes rebuilt with `edit` applied to each entry.
fn rezip(bytes: Vec<u8>, edit: impl Fn(&str, Vec<u8>) -> Option<Vec<u8>>) -> Vec<u8> {
    use std::io::{Read, Write};
    let mut zin = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    let mut zout = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for i in 0..zin.len() {
        let mut f = zin.by_index(i).unwrap();
        let name = f.name().unwrap().into_owned();
        let mut data = Vec::new();
        f.read_to_end(&mut data).unwrap();
        if let Some(data) = edit(&name, data) {
            zout.start_file(name, opts).unwrap();
            zout.write_all(&data).unwrap();
        }
    }
    zout.finish().unwrap().into_inner()
}

/// The fixture with `data[key][":serialized:"]` replaced by the base64 of `pickle`.
fn sb3_serialized(key: &str, pickle: &[u8]) -> Vec<u8> {
    sb3_zip(|name, data| {
        if name != "data" {
            return Some(data);
        }
        let mut json: serde_json::Value = serde_json::from_slice(&data).unwrap();
        json[key][":serialized:"] = serde_json::Value::String(base64(pickle));
        Some(serde_json::to_vec(&json).unwrap())
    })
}

fn base64(b: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in b.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for i in 0..4 {
            if i <= c.len() {
                s.push(char::from(A[((n >> (18 - 6 * i)) & 63) as usize]));
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// A protocol-4 pickle of the global `module.name`.
fn pickled_global(module: &str, name: &str) -> Vec<u8> {
    let mut p = b"\x80\x04".to_vec();
    for s in [module, name] {
        p.push(0x8c);
        p.push(s.len() as u8);
        p.extend_from_slice(s.as_bytes());
    }
    p.extend_from_slice(b"\x93.");
    p
}

#[derive(Clone, Copy)]
enum Cmd {
    Mlp,
    Trees,
}

#[derive(Clone)]
struct Case {
    name: &'static str,
    cmd: Cmd,
    /// Files besides the defaults (`m.safetensors`/`m.json`, `bg.csv`, `x.csv`) or replacing them.
    files: Vec<(&'static str, Vec<u8>)>,
    /// The file the message must name.
    blame: &'static str,
    fragment: &'static str,
}

fn mlp(
    name: &'static str,
    files: Vec<(&'static str, Vec<u8>)>,
    blame: &'static str,
    fragment: &'static str,
) -> Case {
    Case { name, cmd: Cmd::Mlp, files, blame, fragment }
}

fn trees(
    name: &'static str,
    files: Vec<(&'static str, Vec<u8>)>,
    blame: &'static str,
    fragment: &'static str,
) -> Case {
    Case { name, cmd: Cmd::Trees, files, blame, fragment }
}

fn xgb() -> serde_json::Value {
    let p = fixtures().join("trees/xgb_binary_missing/model.json");
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

fn xgb_with(edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let mut m = xgb();
    edit(&mut m["learner"]["gradient_booster"]["model"]["trees"][0]);
    serde_json::to_vec(&m).unwrap()
}

fn lgb() -> String {
    std::fs::read_to_string(fixtures().join("trees/lgb_binary_missing/model.txt")).unwrap()
}

fn lgb_with(from: &str, to: &str) -> Vec<u8> {
    let text = lgb();
    assert!(text.contains(from), "fixture changed: {from}");
    text.replacen(from, to, 1).into_bytes()
}

fn cases() -> Vec<Case> {
    let good = net(None, None, None);
    let xgb_good = serde_json::to_vec(&xgb()).unwrap();
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let vecnorm = std::fs::read(fixtures().join("mlp/sb3_ppo_cartpole_vecnorm/vec_normalize.pkl")).unwrap();
    let norm_obs_off = std::fs::read(fixtures().join("mlp/bad/vec_normalize_norm_obs_false.pkl")).unwrap();
    vec![
        // Observation normalization (VecNormalize pickles).
        mlp(
            "truncated VecNormalize pickle",
            vec![("vn.pkl", vecnorm[..vecnorm.len() / 2].to_vec())],
            "vn.pkl",
            "byte",
        ),
        mlp(
            "pickle that is not a VecNormalize",
            vec![(
                "vn.pkl",
                b"\x80\x04\x95\x0a\x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x01a\x94K\x01s.".to_vec(),
            )],
            "vn.pkl",
            "not a stable-baselines3 VecNormalize pickle (found dict)",
        ),
        mlp(
            "VecNormalize of another observation size",
            vec![("vn.pkl", vecnorm.clone())],
            "vn.pkl",
            "normalizes 4 features but the model",
        ),
        mlp("VecNormalize without norm_obs", vec![("vn.pkl", norm_obs_off)], "vn.pkl", "norm_obs is False"),
        // MLP inputs.
        // stable-baselines3 model.zip files.
        mlp(
            "truncated sb3 zip",
            vec![("m.zip", {
                let z = sb3_zip(|_, d| Some(d));
                z[..z.len() / 2].to_vec()
            })],
            "m.zip",
            "not a readable zip archive",
        ),
        mlp(
            "sb3 zip without policy.pth",
            vec![("m.zip", sb3_zip(|n, d| (n != "policy.pth").then_some(d)))],
            "m.zip",
            "without 'policy.pth'",
        ),
        mlp(
            "sb3 tensor of the wrong shape",
            // action_net.weight size (2, 64) stride (64, 1) -> size (2, 32) stride (32, 1).
            vec![("m.zip", sb3_patch_pkl(b"QK\x00K\x02K@\x86qIK@K\x01", b"QK\x00K\x02K \x86qIK K\x01"))],
            "m.zip",
            "tensor action_net.weight takes 32 inputs but the layer before it has 64 outputs",
        ),
        mlp(
            "sb3 tensor larger than its storage",
            // action_net.weight size (2, 64) -> (3, 64): 192 values in a storage of 128.
            vec![("m.zip", sb3_patch_pkl(b"QK\x00K\x02K@\x86qI", b"QK\x00K\x03K@\x86qI"))],
            "m.zip",
            "tensor action_net.weight: offset 0 + 192 values runs past the storage's 128 values",
        ),
        mlp(
            "sb3 CnnPolicy",
            vec![(
                "m.zip",
                sb3_serialized(
                    "policy_class",
                    &pickled_global("stable_baselines3.common.policies", "ActorCriticCnnPolicy"),
                ),
            )],
            "m.zip",
            "CnnPolicy",
        ),
        mlp(
            "sb3 Dict observation space",
            vec![(
                "m.zip",
                sb3_serialized(
                    "observation_space",
                    b"\x80\x04\x8c\x15gymnasium.spaces.dict\x8c\x04Dict\x93)\x81}b.",
                ),
            )],
            "m.zip",
            "Dict observation spaces are not supported",
        ),
        mlp(
            "sb3 pickle with an unknown opcode",
            vec![("m.zip", sb3_serialized("observation_space", b"\x80\x04K\x01\xff."))],
            "m.zip",
            "unsupported opcode 0xff (opcode at byte 4)",
        ),
        mlp(
            "sb3 unknown algorithm",
            vec![(
                "m.zip",
                sb3_serialized("policy_class", &pickled_global("sb3_contrib.qrdqn.policies", "QRDQNPolicy")),
            )],
            "m.zip",
            "is not supported (stable-baselines3 PPO, A2C, DQN, SAC or TD3",
        ),
        mlp("nan input", vec![("x.csv", b"a,b\n0.5,nan\n".to_vec())], "x.csv", "missing or NaN"),
        mlp("empty cell input", vec![("x.csv", b"a,b\n0.5,\n".to_vec())], "x.csv", "missing or NaN"),
        mlp("inf input", vec![("x.csv", b"a,b\ninf,1\n".to_vec())], "x.csv", "infinite"),
        mlp("-inf background", vec![("bg.csv", b"a,b\n-inf,1\n".to_vec())], "bg.csv", "infinite"),
        mlp("nan background", vec![("bg.csv", b"a,b\n1,NaN\n".to_vec())], "bg.csv", "missing or NaN"),
        mlp(
            "csv wider than model",
            vec![("x.csv", b"a,b,c\n1,2,3\n".to_vec())],
            "x.csv",
            "3 columns, but the model",
        ),
        mlp(
            "csv narrower than model",
            vec![("bg.csv", b"a\n1\n".to_vec())],
            "bg.csv",
            "1 columns, but the model",
        ),
        mlp("ragged csv row", vec![("x.csv", b"a,b\n1,2,3\n".to_vec())], "x.csv", "line 2: 3 values"),
        mlp("not a number", vec![("x.csv", b"a,b\n1,x\n".to_vec())], "x.csv", "'x' is not a number"),
        mlp("empty background", vec![("bg.csv", b"a,b\n".to_vec())], "bg.csv", "no rows"),
        mlp("empty background file", vec![("bg.csv", vec![])], "bg.csv", "empty file"),
        mlp(
            "unknown tensor key",
            vec![("m.safetensors", net(None, Some("extra"), None))],
            "m.safetensors",
            "unknown tensor 'extra'",
        ),
        mlp(
            "missing tensor key",
            vec![("m.safetensors", net(Some("2.bias"), None, None))],
            "m.safetensors",
            "missing tensor 2.bias",
        ),
        mlp(
            "inconsistent layer shapes",
            vec![("m.safetensors", net(None, None, Some(("2.weight", &[1, 4]))))],
            "m.safetensors",
            "takes 4 inputs but the layer before it has 3 outputs",
        ),
        mlp(
            "bias shape",
            vec![("m.safetensors", net(None, None, Some(("0.bias", &[2]))))],
            "m.safetensors",
            "tensor 0.bias has shape [2], expected [3]",
        ),
        mlp(
            "weight rank",
            vec![("m.safetensors", net(None, None, Some(("0.weight", &[6]))))],
            "m.safetensors",
            "expected [outputs, inputs]",
        ),
        mlp(
            "truncated header",
            vec![("m.safetensors", good[..20].to_vec())],
            "m.safetensors",
            "not a valid safetensors file",
        ),
        mlp(
            "truncated data",
            vec![("m.safetensors", good[..good.len() - 1].to_vec())],
            "m.safetensors",
            "not a valid safetensors file",
        ),
        mlp(
            "empty model file",
            vec![("m.safetensors", vec![])],
            "m.safetensors",
            "not a valid safetensors file",
        ),
        mlp(
            "header length past the end",
            vec![("m.safetensors", {
                let mut b = good.clone();
                b[..8].copy_from_slice(&(n as u64 + 1000).to_le_bytes());
                b
            })],
            "m.safetensors",
            "not a valid safetensors file",
        ),
        mlp(
            "offsets past the end",
            vec![(
                "m.safetensors",
                safetensors(
                    &[("0.weight", "F32", &[1, 2], f32s(2)), ("0.bias", "F32", &[1], f32s(1))],
                    Some("relu"),
                    Some(("\"data_offsets\":[8,12]", "\"data_offsets\":[8,4000]")),
                ),
            )],
            "m.safetensors",
            "not a valid safetensors file",
        ),
        mlp(
            "unsupported dtype",
            vec![(
                "m.safetensors",
                safetensors(
                    &[("0.weight", "I64", &[1, 2], vec![0; 16]), ("0.bias", "F32", &[1], f32s(1))],
                    Some("relu"),
                    None,
                ),
            )],
            "m.safetensors",
            "dtype I64",
        ),
        mlp(
            "nan weight",
            vec![(
                "m.safetensors",
                safetensors(
                    &[
                        (
                            "0.weight",
                            "F32",
                            &[1, 2],
                            [f32::NAN, 1.0].iter().flat_map(|v| v.to_le_bytes()).collect(),
                        ),
                        ("0.bias", "F32", &[1], f32s(1)),
                    ],
                    Some("relu"),
                    None,
                ),
            )],
            "m.safetensors",
            "tensor 0.weight: value 0 is NaN or infinite",
        ),
        // ONNX networks (the good one is accepted: see `the_hand_made_onnx_net_is_good`).
        mlp(
            "truncated onnx",
            vec![("m.onnx", {
                let g = onnx_net(|_, _| ());
                g[..g.len() / 2].to_vec()
            })],
            "m.onnx",
            "not a valid ONNX file",
        ),
        mlp("empty onnx", vec![("m.onnx", vec![])], "m.onnx", "no graph"),
        mlp(
            "onnx unknown op",
            vec![("m.onnx", onnx_net(|n, _| n[1] = onnx_node("Conv", "Conv_3", &["h"], "a", &[])))],
            "m.onnx",
            "node 'Conv_3': op Conv is not supported (Gemm, MatMul+Add, Relu, Tanh, Sigmoid, LeakyRelu, Elu, Selu, Gelu, Softplus, Clip(-1, 1), Sigmoid+Mul (SiLU), Identity, Flatten, Softmax at the end)",
        ),
        mlp(
            "onnx external data",
            vec![("m.onnx", onnx_net(|_, t| t[2].3 = true))],
            "m.onnx",
            "node '/2/Gemm': initializer '2.weight' keeps its data in an external file",
        ),
        mlp(
            "onnx shapes do not chain",
            vec![("m.onnx", onnx_net(|_, t| t[2].1 = vec![1, 4]))],
            "m.onnx",
            "node '/2/Gemm': weight '2.weight' takes 4 inputs but 'a' has 3 features",
        ),
        mlp(
            "onnx bias shape",
            vec![("m.onnx", onnx_net(|_, t| t[1].1 = vec![2]))],
            "m.onnx",
            "bias '0.bias' has shape [2], which does not broadcast to [batch, 3]",
        ),
        mlp(
            "onnx int64 weights",
            vec![("m.onnx", onnx_net(|_, t| t[0].2 = 7))],
            "m.onnx",
            "initializer '0.weight' has data type INT64; expected FLOAT",
        ),
        mlp(
            "onnx gemm transA",
            vec![(
                "m.onnx",
                onnx_net(|n, _| {
                    n[0] = onnx_node(
                        "Gemm",
                        "/0/Gemm",
                        &["obs", "0.weight", "0.bias"],
                        "h",
                        &[OnnxAttr::Int("transA", 1)],
                    )
                }),
            )],
            "m.onnx",
            "Gemm with transA = 1 is not supported",
        ),
        mlp(
            "onnx softmax in the middle",
            vec![("m.onnx", onnx_net(|n, _| n[1] = onnx_node("Softmax", "sm", &["h"], "a", &[])))],
            "m.onnx",
            "node '/2/Gemm': op Gemm follows the Softmax",
        ),
        mlp(
            "onnx branch",
            vec![("m.onnx", onnx_net(|n, _| n[1] = onnx_node("Relu", "r", &["obs"], "a", &[])))],
            "m.onnx",
            "node 'r': op Relu reads 'obs', which is neither the value before it ('h') nor an initializer: the graph is not a single chain",
        ),
        mlp(
            "onnx clip to another range",
            vec![(
                "m.onnx",
                onnx_net(|n, t| {
                    n[1] = onnx_node("Clip", "c", &["h", "lo", "hi"], "a", &[]);
                    t.push(("lo", vec![], 1, false));
                    t.push(("hi", vec![], 1, false));
                }),
            )],
            "m.onnx",
            "node 'c': Clip to [",
        ),
        mlp(
            "onnx selu with other constants",
            vec![(
                "m.onnx",
                onnx_net(|n, _| n[1] = onnx_node("Selu", "s", &["h"], "a", &[OnnxAttr::Float("alpha", 2.0)])),
            )],
            "m.onnx",
            "node 's': Selu with alpha 2 and gamma 1.050701 is not supported (PyTorch's constants only)",
        ),
        mlp(
            "onnx leaky relu with a nan slope",
            vec![(
                "m.onnx",
                onnx_net(|n, _| {
                    n[1] = onnx_node("LeakyRelu", "l", &["h"], "a", &[OnnxAttr::Float("alpha", f32::NAN)])
                }),
            )],
            "m.onnx",
            "node 'l': attribute 'alpha' is NaN",
        ),
        mlp(
            "onnx elu with an unknown attribute",
            vec![(
                "m.onnx",
                onnx_net(|n, _| n[1] = onnx_node("Elu", "e", &["h"], "a", &[OnnxAttr::Int("beta", 1)])),
            )],
            "m.onnx",
            "node 'e': attribute 'beta' of Elu is not supported",
        ),
        mlp(
            "metadata activation with a bad parameter",
            vec![(
                "m.safetensors",
                safetensors(
                    &[("0.weight", "F32", &[1, 2], f32s(2)), ("0.bias", "F32", &[1], f32s(1))],
                    Some("softplus(0)"),
                    None,
                ),
            )],
            "m.safetensors",
            "metadata activation 'softplus(0)' is not one of identity, relu, tanh, sigmoid, hardtanh, leaky_relu(slope)",
        ),
        mlp(
            "batch norm with a negative variance",
            vec![(
                "m.safetensors",
                safetensors(
                    &[
                        ("0.weight", "F32", &[2, 2], f32s(4)),
                        ("0.bias", "F32", &[2], f32s(2)),
                        ("1.running_mean", "F32", &[2], f32s(2)),
                        (
                            "1.running_var",
                            "F32",
                            &[2],
                            [1.0f32, -1.0].iter().flat_map(|v| v.to_le_bytes()).collect(),
                        ),
                        ("3.weight", "F32", &[1, 2], f32s(2)),
                        ("3.bias", "F32", &[1], f32s(1)),
                    ],
                    Some("relu"),
                    None,
                ),
            )],
            "m.safetensors",
            "tensor 1.running_var: value 1 is -1 (with eps 0.00001)",
        ),
        mlp(
            "batch norm after the last linear's activation",
            vec![(
                "m.safetensors",
                safetensors(
                    &[
                        ("0.weight", "F32", &[2, 2], f32s(4)),
                        ("0.bias", "F32", &[2], f32s(2)),
                        ("2.running_mean", "F32", &[2], f32s(2)),
                        (
                            "2.running_var",
                            "F32",
                            &[2],
                            [1.0f32, 2.0].iter().flat_map(|v| v.to_le_bytes()).collect(),
                        ),
                    ],
                    Some("relu"),
                    None,
                ),
            )],
            "m.safetensors",
            "BatchNorm1d 2 follows the last Linear after its activation: it cannot be folded",
        ),
        mlp(
            "onnx two activations",
            vec![(
                "m.onnx",
                onnx_net(|n, _| {
                    n[1] = onnx_node("Relu", "r", &["h"], "h2", &[]);
                    n.insert(2, onnx_node("Tanh", "t", &["h2"], "a", &[]));
                }),
            )],
            "m.onnx",
            "node 't': op Tanh right after another activation is not supported",
        ),
        mlp(
            "onnx output not at the end",
            vec![(
                "m.onnx",
                onnx_net(|n, _| {
                    n.pop();
                }),
            )],
            "m.onnx",
            "the graph output 'out' is not the end of the chain of nodes",
        ),
        mlp(
            "onnx weight not an initializer",
            vec![("m.onnx", onnx_net(|_, t| t[0].0 = "w0"))],
            "m.onnx",
            "op Gemm reads '0.weight', which is neither the value before it ('obs') nor an initializer",
        ),
        // Tree models.
        trees(
            "truncated json",
            vec![("m.json", xgb_good[..xgb_good.len() / 2].to_vec())],
            "m.json",
            "invalid JSON",
        ),
        trees("truncated lightgbm", vec![("m.txt", lgb().as_bytes()[..300].to_vec())], "m.txt", "truncated"),
        trees(
            "unknown format",
            vec![("m.bin", b"\x01\x02garbage".to_vec())],
            "m.bin",
            "cannot tell the model format",
        ),
        trees(
            "invalid blob",
            vec![("m.embex", [blob_head(), vec![0xff, 0xff]].concat())],
            "m.embex",
            "invalid blob",
        ),
        trees(
            "blob of an older layout",
            vec![("m.embex", b"EMBXTREE\x01\x00\xff\xff".to_vec())],
            "m.embex",
            "blob version [1, 0], expected 2",
        ),
        trees(
            "csv width differs from num_feature",
            vec![("m.json", xgb_good.clone()), ("x.csv", b"a,b\n1,2\n".to_vec())],
            "x.csv",
            "30",
        ),
        trees(
            "child out of range",
            vec![("m.json", xgb_with(|t| t["left_children"][0] = 999.into()))],
            "m.json",
            "tree 0 node 0: left child 999 out of range",
        ),
        trees(
            "cycle",
            vec![("m.json", xgb_with(|t| t["left_children"][2] = 0.into()))],
            "m.json",
            "reached twice (a cycle or a shared child)",
        ),
        trees(
            "negative feature",
            vec![("m.json", xgb_with(|t| t["split_indices"][0] = (-3).into()))],
            "m.json",
            "feature index -3 out of range",
        ),
        trees(
            "huge feature",
            vec![("m.json", xgb_with(|t| t["split_indices"][0] = 1_000_000_000_000i64.into()))],
            "m.json",
            "feature index 1000000000000 out of range",
        ),
        trees(
            "nan threshold (lightgbm)",
            vec![("m.txt", lgb_with("threshold=113.14999771118165", "threshold=nan"))],
            "m.txt",
            "threshold NaN is NaN or infinite",
        ),
        trees(
            "lightgbm child out of range",
            vec![("m.txt", lgb_with("right_child=2 3 -4", "right_child=2 3 -40"))],
            "m.txt",
            "tree 0 node 2: right child 46 out of range",
        ),
        // Found by the tree_blob fuzz target: a blob declaring 5.5e18 features passed the checks
        // (and anything sized by the feature count ran out of memory).
        trees(
            "blob with an absurd feature count",
            vec![("m.embex", {
                let mut b = blob_head();
                b.extend_from_slice(&[
                    0x00, 0x00, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x12, 0x02, 0x02, 0x03, 0x02,
                    0xff, 0x76, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x02, 0x00, 0x93, 0x01, 0x00, 0x00,
                    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00,
                ]);
                b.extend_from_slice(&[0x00, 0x00]); // no file thresholds, no file node numbers
                b
            })],
            "m.embex",
            "1369094286720630783 features x 2 outputs is more than the limit of 16777216 attributions per row",
        ),
        // Overflows and absurd counts in the LightGBM header and children (reading the parser
        // after the fuzz find): errors, not arithmetic overflow or huge allocations.
        trees(
            "lightgbm max_feature_idx overflow",
            vec![("m.txt", lgb_with("max_feature_idx=29", "max_feature_idx=18446744073709551615"))],
            "m.txt",
            "'max_feature_idx' is too large",
        ),
        trees(
            "lightgbm absurd num_class",
            vec![("m.txt", lgb_with("num_class=1", "num_class=99999999999999"))],
            "m.txt",
            "more than the limit of 65536 outputs",
        ),
        trees(
            "xgboost absurd num_class",
            vec![("m.json", {
                let mut m = xgb();
                m["learner"]["learner_model_param"]["num_class"] = "1e300".into();
                serde_json::to_vec(&m).unwrap()
            })],
            "m.json",
            "more than the limit of 65536 outputs",
        ),
        trees(
            "lightgbm leaf index overflow",
            vec![("m.txt", lgb_with("left_child=1 4 6", "left_child=1 4 -9223372036854775808"))],
            "m.txt",
            "out of range",
        ),
        trees(
            "lightgbm num_cat overflow",
            vec![("m.txt", lgb_with("num_cat=0", "num_cat=18446744073709551615"))],
            "m.txt",
            "cat_boundaries",
        ),
        trees(
            "lightgbm cycle",
            vec![("m.txt", lgb_with("left_child=1 4 6", "left_child=1 4 0"))],
            "m.txt",
            "reached twice",
        ),
        trees(
            "lightgbm negative feature",
            vec![("m.txt", lgb_with("split_feature=22 27", "split_feature=22 -27"))],
            "m.txt",
            "feature index -27 out of range",
        ),
        trees(
            "infinite threshold",
            vec![("m.json", xgb_with(|t| t["split_conditions"][0] = 1e39.into()))],
            "m.json",
            "is NaN or infinite",
        ),
        trees(
            "negative cover",
            vec![("m.json", xgb_with(|t| t["sum_hessian"][3] = (-1.0).into()))],
            "m.json",
            "tree 0 node 3: cover -1 is negative or not finite",
        ),
        trees(
            "absurd depth",
            vec![("m.json", {
                let splits = 40usize;
                let n = 2 * splits + 1;
                let (mut left, mut right) = (vec![-1i64; n], vec![-1i64; n]);
                for k in 0..splits {
                    left[2 * k] = 2 * k as i64 + 1;
                    right[2 * k] = 2 * k as i64 + 2;
                }
                xgb_with(|t| {
                    *t = serde_json::json!({
                        "left_children": left, "right_children": right,
                        "split_indices": vec![0; n], "split_conditions": vec![0.5; n], "default_left": vec![0; n],
                        "sum_hessian": vec![1.0; n], "split_type": vec![0; n], "categories": [], "categories_nodes": [],
                        "categories_segments": [], "categories_sizes": [], "id": 0,
                        "tree_param": {"num_feature": "30", "num_nodes": n.to_string(), "size_leaf_vector": "1"}
                    })
                })
            })],
            "m.json",
            "depth exceeds the limit of 32",
        ),
    ]
}

#[test]
fn every_bad_input_is_rejected_with_a_message_naming_file_and_problem() {
    let mut failures = Vec::new();
    // Chunks of one row: every check and message must hold in a later chunk too.
    for (case, chunk_rows) in cases().into_iter().flat_map(|c| [(c.clone(), Some(1)), (c, None)]) {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n);
        std::fs::write(p("m.safetensors"), net(None, None, None)).unwrap();
        std::fs::write(p("bg.csv"), "a,b\n0.1,0.2\n-0.3,0.4\n").unwrap();
        std::fs::write(p("x.csv"), "a,b\n1,2\n").unwrap();
        let mut model = match case.cmd {
            Cmd::Mlp => p("m.safetensors"),
            Cmd::Trees => {
                let data = fixtures().join("trees/xgb_binary_missing/data.csv");
                std::fs::copy(&data, p("x.csv")).unwrap();
                p("m.json")
            }
        };
        for (name, bytes) in &case.files {
            std::fs::write(p(name), bytes).unwrap();
            if name.starts_with("m.") {
                model = p(name);
            }
        }
        if let Cmd::Trees = case.cmd
            && !model.exists()
        {
            std::fs::write(&model, serde_json::to_vec(&xgb()).unwrap()).unwrap();
        }
        let out = p("phi.csv");
        let result = match case.cmd {
            Cmd::Mlp => explain_mlp::run(&ExplainMlpArgs {
                model,
                background: p("bg.csv"),
                data: p("x.csv"),
                method: MlpMethod::Deepshap,
                steps: 50,
                activation: None,
                obs_normalization: case.files.iter().any(|f| f.0 == "vn.pkl").then(|| p("vn.pkl")),
                baseline: None,
                out: out.clone(),
                chunk_rows,
                threads: None,
            }),
            Cmd::Trees => explain_trees::run(&ExplainTreesArgs {
                model,
                format: None,
                data: p("x.csv"),
                background: None,
                algorithm: Algorithm::Fast,
                interactions: false,
                out: out.clone(),
                chunk_rows,
                threads: None,
            }),
        };
        let blamed = p(case.blame).display().to_string();
        match result {
            Ok(()) => failures.push(format!("{} (chunks of {chunk_rows:?}): accepted", case.name)),
            Err(e) => {
                let msg = e.to_string();
                let named = msg.contains(&blamed);
                if !named || !msg.contains(case.fragment) || msg.contains('\n') || out.exists() {
                    failures.push(format!(
                        "{} (chunks of {chunk_rows:?}): got {msg:?}, want {:?} naming {}",
                        case.name, case.fragment, case.blame
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} cases failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn the_hand_made_onnx_net_is_good() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.onnx");
    std::fs::write(&path, onnx_net(|_, _| ())).unwrap();
    let model = embex_io::mlp::load(&path, None).unwrap();
    assert_eq!((model.inputs(), model.outputs(), model.layers.len()), (2, 1, 2));
}

#[test]
fn the_table_covers_networks_and_trees() {
    let c = cases();
    assert!(c.iter().filter(|c| matches!(c.cmd, Cmd::Mlp)).count() >= 20);
    assert!(c.iter().filter(|c| matches!(c.cmd, Cmd::Trees)).count() >= 10);
    let _ = Path::new("");
}
