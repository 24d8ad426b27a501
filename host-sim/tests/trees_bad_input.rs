//! Bad model files and data: a one-line error naming the file and the tree/node, an `Err`
//! (the binary turns it into a non-zero exit; see host-sim/tests/cli_trees.rs), no panic, and
//! no output file.

use embex_host_sim::cmd::explain_trees::{ExplainTreesArgs, run};
use embex_io::explain::TreeAlgorithm as Algorithm;
/// The repository's `fixtures/` folder.
fn fixtures() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("fixtures")
}
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

fn case(c: &str) -> PathBuf {
    fixtures().join("trees").join(c)
}

/// Runs explain-trees on `model_bytes` (saved as `name`) and returns the error message,
/// checking it is one line naming the model file and that nothing was written.
fn fails(name: &str, model_bytes: &[u8], data: &Path) -> String {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join(name);
    std::fs::write(&model, model_bytes).unwrap();
    let out = dir.path().join("phi.csv");
    let args = ExplainTreesArgs {
        model: model.clone(),
        format: None,
        data: data.to_path_buf(),
        background: None,
        algorithm: Algorithm::Fast,
        interactions: false,
        out: out.clone(),
        chunk_rows: None,
        threads: None,
    };
    let err = run(&args).expect_err("bad input must be an error").to_string();
    assert!(!err.contains('\n'), "not one line: {err}");
    assert!(!out.exists(), "partial output written for: {err}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 1, "stray files {left:?}");
    err.replace(&dir.path().display().to_string(), "DIR")
}

fn xgb_model(c: &str) -> Value {
    serde_json::from_slice(&std::fs::read(case(c).join("model.json")).unwrap()).unwrap()
}

fn tree0(m: &mut Value) -> &mut Value {
    &mut m["learner"]["gradient_booster"]["model"]["trees"][0]
}

fn xgb_fails(m: &Value) -> String {
    fails("m.json", &serde_json::to_vec(m).unwrap(), &case("xgb_binary_missing").join("data.csv"))
}

fn lgb_text() -> String {
    std::fs::read_to_string(case("lgb_binary_missing").join("model.txt")).unwrap()
}

fn lgb_fails(text: &str) -> String {
    fails("m.txt", text.as_bytes(), &case("lgb_binary_missing").join("data.csv"))
}

#[test]
fn truncated_and_invalid_files() {
    let json = std::fs::read(case("xgb_binary_missing").join("model.json")).unwrap();
    let e = fails("m.json", &json[..json.len() / 2], &case("xgb_binary_missing").join("data.csv"));
    assert!(e.starts_with("DIR/m.json: invalid JSON"), "{e}");
    let text = lgb_text();
    let e = lgb_fails(&text[..text.len() / 2]);
    assert!(e.starts_with("DIR/m.txt: truncated"), "{e}");
    let e = fails("m.bin", b"\x00\x01garbage", &case("xgb_binary_missing").join("data.csv"));
    assert!(e.starts_with("DIR/m.bin: cannot tell the model format"), "{e}");
    let head =
        [embex_io::trees::BLOB_MAGIC.as_slice(), &embex_io::trees::BLOB_VERSION.to_le_bytes()].concat();
    let e =
        fails("m.embex", &[head, vec![0xff, 0xff]].concat(), &case("xgb_binary_missing").join("data.csv"));
    assert!(e.starts_with("DIR/m.embex: invalid blob"), "{e}");
}

/// The unmodified fixture must load, or the other tests prove nothing.
#[test]
fn good_file_loads() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("phi.csv");
    let c = case("xgb_binary_missing");
    run(&ExplainTreesArgs {
        model: c.join("model.json"),
        format: None,
        data: c.join("data.csv"),
        background: None,
        algorithm: Algorithm::Fast,
        interactions: false,
        out: out.clone(),
        chunk_rows: None,
        threads: None,
    })
    .unwrap();
    assert!(out.exists());
}

