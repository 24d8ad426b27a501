//! The seeds of the fuzz corpora (`fuzz/seeds/<target>/`, which tools/fuzz-smoke adds to each
//! target's corpus). The generated ones (record frames, frame streams, converted tree blobs) are
//! valid inputs, checked here; regenerate them with
//! `EMBEX_WRITE_FUZZ_SEEDS=1 cargo test -p embex-tests --test fuzz_seeds`. The `fz-*` files are
//! the inputs of long fuzz runs that reached code the other seeds do not (chosen by
//! `-merge=1`), and `crash-*` minimal inputs that once crashed a target or made it allocate
//! without bound: every seed is replayed through its target's parser here, without a panic or
//! abort.

use embex_core::explain::{Method, Record, frame};
use embex_io::frames::decode_stream;
use embex_io::trees::{self, TreeModel};
use embex_tests::fixtures;
use std::path::{Path, PathBuf};

fn seeds(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds").join(target)
}

fn records() -> Vec<Record> {
    vec![
        Record::new(0, Method::DeepShap, 1, &[0.25, 0.75], 0.5, &[0.1, -0.2, 0.3, 0.05]).unwrap(),
        Record::new(7, Method::ExactShapley, 0, &[1.5], -0.5, &[2.0]).unwrap(),
        Record::new(
            u32::MAX,
            Method::IntegratedGradients,
            7,
            &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            f32::MIN_POSITIVE,
            &[1e-30; 32],
        )
        .unwrap(),
        Record::new(3, Method::Gradient, 0, &[f32::NAN, 1.0], f32::INFINITY, &[f32::NAN, 0.0, -0.0]).unwrap(),
        Record::new(4, Method::GradientXInput, 2, &[0.0, 0.0, 1.0], 0.0, &[0.0; 8]).unwrap(),
    ]
}

fn frame_bytes(seq: u32, r: &Record) -> Vec<u8> {
    let mut buf = [0u8; frame::MAX_FRAME];
    frame::encode(seq, r, &mut buf).unwrap().to_vec()
}

fn expected() -> Vec<(&'static str, String, Vec<u8>)> {
    let mut out = Vec::new();
    let rs = records();
    for (i, r) in rs.iter().enumerate() {
        let f = frame_bytes(i as u32 * 3, r);
        out.push(("frame", format!("record{i}"), f[..f.len() - 1].to_vec()));
    }
    let stream: Vec<u8> = rs.iter().enumerate().flat_map(|(i, r)| frame_bytes(i as u32, r)).collect();
    out.push(("frame_stream", "clean".into(), stream.clone()));
    let mut damaged = stream.clone();
    damaged[20] ^= 0x11;
    damaged.truncate(damaged.len() - 5);
    out.push(("frame_stream", "damaged".into(), damaged));
    for case in ["sk_decision_tree", "lgb_zero_missing", "xgb_categorical"] {
        let dir = fixtures().join("trees").join(case);
        let model = ["model.json", "model.txt"].iter().map(|m| dir.join(m)).find(|p| p.exists()).unwrap();
        let m = trees::load(&model, None).unwrap();
        out.push(("tree_blob", case.to_string(), m.to_blob().unwrap()));
    }
    out
}

#[test]
fn fuzz_seeds_are_current_and_valid() {
    let write = std::env::var_os("EMBEX_WRITE_FUZZ_SEEDS").is_some();
    for (target, name, bytes) in expected() {
        let path = seeds(target).join(&name);
        if write {
            std::fs::create_dir_all(seeds(target)).unwrap();
            std::fs::write(&path, &bytes).unwrap();
        }
        let on_disk = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (regenerate, see the module doc)", path.display()));
        assert_eq!(on_disk, bytes, "{} is stale (regenerate, see the module doc)", path.display());
        match target {
            "frame" => {
                let mut scratch = [0u8; frame::MAX_FRAME];
                frame::decode(&bytes, &mut scratch).unwrap();
            }
            "frame_stream" => assert!(!decode_stream(&bytes).records.is_empty()),
            _ => {
                TreeModel::from_blob(&path, &bytes).unwrap();
            }
        }
    }
}

// What the fuzz targets do after parsing (run the core on an accepted model), shared with them.
#[path = "../../fuzz/src/lib.rs"]
mod exercise;

