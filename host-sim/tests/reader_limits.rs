//! Every reader against a file made to amplify (count bombs, huge declared sizes, floods of
//! one-byte opcodes or empty messages, deep nesting, a table millions of columns wide), run
//! through the `embex` binary under a memory ceiling: `ulimit -v` of [`CEILING_MIB`] MiB of
//! address space, set in the child process only, so nothing is measured inside this
//! multi-threaded harness. Each must fail with exit status 1 and one line naming the file and
//! the problem: not an allocation failure, a panic or a signal, which is what reserving memory
//! sized by the file's claims (rather than its bytes) ends in under the ceiling. The limits are
//! listed in `docs/limits.md`.

use embex_core::explain::{Method, Record, frame};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The address space the CLI may use: a few hundred MiB more than it maps doing nothing (its
/// threads' stacks and malloc arenas), far less than any of these files would take unchecked.
const CEILING_MIB: u64 = 1024;

/// The repository's `fixtures/` folder.
fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("fixtures")
}

/// Runs `embex args` under the ceiling and asserts a clean failure: status 1, the last line of
/// stderr `error: <blame>: ...` containing `fragment`, and nothing of a crash.
fn fails_cleanly(args: &[&dyn AsRef<std::ffi::OsStr>], blame: &Path, fragment: &str) {
    let out = Command::new("sh")
        .arg("-c")
        .arg(r#"ulimit -v "$0" && exec "$@""#)
        .arg((CEILING_MIB * 1024).to_string())
        .arg(env!("CARGO_BIN_EXE_embex"))
        .args(args.iter().map(|a| a.as_ref()))
        .output()
        .expect("run embex under sh");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let last = stderr.lines().last().unwrap_or("");
    let what = format!("status {:?}, stderr:\n{stderr}", out.status);
    for crash in ["memory allocation", "panicked", "SIGABRT", "core dumped"] {
        assert!(!stderr.contains(crash), "{what}");
    }
    assert_eq!(out.status.code(), Some(1), "{what}");
    assert!(last.starts_with(&format!("error: {}: ", blame.display())), "{what}");
    assert!(last.contains(fragment), "want {fragment:?}; {what}");
}

/// A 2-input, 1-output linear network (`0.weight`, `0.bias`) as safetensors.
fn net() -> Vec<u8> {
    safetensors_file(&[("0.weight", &[1, 2], &[0.5, -0.5]), ("0.bias", &[1], &[0.1])])
}

fn safetensors_file(tensors: &[(&str, &[usize], &[f32])]) -> Vec<u8> {
    let mut data = Vec::new();
    let entries: Vec<String> = tensors
        .iter()
        .map(|(name, shape, values)| {
            let start = data.len();
            data.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            format!(
                "\"{name}\":{{\"dtype\":\"F32\",\"shape\":{shape:?},\"data_offsets\":[{start},{}]}}",
                data.len()
            )
        })
        .collect();
    let header = format!("{{\"__metadata__\":{{\"activation\":\"relu\"}},{}}}", entries.join(","));
    [&(header.len() as u64).to_le_bytes()[..], header.as_bytes(), &data].concat()
}

/// A fresh directory with the good network `m.safetensors` and tables `bg.csv`, `x.csv`.
fn mlp_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("m.safetensors"), net()).unwrap();
    std::fs::write(dir.path().join("bg.csv"), "a,b\n0.1,0.2\n").unwrap();
    std::fs::write(dir.path().join("x.csv"), "a,b\n1,2\n").unwrap();
    dir
}

/// `embex explain-mlp` in `dir` with `--model model` and extra arguments.
fn explain_mlp(dir: &Path, model: &Path, extra: &[&str], blame: &Path, fragment: &str) {
    let p = |n: &str| dir.join(n);
    let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"explain-mlp", &"--model"];
    args.push(&model);
    let (bg, x, out) = (p("bg.csv"), p("x.csv"), p("phi.csv"));
    args.extend([&"--background" as &dyn AsRef<std::ffi::OsStr>, &bg, &"--data", &x, &"--out", &out]);
    args.extend(extra.iter().map(|e| e as &dyn AsRef<std::ffi::OsStr>));
    fails_cleanly(&args, blame, fragment);
    assert!(!out.exists());
}