#[test]
fn feature_count_differs_from_csv() {
    let c = case("xgb_binary_missing");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("phi.csv");
    let data = case("xgb_multiclass").join("data.csv");
    let err = run(&ExplainTreesArgs {
        model: c.join("model.json"),
        format: None,
        data: data.clone(),
        background: None,
        algorithm: Algorithm::Fast,
        interactions: false,
        out: out.clone(),
        chunk_rows: None,
        threads: None,
    })
    .unwrap_err()
    .to_string();
    assert!(err.starts_with(&data.display().to_string()), "{err}");
    assert!(err.contains("30") && err.contains("model.json"), "{err}");
    assert!(!out.exists());
}

#[test]
fn node_index_out_of_range() {
    let mut m = xgb_model("xgb_binary_missing");
    tree0(&mut m)["left_children"][1] = json!(999);
    let e = xgb_fails(&m);
    assert_eq!(e, "DIR/m.json: tree 0 node 1: left child 999 out of range 0..13");
    let e = lgb_fails(&lgb_text().replacen("right_child=2 3 -4", "right_child=2 3 -40", 1));
    assert_eq!(e, "DIR/m.txt: tree 0 node 2: right child 46 out of range 0..15");
}

#[test]
fn cycles() {
    let mut m = xgb_model("xgb_binary_missing");
    tree0(&mut m)["left_children"][2] = json!(0);
    assert_eq!(xgb_fails(&m), "DIR/m.json: tree 0 node 0: reached twice (a cycle or a shared child)");
    let e = lgb_fails(&lgb_text().replacen("left_child=1 4 6", "left_child=1 4 0", 1));
    assert_eq!(e, "DIR/m.txt: tree 0 node 0: reached twice (a cycle or a shared child)");
}

#[test]
fn negative_or_huge_feature_index() {
    let mut m = xgb_model("xgb_binary_missing");
    tree0(&mut m)["split_indices"][0] = json!(-3);
    assert_eq!(xgb_fails(&m), "DIR/m.json: tree 0 node 0: feature index -3 out of range 0..30");
    let mut m = xgb_model("xgb_binary_missing");
    tree0(&mut m)["split_indices"][0] = json!(1_000_000_000_000i64);
    assert_eq!(xgb_fails(&m), "DIR/m.json: tree 0 node 0: feature index 1000000000000 out of range 0..30");
    let e = lgb_fails(&lgb_text().replacen("split_feature=22 27", "split_feature=22 -27", 1));
    assert_eq!(e, "DIR/m.txt: tree 0 node 1: feature index -27 out of range 0..30");
}

#[test]
fn absurd_depth() {
    // A chain of 40 splits: node i has children 2i+1 (split or the last leaf) and 2i+2 (leaf).
    let splits = 40usize;
    let n = 2 * splits + 1;
    let mut left = vec![-1i64; n];
    let mut right = vec![-1i64; n];
    let mut node = 0usize;
    for _ in 0..splits {
        left[node] = node as i64 + 1;
        right[node] = node as i64 + 2;
        node += 2;
    }
    let mut m = xgb_model("xgb_binary_missing");
    *tree0(&mut m) = json!({
        "left_children": left, "right_children": right,
        "split_indices": vec![0; n], "split_conditions": vec![0.5; n], "default_left": vec![0; n],
        "sum_hessian": vec![1.0; n], "split_type": vec![0; n], "categories": [], "categories_nodes": [],
        "categories_segments": [], "categories_sizes": [], "id": 0,
        "tree_param": {"num_feature": "30", "num_nodes": n.to_string(), "size_leaf_vector": "1"}
    });
    assert_eq!(xgb_fails(&m), "DIR/m.json: tree 0 node 64: depth exceeds the limit of 32");
}

#[test]
fn nan_or_infinite_threshold() {
    let e = lgb_fails(&lgb_text().replacen("threshold=113.14999771118165", "threshold=nan", 1));
    assert_eq!(e, "DIR/m.txt: tree 0 node 0: threshold NaN is NaN or infinite");
    let mut m = xgb_model("xgb_binary_missing");
    tree0(&mut m)["split_conditions"][0] = json!(1e39);
    assert_eq!(
        xgb_fails(&m),
        "DIR/m.json: tree 0 node 0: threshold 1000000000000000000000000000000000000000 is NaN or infinite"
    );
}