/// The parser (and, for what it accepts, the core) of fuzz target `target` on `bytes`, as
/// `fuzz/fuzz_targets/<target>.rs` runs it; a panic is a failure of the caller's test.
fn replay(target: &str, bytes: &[u8]) {
    let path = Path::new("seed");
    let trees = |raw: Result<embex_io::trees::RawModel, _>| {
        if let Ok(raw) = raw
            && let Ok(model) = TreeModel::build(path, &raw)
        {
            exercise::exercise_trees(&model.view().unwrap());
        }
    };
    match target {
        "safetensors" => {
            if let Ok(m) = embex_io::mlp::parse(path, bytes, None) {
                exercise::exercise_mlp(&m.view().unwrap());
            }
        }
        "onnx" => {
            if let Ok(m) = embex_io::mlp::onnx::parse_mlp(path, bytes, None) {
                exercise::exercise_mlp(&m.view().unwrap());
            }
        }
        "sb3_zip" => {
            if let Ok(m) = embex_io::mlp::sb3::parse_zip(path, bytes, None) {
                exercise::exercise_mlp(&m.view().unwrap());
            }
            let _ = embex_io::torch::read_state_dict(path, bytes);
        }
        "pickle" => {
            let _ = embex_io::pickle::parse(path, bytes);
        }
        "vec_normalize" => {
            let _ = embex_io::mlp::normalize::parse(path, bytes);
        }
        "csv_table" => {
            if let Ok(t) = embex_io::table::Table::parse(path, bytes) {
                let _ = (t.expect_finite(), t.column_means());
            }
        }
        "attribution_table" => {
            let _ = embex_io::table::Attributions::parse_csv(path, bytes);
            let _ = embex_io::parquet::parse_attributions(path, bytes.to_vec());
        }
        "catboost" => trees(embex_io::trees::catboost::parse(path, bytes)),
        "lightgbm" => trees(embex_io::trees::lightgbm::parse(path, bytes)),
        "sklearn" => trees(embex_io::trees::sklearn::parse(path, bytes)),
        "xgboost" => trees(embex_io::trees::xgboost::parse(path, bytes)),
        "xgboost_ubj" => {
            // As the fuzz target: only what decodes as UBJSON goes on to the model reader.
            let ubjson = embex_io::trees::ubjson::decode(path, bytes).is_ok()
                && embex_io::trees::ubjson::is_ubjson(bytes);
            if ubjson {
                trees(embex_io::trees::xgboost::parse(path, bytes));
            }
        }
        "tree_blob" => {
            if let Ok(m) = TreeModel::from_blob(path, bytes) {
                exercise::exercise_trees(&m.view().unwrap());
            }
        }
        "frame" => {
            let mut scratch = [0u8; frame::MAX_FRAME];
            let _ = frame::decode(bytes, &mut scratch);
        }
        "frame_stream" => {
            let _ = decode_stream(bytes);
        }
        // Targets whose seeds need no replay here (nav_grid: the core's own tests).
        _ => {}
    }
}

/// Every committed seed, including the minimised inputs of crashes the fuzzers found, goes
/// through its target's parser again without a panic.
#[test]
fn committed_fuzz_seeds_replay() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds");
    let mut n = 0;
    for dir in std::fs::read_dir(&root).unwrap() {
        let dir = dir.unwrap().path();
        let target = dir.file_name().unwrap().to_str().unwrap().to_string();
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
        files.sort();
        for f in files {
            let bytes = std::fs::read(&f).unwrap();
            let r = std::panic::catch_unwind(|| replay(&target, &bytes));
            assert!(r.is_ok(), "{} panicked its target's parser", f.display());
            n += 1;
        }
    }
    assert!(n > 0);
}

/// The minimised inputs of what the long fuzz runs found fail with a one-line error naming
/// the problem (before, each aborted on an allocation of gigabytes or terabytes).
#[test]
fn fuzz_findings_are_clean_errors() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds");
    let read = |p: &str| std::fs::read(root.join(p)).unwrap();
    let wide = "attributions per row";
    let p = Path::new("seed");
    let raw = embex_io::trees::xgboost::parse(p, &read("xgboost/crash-wide-model.json")).unwrap();
    let e = TreeModel::build(p, &raw).unwrap_err().to_string();
    assert!(e.contains(wide), "{e}");
    let e = TreeModel::from_blob(p, &read("tree_blob/crash-wide-blob")).unwrap_err().to_string();
    assert!(e.contains(wide), "{e}");
}

/// Parquet attribution tables the parquet crate panics on (found by mutating bytes of one
/// `explain-trees` wrote, not minimised) are one-line errors quoting the panic, or the page
/// reader's own error where the check of every page header before decoding meets the damage
/// first; the table they were made from reads.
#[test]
fn parquet_tables_the_parquet_crate_panics_on_are_clean_errors() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds");
    let read = |p: &str| std::fs::read(root.join(p)).unwrap();
    let p = Path::new("seed");
    for (seed, message) in [
        (
            "crash-negative-column-offset.parquet",
            "the reader failed (column start and length should not be negative)",
        ),
        // Its decoder panicked ("Decoder for dict should have been set"); its pages are read
        // before decoding now, and the damaged header is the error.
        ("crash-missing-dictionary.parquet", "EOF: Invalid page header"),
    ] {
        let bytes = read(&format!("attribution_table/{seed}"));
        let e = embex_io::parquet::parse_attributions(p, bytes).unwrap_err().to_string();
        assert_eq!(e, format!("seed: not a readable Parquet file: {message}"));
    }
    let good = read("attribution_table/lgb_multiclass.parquet");
    let t = embex_io::parquet::parse_attributions(p, good).unwrap();
    assert_eq!((t.rows.len(), t.features.len(), t.outputs()), (36, 13, 3));
}

/// Folding observation normalization into a network builds an `n x n` layer: statistics of
/// more features than the limit are refused before it is allocated (before, 10^5 features in a
/// 1 MB pickle and a one-output network asked for 40 GB).
#[test]
fn wide_normalization_is_a_clean_error() {
    use embex_core::mlp::Activation;
    use embex_io::mlp::{DenseParams, MlpModel, ObsNormalization};
    let n = 100_000;
    let head = DenseParams {
        name: "w".into(),
        inputs: n,
        outputs: 1,
        weights: vec![1.0; n],
        bias: vec![0.0],
        activation: Activation::Identity,
    };
    let model = MlpModel::new(Path::new("m"), "fuzz", vec![head]).unwrap();
    let norm = ObsNormalization { mean: vec![0.0; n], var: vec![1.0; n], epsilon: 1e-8, clip: 10.0 };
    let e = model.with_obs_normalization(&norm, Path::new("vec_normalize.pkl")).unwrap_err().to_string();
    assert!(e.contains("100000 x 100000 layer is limited to 4096"), "{e}");
}