/// `embex explain-trees --model model --data data`.
fn explain_trees(model: &Path, data: &Path, blame: &Path, fragment: &str) {
    let out = data.with_file_name("phi.csv");
    fails_cleanly(&[&"explain-trees", &"--model", &model, &"--data", &data, &"--out", &out], blame, fragment);
    assert!(!out.exists());
}

/// A CSV of `width` columns and one row.
fn wide_csv(width: usize) -> Vec<u8> {
    let mut s = Vec::with_capacity(width * 10);
    for i in 0..width {
        write!(s, "{}x{i}", if i == 0 { "" } else { "," }).unwrap();
    }
    s.push(b'\n');
    for i in 0..width {
        s.extend_from_slice(if i == 0 { b"0" } else { b",0" });
    }
    s.push(b'\n');
    s
}

// ---- CSV tables ----

/// The issue's case: a 3,000,001-column background once reserved 4,096 rows of it (98 GB).
#[test]
fn csv_background_wider_than_the_network() {
    let dir = mlp_dir();
    let bg = dir.path().join("bg.csv");
    std::fs::write(&bg, wide_csv(3_000_001)).unwrap();
    let model = dir.path().join("m.safetensors");
    explain_mlp(dir.path(), &model, &[], &bg, "3000001 columns, but the model (");
}

#[test]
fn csv_data_wider_than_the_trees() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("x.csv");
    std::fs::write(&data, wide_csv(3_000_001)).unwrap();
    let model = fixtures().join("trees/xgb_binary_missing/model.json");
    explain_trees(&model, &data, &data, "3000001 columns, but the model (");
}

// ---- pickles ----

/// 30 million `EMPTY_LIST` opcodes: 3.1 GB of RSS before the caps; refused up front now.
#[test]
fn pickle_vecnormalize_over_a_megabyte() {
    let dir = mlp_dir();
    let pkl = dir.path().join("vn.pkl");
    std::fs::write(&pkl, [&b"\x80\x04"[..], &b"]".repeat(30_000_000), b"."].concat()).unwrap();
    let model = dir.path().join("m.safetensors");
    let pkl_arg = pkl.to_str().unwrap().to_string();
    explain_mlp(
        dir.path(),
        &model,
        &["--obs-normalization", &pkl_arg],
        &pkl,
        "too large for a VecNormalize pickle",
    );
}

/// A pickle flood inside a `model.zip` (the `data` entry's pickled observation space): the
/// machine stops at its object cap.
#[test]
fn pickle_flood_stops_at_the_object_cap() {
    let dir = mlp_dir();
    let flood = [&b"\x80\x04"[..], &b"]".repeat(1_200_000), b"."].concat();
    let zip = sb3_zip(|name, data| match name {
        "data" => {
            let mut json: serde_json::Value = serde_json::from_slice(&data).unwrap();
            json["observation_space"][":serialized:"] = base64(&flood).into();
            Some(serde_json::to_vec(&json).unwrap())
        }
        _ => Some(data),
    });
    let model = dir.path().join("m.zip");
    std::fs::write(&model, zip).unwrap();
    explain_mlp(dir.path(), &model, &[], &model.join("data/observation_space"), "more than 1048576 objects");
}

// ---- torch checkpoints (zip) ----

