//! The generated seeds of the fuzz corpora (`fuzz/seeds/<target>/`): record frames, frame
//! streams and converted tree blobs. They are valid inputs, checked here; regenerate them with
//! `EMBEX_WRITE_FUZZ_SEEDS=1 cargo test -p embex-tests --test fuzz_seeds`.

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
