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

enum Cmd {
    Mlp,
    Trees,
}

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
    vec![
        // MLP inputs.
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
            "features, more than the limit of 16777216",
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
    for case in cases() {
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
                baseline: None,
                out: out.clone(),
            }),
            Cmd::Trees => explain_trees::run(&ExplainTreesArgs {
                model,
                format: None,
                data: p("x.csv"),
                background: None,
                algorithm: Algorithm::Fast,
                out: out.clone(),
            }),
        };
        let blamed = p(case.blame).display().to_string();
        match result {
            Ok(()) => failures.push(format!("{}: accepted", case.name)),
            Err(e) => {
                let msg = e.to_string();
                let named = msg.contains(&blamed);
                if !named || !msg.contains(case.fragment) || msg.contains('\n') || out.exists() {
                    failures.push(format!(
                        "{}: got {msg:?}, want {:?} naming {}",
                        case.name, case.fragment, case.blame
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} cases failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn the_table_covers_networks_and_trees() {
    let c = cases();
    assert!(c.iter().filter(|c| matches!(c.cmd, Cmd::Mlp)).count() >= 20);
    assert!(c.iter().filter(|c| matches!(c.cmd, Cmd::Trees)).count() >= 10);
    let _ = Path::new("");
}