/// One 4 MiB storage viewed by 1,000 tensors (shared through the pickle's memo): 4 GB of f32
/// copies unchecked; the copies may hold no more values than the checkpoint has bytes.
#[test]
fn torch_storage_viewed_a_thousand_times() {
    let dir = mlp_dir();
    let numel: u32 = 1 << 20;
    let mut pkl = b"\x80\x02ccollections\nOrderedDict\n)R".to_vec();
    // The tensor, memoized as 0: _rebuild_tensor_v2(('storage', FloatStorage, '0', 'cpu', n), 0, (n,), (1,), False, OrderedDict())
    pkl.extend_from_slice(b"ctorch._utils\n_rebuild_tensor_v2\n((X\x07\x00\x00\x00storagectorch\nFloatStorage\nX\x01\x00\x00\x000X\x03\x00\x00\x00cpuJ");
    pkl.extend_from_slice(&numel.to_le_bytes());
    pkl.extend_from_slice(b"tQK\x00J");
    pkl.extend_from_slice(&numel.to_le_bytes());
    pkl.extend_from_slice(b"\x85K\x01\x85\x89ccollections\nOrderedDict\n)RtRq\x000(");
    for i in 0..1000 {
        let key = format!("t{i}");
        pkl.push(b'X');
        pkl.extend_from_slice(&(key.len() as u32).to_le_bytes());
        pkl.extend_from_slice(key.as_bytes());
        pkl.extend_from_slice(b"h\x00");
    }
    pkl.extend_from_slice(b"u.");
    let storage = vec![0u8; numel as usize * 4];
    let pth =
        zip_of(&[("policy/data.pkl", &pkl), ("policy/byteorder", b"little"), ("policy/data/0", &storage)]);
    let zip = sb3_zip(|name, data| Some(if name == "policy.pth" { pth.clone() } else { data }));
    let model = dir.path().join("m.zip");
    std::fs::write(&model, zip).unwrap();
    explain_mlp(
        dir.path(),
        &model,
        &[],
        &model.join("policy.pth"),
        "more values than the checkpoint has bytes",
    );
}

// ---- safetensors ----

/// Dimensions of 2^40 x 2^40; a header of a million tensors (60 MB, over 1 GiB parsed by the
/// safetensors crate); one of 60,000, just under the header cap.
#[test]
fn safetensors_huge_dims_and_many_tensors() {
    let dir = mlp_dir();
    let model = dir.path().join("m.safetensors");
    let header = r#"{"0.weight":{"dtype":"F32","shape":[1099511627776,1099511627776],"data_offsets":[0,8]},"0.bias":{"dtype":"F32","shape":[1],"data_offsets":[8,12]}}"#;
    let file = [&(header.len() as u64).to_le_bytes()[..], header.as_bytes(), &[0u8; 12]].concat();
    std::fs::write(&model, file).unwrap();
    explain_mlp(dir.path(), &model, &[], &model, "not a valid safetensors file");
    for (n, fragment) in [(1_000_000, "is larger than the 4194304 accepted"), (60_000, "m.safetensors")] {
        let entries: Vec<String> = (0..n)
            .map(|i| format!("\"t{i}\":{{\"dtype\":\"F32\",\"shape\":[0],\"data_offsets\":[0,0]}}"))
            .collect();
        let header = format!("{{{}}}", entries.join(","));
        std::fs::write(&model, [&(header.len() as u64).to_le_bytes()[..], header.as_bytes()].concat())
            .unwrap();
        explain_mlp(dir.path(), &model, &[], &model, fragment);
    }
}

// ---- ONNX ----

/// Ten million empty `NodeProto`s: 20 MB of protobuf, 1.4 GB decoded unchecked.
#[test]
fn onnx_flood_of_empty_nodes() {
    let dir = mlp_dir();
    let nodes = b"\x0a\x00".repeat(10_000_000);
    let mut file = vec![0x08, 0x08, 0x3a];
    varint(nodes.len() as u64, &mut file);
    file.extend_from_slice(&nodes);
    let model = dir.path().join("m.onnx");
    std::fs::write(&model, file).unwrap();
    explain_mlp(dir.path(), &model, &[], &model, "times the file's");
}

// ---- tree models ----

fn trees_dir(name: &str, model: &[u8]) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let (m, x) = (dir.path().join(name), dir.path().join("x.csv"));
    std::fs::write(&m, model).unwrap();
    std::fs::copy(fixtures().join("trees/xgb_binary_missing/data.csv"), &x).unwrap();
    (dir, m, x)
}