#[test]
fn bad_leaf_value_and_cover() {
    let mut m = xgb_model("xgb_binary_missing");
    tree0(&mut m)["split_conditions"][12] = json!(1e39);
    assert_eq!(
        xgb_fails(&m),
        "DIR/m.json: tree 0 node 12: leaf value 1000000000000000000000000000000000000000 is not a finite f32"
    );
    let mut m = xgb_model("xgb_binary_missing");
    tree0(&mut m)["sum_hessian"][3] = json!(-1.0);
    assert_eq!(xgb_fails(&m), "DIR/m.json: tree 0 node 3: cover -1 is negative or not finite");
}

fn cb_model() -> Value {
    serde_json::from_slice(&std::fs::read(case("cb_regression").join("model.json")).unwrap()).unwrap()
}

fn cb_fails(m: &Value) -> String {
    fails("m.json", &serde_json::to_vec(m).unwrap(), &case("cb_regression").join("data.csv"))
}

#[test]
fn catboost_bad_files() {
    // As CatBoost writes it, cut in half: still detected as CatBoost (its first key), then invalid.
    let json = std::fs::read(case("cb_regression").join("model.json")).unwrap();
    let e = fails("m.json", &json[..json.len() / 2], &case("cb_regression").join("data.csv"));
    assert!(e.starts_with("DIR/m.json: invalid JSON"), "{e}");

    let mut m = cb_model();
    m["oblivious_trees"][0]["leaf_values"].as_array_mut().unwrap().pop();
    assert_eq!(
        cb_fails(&m),
        "DIR/m.json: tree 0: leaf_values has 63 entries, expected 64 (2^6 leaves x 1 outputs)"
    );
    let mut m = cb_model();
    m["oblivious_trees"][1]["leaf_weights"].as_array_mut().unwrap().push(json!(1));
    assert_eq!(cb_fails(&m), "DIR/m.json: tree 1: leaf_weights has 65 entries, expected 64");

    let mut m = cb_model();
    m["oblivious_trees"][0]["splits"][2]["float_feature_index"] = json!(17);
    assert_eq!(cb_fails(&m), "DIR/m.json: tree 0 split 2: float_feature_index 17 is not a float feature");

    // 33 splits: rejected before anything is sized by 2^33.
    let mut m = cb_model();
    let split = m["oblivious_trees"][0]["splits"][0].clone();
    m["oblivious_trees"][0]["splits"] = json!(vec![split; 33]);
    assert_eq!(cb_fails(&m), "DIR/m.json: tree 0: depth 33 exceeds the limit of 32");

    let mut m = cb_model();
    m["oblivious_trees"][0]["splits"][0]["border"] = json!(1e39);
    assert_eq!(
        cb_fails(&m),
        "DIR/m.json: tree 0 split 0: border 1000000000000000000000000000000000000000 is not a finite f32"
    );
}

