//! `embex explain-mlp` on bad input: one line naming the file and the problem, a non-zero exit,
//! no panic, and no output file.

use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;

struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new() -> Case {
        let c = Case { dir: tempfile::tempdir().unwrap() };
        c.write_model(
            &[
                ("0.weight", Dtype::F32, vec![3, 2]),
                ("0.bias", Dtype::F32, vec![3]),
                ("2.weight", Dtype::F32, vec![1, 3]),
                ("2.bias", Dtype::F32, vec![1]),
            ],
            Some("relu"),
        );
        c.write("bg.csv", "a,b\n0,0\n1,1\n");
        c.write("x.csv", "a,b\n0.5,-0.5\n2,1\n");
        c
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn write(&self, name: &str, text: &str) {
        std::fs::write(self.path(name), text).unwrap();
    }

    fn write_model(&self, tensors: &[(&str, Dtype, Vec<usize>)], activation: Option<&str>) {
        let data: Vec<Vec<u8>> = tensors
            .iter()
            .map(|(_, dtype, shape)| {
                let n: usize = shape.iter().product();
                let size = dtype.bitsize() / 8;
                (0..n * size).map(|i| if i % size == size - 1 { 0x3e } else { 0 }).collect()
            })
            .collect();
        let views: Vec<(String, TensorView<'_>)> = tensors
            .iter()
            .zip(&data)
            .map(|((name, dtype, shape), d)| {
                (name.to_string(), TensorView::new(*dtype, shape.clone(), d).unwrap())
            })
            .collect();
        let meta: Option<HashMap<String, String>> =
            activation.map(|a| HashMap::from([("activation".to_string(), a.to_string())]));
        let bytes = safetensors::serialize(views, meta).unwrap();
        std::fs::write(self.path("m.safetensors"), bytes).unwrap();
    }

    /// Runs explain-mlp; returns (success, stderr).
    fn run(&self, extra: &[&str]) -> (bool, String) {
        let out = self.path("phi.csv");
        let mut args: Vec<String> = vec![
            "explain-mlp".into(),
            "--model".into(),
            self.path("m.safetensors").display().to_string(),
            "--background".into(),
            self.path("bg.csv").display().to_string(),
            "--data".into(),
            self.path("x.csv").display().to_string(),
            "--out".into(),
            out.display().to_string(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let o = Command::new(env!("CARGO_BIN_EXE_embex")).args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(!stderr.contains("panicked"), "panic: {stderr}");
        if !o.status.success() {
            assert!(!out.exists(), "partial output left behind");
            assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
        }
        (o.status.success(), stderr)
    }

    fn fails_with(&self, file: &str, needle: &str, extra: &[&str]) {
        let (ok, err) = self.run(extra);
        assert!(!ok, "expected failure ({needle})");
        assert!(err.contains(&self.path(file).display().to_string()), "names {file}: {err}");
        assert!(err.contains(needle), "says '{needle}': {err}");
    }
}

#[test]
fn good_input_writes_the_contract_header() {
    let c = Case::new();
    for method in ["deepshap", "ig", "grad", "gradxinput", "exact"] {
        let (ok, err) = c.run(&["--method", method]);
        assert!(ok, "{method}: {err}");
        let text = std::fs::read_to_string(c.path("phi.csv")).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("row,output,base_value,prediction,a,b"));
        assert_eq!(lines.count(), 2, "{method}: two rows x one output");
        std::fs::remove_file(c.path("phi.csv")).unwrap();
    }
}

#[test]
fn nan_and_inf_inputs_are_rejected() {
    let c = Case::new();
    c.write("x.csv", "a,b\n0.5,nan\n");
    c.fails_with("x.csv", "line 2, column 'b': value is missing or NaN", &[]);
    c.write("x.csv", "a,b\n0.5,\n");
    c.fails_with("x.csv", "missing or NaN", &[]);
    c.write("x.csv", "a,b\ninf,1\n");
    c.fails_with("x.csv", "infinite", &[]);
    c.write("bg.csv", "a,b\n1,NaN\n");
    c.fails_with("bg.csv", "missing or NaN", &[]);
}

#[test]
fn csv_width_must_match_the_model() {
    let c = Case::new();
    c.write("x.csv", "a,b,c\n1,2,3\n");
    c.fails_with("x.csv", "3 columns, but the model", &[]);
    c.write("x.csv", "a,b\n1,2,3\n");
    c.fails_with("x.csv", "line 2: 3 values, the header has 2 columns", &[]);
    c.write("x.csv", "a,b\n1,x\n");
    c.fails_with("x.csv", "'x' is not a number", &[]);
}

#[test]
fn empty_background_is_rejected() {
    let c = Case::new();
    c.write("bg.csv", "a,b\n");
    c.fails_with("bg.csv", "no rows", &[]);
    c.write("bg.csv", "");
    c.fails_with("bg.csv", "empty file", &[]);
}

#[test]
fn unknown_and_missing_tensors_are_rejected() {
    let c = Case::new();
    c.write_model(
        &[
            ("0.weight", Dtype::F32, vec![1, 2]),
            ("0.bias", Dtype::F32, vec![1]),
            ("extra", Dtype::F32, vec![1]),
        ],
        Some("relu"),
    );
    c.fails_with("m.safetensors", "unknown tensor 'extra'", &[]);
    c.write_model(
        &[
            ("0.weight", Dtype::F32, vec![3, 2]),
            ("0.bias", Dtype::F32, vec![3]),
            ("2.weight", Dtype::F32, vec![1, 3]),
        ],
        Some("relu"),
    );
    c.fails_with("m.safetensors", "missing tensor 2.bias", &[]);
    c.write_model(
        &[
            ("mlp_extractor.policy_net.0.weight", Dtype::F32, vec![3, 2]),
            ("mlp_extractor.policy_net.0.bias", Dtype::F32, vec![3]),
        ],
        None,
    );
    c.fails_with("m.safetensors", "missing tensor action_net.weight", &[]);
}

#[test]
fn inconsistent_shapes_are_rejected() {
    let c = Case::new();
    c.write_model(
        &[
            ("0.weight", Dtype::F32, vec![3, 2]),
            ("0.bias", Dtype::F32, vec![3]),
            ("2.weight", Dtype::F32, vec![1, 4]),
            ("2.bias", Dtype::F32, vec![1]),
        ],
        Some("relu"),
    );
    c.fails_with(
        "m.safetensors",
        "tensor 2.weight takes 4 inputs but the layer before it has 3 outputs",
        &[],
    );
    c.write_model(&[("0.weight", Dtype::F32, vec![3, 2]), ("0.bias", Dtype::F32, vec![2])], Some("relu"));
    c.fails_with("m.safetensors", "tensor 0.bias has shape [2], expected [3]", &[]);
    c.write_model(&[("0.weight", Dtype::F32, vec![6]), ("0.bias", Dtype::F32, vec![3])], Some("relu"));
    c.fails_with("m.safetensors", "expected [outputs, inputs]", &[]);
}

#[test]
fn unsupported_dtype_and_missing_activation_are_rejected() {
    let c = Case::new();
    c.write_model(&[("0.weight", Dtype::I64, vec![1, 2]), ("0.bias", Dtype::F32, vec![1])], Some("relu"));
    c.fails_with("m.safetensors", "dtype I64", &[]);
    c.write_model(
        &[
            ("0.weight", Dtype::F32, vec![3, 2]),
            ("0.bias", Dtype::F32, vec![3]),
            ("2.weight", Dtype::F32, vec![1, 3]),
            ("2.bias", Dtype::F32, vec![1]),
        ],
        None,
    );
    c.fails_with("m.safetensors", "no hidden activation", &[]);
    c.write_model(&[("0.weight", Dtype::F32, vec![1, 2]), ("0.bias", Dtype::F32, vec![1])], Some("mish"));
    c.fails_with("m.safetensors", "metadata activation 'mish' is not one of", &[]);
}

#[test]
fn truncated_and_corrupt_files_are_rejected() {
    let c = Case::new();
    let good = std::fs::read(c.path("m.safetensors")).unwrap();
    for cut in [0, 4, 8, 20, good.len() / 2, good.len() - 1] {
        std::fs::write(c.path("m.safetensors"), &good[..cut]).unwrap();
        c.fails_with("m.safetensors", "not a valid safetensors file", &[]);
    }
    // Offsets past the end: grow the declared data_offsets of the last tensor.
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&good[8..8 + n]).unwrap().to_string();
    let patched = header.replace("\"data_offsets\":[36,40]", "\"data_offsets\":[36,4000]");
    assert_ne!(patched, header, "fixture layout changed: {header}");
    let mut bad = (patched.len() as u64).to_le_bytes().to_vec();
    bad.extend(patched.as_bytes());
    bad.extend(&good[8 + n..]);
    std::fs::write(c.path("m.safetensors"), &bad).unwrap();
    c.fails_with("m.safetensors", "not a valid safetensors file", &[]);
    c.write("m.safetensors", "garbage");
    c.fails_with("m.safetensors", "not a valid safetensors file", &[]);
}

#[test]
fn missing_files_and_bad_arguments_are_reported() {
    let c = Case::new();
    std::fs::remove_file(c.path("bg.csv")).unwrap();
    c.fails_with("bg.csv", "cannot read", &[]);
    let c = Case::new();
    let (ok, err) = c.run(&["--method", "ig", "--steps", "0"]);
    assert!(!ok && err.contains("--steps 0"), "{err}");
}