/// A float array declaring 2^40 elements in a few bytes, and arrays nested a million deep.
#[test]
fn ubjson_count_bomb_and_deep_nesting() {
    let (_d, m, x) =
        trees_dir("m.ubj", b"{i\x07learner[$d#L\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00}");
    explain_trees(&m, &x, &m, "do not fit in the");
    let deep = [&b"{i\x07learner"[..], &b"[".repeat(1_000_000), &b"]".repeat(1_000_000), b"}"].concat();
    let (_d, m, x) = trees_dir("m.ubj", &deep);
    explain_trees(&m, &x, &m, "invalid UBJSON");
}

/// Two thousand categorical splits each listing category 16,777,215 (a few bytes of JSON,
/// 2 MiB of bitset each: 4 GB unchecked), and JSON nested a million deep.
#[test]
fn xgboost_category_bitset_bomb_and_deep_nesting() {
    let k = 2000usize;
    let n = 2 * k + 1;
    let (mut left, mut right) = (vec![-1i64; n], vec![-1i64; n]);
    for s in 0..k {
        left[2 * s] = 2 * s as i64 + 1;
        right[2 * s] = 2 * s as i64 + 2;
    }
    let mut split_type = vec![0; n];
    for s in 0..k {
        split_type[2 * s] = 1;
    }
    let mut m: serde_json::Value = serde_json::from_slice(
        &std::fs::read(fixtures().join("trees/xgb_binary_missing/model.json")).unwrap(),
    )
    .unwrap();
    m["learner"]["gradient_booster"]["model"]["trees"][0] = serde_json::json!({
        "left_children": left, "right_children": right, "split_indices": vec![0; n],
        "split_conditions": vec![0.5; n], "default_left": vec![0; n], "sum_hessian": vec![1.0; n],
        "split_type": split_type, "categories": [16_777_215],
        "categories_nodes": (0..k).map(|s| 2 * s).collect::<Vec<_>>(),
        "categories_segments": vec![0; k], "categories_sizes": vec![1; k], "id": 0,
        "tree_param": {"num_feature": "30", "num_nodes": n.to_string(), "size_leaf_vector": "1"}
    });
    let (_d, model, x) = trees_dir("m.json", &serde_json::to_vec(&m).unwrap());
    explain_trees(&model, &x, &model, "category sets take more bitset words than its file size allows");
    let deep = [&b"{\"learner\":"[..], &b"[".repeat(1_000_000), &b"]".repeat(1_000_000), b"}"].concat();
    let (_d, model, x) = trees_dir("m.json", &deep);
    explain_trees(&model, &x, &model, "invalid JSON: recursion limit exceeded");
}

/// A tree declaring a billion leaves with short arrays, and a class count past the limit.
#[test]
fn lightgbm_huge_declared_counts() {
    let text = std::fs::read_to_string(fixtures().join("trees/lgb_binary_missing/model.txt")).unwrap();
    let leaves = text.lines().find(|l| l.starts_with("num_leaves=")).unwrap();
    let (_d, m, x) = trees_dir("m.txt", text.replacen(leaves, "num_leaves=1000000000", 1).as_bytes());
    explain_trees(&m, &x, &m, "tree 0");
    let (_d, m, x) =
        trees_dir("m.txt", text.replacen("num_class=1", "num_class=99999999999999", 1).as_bytes());
    explain_trees(&m, &x, &m, "more than the limit of 65536 outputs");
}

/// A categorical split naming set 1e20 (LightGBM) and a category segment of 1e30 entries at
/// offset 1e30 (XGBoost): indices past `usize` are refused in one line, not overflowed.
#[test]
fn category_indices_past_usize() {
    let seeds = fixtures().join("../fuzz/seeds");
    let (_d, m, x) =
        trees_dir("m.txt", &std::fs::read(seeds.join("lightgbm/crash-category-set-index-1e20.txt")).unwrap());
    explain_trees(&m, &x, &m, "tree 0 node 0: category set 100000000000000000000 out of range");
    let (_d, m, x) =
        trees_dir("m.json", &std::fs::read(seeds.join("xgboost/crash-category-segment-1e30.json")).unwrap());
    explain_trees(
        &m,
        &x,
        &m,
        "tree 0 node 0: category segment of 1000000000000000000000000000000 at 1000000000000000000000000000000 out of range",
    );
}