#[test]
fn catboost_unsupported_models() {
    // Categorical features, as CatBoost lists them (and their splits).
    let mut m = cb_model();
    m["features_info"]["categorical_features"] =
        json!([{"feature_id": "c", "feature_index": 0, "flat_feature_index": 6}]);
    assert_eq!(cb_fails(&m), "DIR/m.json: 1 categorical feature(s): only float features are supported");
    let mut m = cb_model();
    m["oblivious_trees"][0]["splits"][1] =
        json!({"cat_feature_index": 0, "value": 7, "split_type": "OneHotFeature"});
    assert_eq!(cb_fails(&m), "DIR/m.json: tree 0 split 1: split type OneHotFeature is not supported");
    let mut m = cb_model();
    m["features_info"]["text_features"] = json!([{"feature_id": "t", "feature_index": 0}]);
    assert_eq!(cb_fails(&m), "DIR/m.json: 1 text feature(s): only float features are supported");

    // Depthwise / Lossguide models keep their trees under "trees".
    let mut m = cb_model();
    let trees = m.as_object_mut().unwrap().remove("oblivious_trees").unwrap();
    m["trees"] = trees;
    m["model_info"]["params"]["tree_learner_options"]["grow_policy"] = json!("Depthwise");
    assert_eq!(
        cb_fails(&m),
        "DIR/m.json: non-symmetric trees (grow_policy Depthwise) are not supported; only SymmetricTree"
    );

    let mut m = cb_model();
    m["model_info"]["params"]["loss_function"]["type"] = json!("YetiRank");
    assert_eq!(cb_fails(&m), "DIR/m.json: loss function 'YetiRank' is not supported");
    let mut m = cb_model();
    m["features_info"]["float_features"][3]["nan_value_treatment"] = json!("AsMaybe");
    assert_eq!(
        cb_fails(&m),
        "DIR/m.json: float feature 3: nan_value_treatment 'AsMaybe' is not AsIs, AsFalse or AsTrue"
    );
}

fn ubj() -> Vec<u8> {
    std::fs::read(case("xgb_ubj_binary_missing").join("model.ubj")).unwrap()
}

fn ubj_fails(bytes: &[u8]) -> String {
    fails("m.ubj", bytes, &case("xgb_ubj_binary_missing").join("data.csv"))
}

/// Offset of the payload after the first `marker` in `bytes`.
fn after(bytes: &[u8], marker: &[u8]) -> usize {
    bytes.windows(marker.len()).position(|w| w == marker).expect("marker in the fixture") + marker.len()
}

#[test]
fn ubjson_truncated_or_damaged() {
    let good = ubj();
    let e = ubj_fails(&good[..good.len() / 2]);
    assert!(e.starts_with("DIR/m.ubj: invalid UBJSON at byte ") && e.contains("file ends"), "{e}");
    // A float32 array whose int64 count is larger than the file.
    let mut m = good.clone();
    let at = after(&m, b"[$d#L");
    m[at..at + 8].copy_from_slice(&(1u64 << 40).to_be_bytes());
    let e = ubj_fails(&m);
    assert_eq!(
        e,
        format!(
            "DIR/m.ubj: invalid UBJSON at byte {}: 1099511627776 elements of 4 bytes do not fit in the {} bytes left",
            at - 1,
            good.len() - (at + 8)
        )
    );
    // A type marker UBJSON does not have, where the first typed array's element type stands.
    let mut m = good.clone();
    let at = after(&m, b"[$");
    m[at] = b'q';
    assert_eq!(
        ubj_fails(&m),
        format!("DIR/m.ubj: invalid UBJSON at byte {at}: typed containers of 'q' are not supported")
    );
    // ... and where a value's marker stands (the value of the first key).
    let mut m = good.clone();
    let at = after(&m, b"{L\x00\x00\x00\x00\x00\x00\x00\x07learner");
    m[at] = b'\x01';
    assert_eq!(ubj_fails(&m), format!("DIR/m.ubj: invalid UBJSON at byte {at}: unknown type marker 0x01"));
    // Well-formed UBJSON whose float32 threshold is NaN: the tree check names it.
    let mut m = good;
    let at = after(&m, b"split_conditions[$d#L") + 8;
    m[at..at + 4].copy_from_slice(&f32::NAN.to_be_bytes());
    assert_eq!(ubj_fails(&m), "DIR/m.ubj: tree 0 node 0: threshold NaN is NaN or infinite");
}

#[test]
fn ubjson_that_is_not_an_xgboost_model() {
    // {"model": "x"} and {"learner": [1]} as UBJSON.
    assert_eq!(ubj_fails(b"{i\x05modelSi\x01x}"), "DIR/m.ubj: XGBoost model: missing key 'learner'");
    assert_eq!(
        ubj_fails(b"{i\x07learner[#i\x01i\x01}"),
        "DIR/m.ubj: learner: missing key 'learner_model_param'"
    );
}