/// One category set of a million words that a thousand splits name (2 MB of text): copied
/// into every split it would take 4 GB; the copies together are held to the file's size.
#[test]
fn lightgbm_category_set_shared_by_a_thousand_splits() {
    let width = std::fs::read_to_string(fixtures().join("trees/xgb_binary_missing/data.csv"))
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .split(',')
        .count();
    let (splits, words) = (1000usize, 1_000_000usize);
    let list = |v: &mut dyn Iterator<Item = String>| v.collect::<Vec<_>>().join(" ");
    let text = format!(
        "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\nmax_feature_idx={}\nobjective=binary sigmoid:1\n\nTree=0\nnum_leaves={}\nnum_cat=1\nsplit_feature={}\nthreshold={}\ndecision_type={}\nleft_child={}\nright_child={}\nleaf_value={}\nleaf_count={}\ninternal_count={}\ncat_boundaries=0 {words}\ncat_threshold={}\nis_linear=0\nshrinkage=1\n\nend of trees\n",
        width - 1,
        splits + 1,
        list(&mut (0..splits).map(|_| "0".into())),
        list(&mut (0..splits).map(|_| "0".into())),
        list(&mut (0..splits).map(|_| "1".into())),
        list(&mut (0..splits).map(|i| format!("{}", -(i as i64) - 1))),
        list(&mut (0..splits).map(|i| if i + 1 < splits {
            format!("{}", i + 1)
        } else {
            format!("{}", -(splits as i64) - 1)
        })),
        list(&mut (0..=splits).map(|_| "0.5".into())),
        list(&mut (0..=splits).map(|_| "1".into())),
        list(&mut (0..splits).map(|_| "2".into())),
        list(&mut (0..words).map(|_| "1".into())),
    );
    let (_d, m, x) = trees_dir("m.txt", text.as_bytes());
    explain_trees(&m, &x, &m, "category sets take more bitset words than its file size allows");
}

/// Ten million empty splits in one oblivious tree (`{}` is a split: 3 bytes of JSON, 56 in
/// memory): counted, not held.
#[test]
fn catboost_flood_of_empty_splits() {
    let splits = vec!["{}"; 10_000_000].join(",");
    let model = format!(
        r#"{{"features_info":{{"float_features":[{{"feature_index":0,"flat_feature_index":0}}]}},"model_info":{{"params":{{"loss_function":{{"type":"RMSE"}}}}}},"oblivious_trees":[{{"leaf_values":[0],"leaf_weights":[1],"splits":[{splits}]}}]}}"#
    );
    let (_d, m, x) = trees_dir("m.json", model.as_bytes());
    explain_trees(&m, &x, &m, "tree 0: depth 10000000 exceeds the limit of 32");
}

/// A scikit-learn export declaring 10^18 features and a tree of mismatched arrays.
#[test]
fn sklearn_huge_feature_count() {
    let model = r#"{"format":"embex-sklearn-trees","version":1,"n_features":1000000000000000000,"n_outputs":1,"link":"identity","base_score":[0],"tree_scale":1,"trees":[{"group":0,"children_left":[-1],"children_right":[-1],"feature":[-2],"threshold":[0],"missing_go_to_left":[0],"value":[1],"weighted_n_node_samples":[1]}]}"#;
    let (_d, m, x) = trees_dir("m.json", model.as_bytes());
    explain_trees(&m, &x, &m, "more than the limit of 16777216");
}

/// A blob of 30 million empty feature names: one byte each in the file, 48 decoded.
#[test]
fn blob_flood_of_empty_feature_names() {
    let mut b =
        [embex_io::trees::BLOB_MAGIC.as_slice(), &embex_io::trees::BLOB_VERSION.to_le_bytes()].concat();
    b.push(0); // description ""
    b.push(1); // feature_names: Some
    varint(30_000_000, &mut b);
    b.extend(std::iter::repeat_n(0u8, 30_000_000));
    b.extend_from_slice(&[0; 64]);
    let (_d, m, x) = trees_dir("m.embex", &b);
    explain_trees(&m, &x, &m, "feature names would take");
}

// ---- record frames ----

/// Two intact frames numbered 0 and 4,294,967,295: listing the numbers between them once took
/// 16 GiB; they are counted, and the first million listed.
#[test]
fn frames_with_a_gap_of_four_billion() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("log.frames");
    let mut stream = Vec::new();
    for seq in [0, u32::MAX] {
        let r = Record::new(seq, Method::DeepShap, 0, &[0.5], 0.25, &[0.25]).unwrap();
        stream.extend_from_slice(frame::encode(seq, &r, &mut [0; frame::MAX_FRAME]).unwrap());
    }
    std::fs::write(&path, stream).unwrap();
    let out = dir.path().join("records.jsonl");
    fails_cleanly(&[&"decode", &path, &"--out", &out], &path, "missing sequence numbers: [1, 2, 3,");
    assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 2);
}

// ---- helpers: zips, base64, varints ----

/// The PPO CartPole `model.zip` fixture rebuilt with `edit` applied to each entry.
fn sb3_zip(edit: impl Fn(&str, Vec<u8>) -> Option<Vec<u8>>) -> Vec<u8> {
    use std::io::Read;
    let bytes = std::fs::read(fixtures().join("sb3/ppo_cartpole/model.zip")).unwrap();
    let mut zin = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    let mut entries = Vec::new();
    for i in 0..zin.len() {
        let mut f = zin.by_index(i).unwrap();
        let name = f.name().unwrap().into_owned();
        let mut data = Vec::new();
        f.read_to_end(&mut data).unwrap();
        if let Some(data) = edit(&name, data) {
            entries.push((name, data));
        }
    }
    let refs: Vec<(&str, &[u8])> = entries.iter().map(|(n, d)| (n.as_str(), d.as_slice())).collect();
    zip_of(&refs)
}

/// A zip archive of stored entries.
fn zip_of(entries: &[(&str, &[u8])]) -> Vec<u8> {
    let mut z = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .large_file(false);
    for (name, data) in entries {
        z.start_file(*name, opts).unwrap();
        z.write_all(data).unwrap();
    }
    z.finish().unwrap().into_inner()
}

fn base64(b: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(b.len() * 4 / 3 + 4);
    for c in b.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for i in 0..4 {
            s.push(if i <= c.len() { char::from(A[((n >> (18 - 6 * i)) & 63) as usize]) } else { '=' });
        }
    }
    s
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A LightGBM model declaring 10,000 features and a row of that width: `--interactions` would
/// need 10^8 values (400 MB) per row; refused in one line, under the memory ceiling.
#[test]
fn interactions_of_a_very_wide_model() {
    let text = std::fs::read_to_string(fixtures().join("trees/lgb_binary_missing/model.txt")).unwrap();
    let width = 10_000;
    let names: Vec<String> = (0..width).map(|i| format!("x{i}")).collect();
    let text: String = text
        .lines()
        .map(|l| {
            if l.starts_with("max_feature_idx=") {
                format!("max_feature_idx={}", width - 1)
            } else if l.starts_with("feature_names=") {
                format!("feature_names={}", names.join(" "))
            } else if l.starts_with("feature_infos=") {
                format!("feature_infos={}", vec!["none"; width].join(" "))
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let (_d, m, x) = trees_dir("m.txt", text.as_bytes());
    std::fs::write(&x, wide_csv(width)).unwrap();
    let out = x.with_file_name("phi.csv");
    fails_cleanly(
        &[&"explain-trees", &"--model", &m, &"--data", &x, &"--interactions", &"--out", &out],
        &m,
        "interaction values of 10000 features x 1 outputs are 100000000 values per row, more than the limit of 67108864",
    );
    assert!(!out.exists());
}