fn hgb_model() -> Value {
    serde_json::from_slice(&std::fs::read(case("sk_hgb_binary_missing").join("model.json")).unwrap()).unwrap()
}

fn hgb_fails(m: &Value) -> String {
    fails("m.json", &serde_json::to_vec(m).unwrap(), &case("sk_hgb_binary_missing").join("data.csv"))
}

/// scikit-learn HistGradientBoosting exports (schema version 2): truncated, node arrays of
/// the wrong length, children out of range, categorical splits, version keys.
#[test]
fn sklearn_hist_gradient_boosting() {
    let json = std::fs::read(case("sk_hgb_binary_missing").join("model.json")).unwrap();
    let e = fails("m.json", &json[..json.len() / 3], &case("sk_hgb_binary_missing").join("data.csv"));
    assert!(e.starts_with("DIR/m.json: invalid JSON"), "{e}");
    let n = hgb_model()["trees"][0]["children_left"].as_array().unwrap().len();

    let mut m = hgb_model();
    m["trees"][0]["threshold"].as_array_mut().unwrap().pop();
    assert_eq!(
        hgb_fails(&m),
        format!("DIR/m.json: tree 0: 'threshold' has {} entries, children_left has {n}", n - 1)
    );
    let mut m = hgb_model();
    m["trees"][0]["is_categorical"].as_array_mut().unwrap().push(json!(0));
    assert_eq!(
        hgb_fails(&m),
        format!("DIR/m.json: tree 0: 'is_categorical' has {} entries, children_left has {n}", n + 1)
    );

    let mut m = hgb_model();
    m["trees"][0]["children_right"][0] = json!(n);
    assert_eq!(hgb_fails(&m), format!("DIR/m.json: tree 0 node 0: right child {n} out of range 0..{n}"));
    let mut m = hgb_model();
    m["trees"][0]["children_left"][1] = json!(0);
    assert_eq!(hgb_fails(&m), "DIR/m.json: tree 0 node 0: reached twice (a cycle or a shared child)");

    let mut m = hgb_model();
    m["trees"][0]["is_categorical"][0] = json!(1);
    let feature = m["trees"][0]["feature"][0].clone();
    assert_eq!(
        hgb_fails(&m),
        format!(
            "DIR/m.json: tree 0 node 0: categorical split on feature {feature}: HistGradientBoosting categorical features are not supported (encode the feature as numbers, or leave it out of categorical_features)"
        )
    );

    let mut m = hgb_model();
    m.as_object_mut().unwrap().remove("input");
    assert_eq!(hgb_fails(&m), "DIR/m.json: version 2 needs 'input' (float32 or float64)");
    let mut m = hgb_model();
    m["input"] = json!("float16");
    assert_eq!(hgb_fails(&m), "DIR/m.json: input 'float16' is not float32 or float64");
    let mut m = hgb_model();
    m["version"] = json!(1);
    assert_eq!(hgb_fails(&m), "DIR/m.json: 'input' is a version 2 key, the file says version 1");
    let mut m = hgb_model();
    m["version"] = json!(3);
    assert_eq!(
        hgb_fails(&m),
        "DIR/m.json: format 'embex-sklearn-trees' version 3: expected embex-sklearn-trees 1 or 2"
    );
    let mut m = hgb_model();
    m["link"] = json!("probit");
    assert_eq!(hgb_fails(&m), "DIR/m.json: link 'probit' is not identity, logistic, softmax or exp");
    // A version 1 file cannot carry version 2's per-node key.
    let mut m: Value =
        serde_json::from_slice(&std::fs::read(case("sk_gbc_binary").join("model.json")).unwrap()).unwrap();
    let nodes = m["trees"][0]["children_left"].as_array().unwrap().len();
    m["trees"][0]["is_categorical"] = json!(vec![0; nodes]);
    let e = fails("m.json", &serde_json::to_vec(&m).unwrap(), &case("sk_gbc_binary").join("data.csv"));
    assert_eq!(e, "DIR/m.json: tree 0: 'is_categorical' is a version 2 key");
}
