//! The `embex` binary's tree commands: exit codes, one-line errors, no partial output, and the
//! bench's last line.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(case: &str, file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/trees").join(case).join(file)
}

fn embex(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_embex")).args(args).output().expect("run embex")
}

#[test]
fn explain_trees_writes_the_contract_header() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("phi.csv");
    let o = embex(&[
        "explain-trees",
        "--model",
        fixture("lgb_multiclass", "model.txt").to_str().unwrap(),
        "--format",
        "lightgbm",
        "--data",
        fixture("lgb_multiclass", "data.csv").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with("row,output,base_value,prediction,alcohol,malic_acid"), "{header}");
    assert_eq!(text.lines().count(), 1 + 12 * 3);
}

/// A CatBoost model, told (`--format catboost`) and detected: the same output; as another
/// format it is a one-line error.
#[test]
fn explain_trees_catboost() {
    let dir = tempfile::tempdir().unwrap();
    let model = fixture("cb_multiclass", "model.json");
    let data = fixture("cb_multiclass", "data.csv");
    let run = |format: Option<&str>, out: &Path| {
        let mut args = vec!["explain-trees", "--model", model.to_str().unwrap()];
        if let Some(f) = format {
            args.extend(["--format", f]);
        }
        args.extend(["--data", data.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        embex(&args)
    };
    let (told, detected) = (dir.path().join("told.csv"), dir.path().join("detected.csv"));
    let o = run(Some("catboost"), &told);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(run(None, &detected).status.success());
    let text = std::fs::read_to_string(&told).unwrap();
    assert_eq!(text, std::fs::read_to_string(&detected).unwrap());
    assert!(text.starts_with("row,output,base_value,prediction,alcohol,malic_acid"), "{text}");
    assert_eq!(text.lines().count(), 1 + 30 * 3);
    let o = run(Some("xgboost"), &dir.path().join("x.csv"));
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn bad_model_exits_non_zero_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.json");
    let good = std::fs::read(fixture("xgb_binary_missing", "model.json")).unwrap();
    std::fs::write(&model, &good[..good.len() / 3]).unwrap();
    let out = dir.path().join("phi.csv");
    let o = embex(&[
        "explain-trees",
        "--model",
        model.to_str().unwrap(),
        "--data",
        fixture("xgb_binary_missing", "data.csv").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with(&format!("error: {}: invalid JSON", model.display())), "{err}");
    assert!(!out.exists());
    // A truncated UBJSON model, whatever its name.
    let good = std::fs::read(fixture("xgb_ubj_binary_missing", "model.ubj")).unwrap();
    std::fs::write(&model, &good[..good.len() / 3]).unwrap();
    let o = embex(&[
        "explain-trees",
        "--model",
        model.to_str().unwrap(),
        "--data",
        fixture("xgb_ubj_binary_missing", "data.csv").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with(&format!("error: {}: invalid UBJSON at byte ", model.display())), "{err}");
    assert!(!out.exists());
}

#[test]
fn bench_prints_us_per_row_last() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("phi.csv");
    let o = embex(&[
        "bench",
        "explain-trees",
        "--model",
        fixture("xgb_categorical", "model.json").to_str().unwrap(),
        "--data",
        fixture("xgb_categorical", "data.csv").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--threads",
        "2",
        "--seconds",
        "0.05",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last = stdout.lines().last().unwrap();
    let v: f64 = last.strip_prefix("us_per_row=").unwrap().parse().unwrap();
    assert!(v > 0.0);
    assert!(out.exists());
}

#[test]
fn predict_and_convert() {
    let dir = tempfile::tempdir().unwrap();
    let pred = dir.path().join("pred.csv");
    let model = fixture("xgb_binary_missing", "model.json");
    let data = fixture("xgb_binary_missing", "data.csv");
    let m = model.to_str().unwrap();
    let o =
        embex(&["predict", "--model", m, "--data", data.to_str().unwrap(), "--out", pred.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&pred).unwrap().starts_with("row,output,margin,probability\n"));
    let blob = dir.path().join("m.embex");
    let o = embex(&["convert", "--model", m, "--blob", blob.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&blob).unwrap().starts_with(b"EMBXTREE\x02\x00"));
    let o = embex(&["convert", "--model", m]);
    assert_eq!(o.status.code(), Some(1));
    // A UBJSON model converts like its JSON form.
    let ubj = fixture("xgb_ubj_multiclass", "model.ubj");
    let (blob, rust) = (dir.path().join("u.embex"), dir.path().join("u.rs"));
    let o = embex(&[
        "convert",
        "--model",
        ubj.to_str().unwrap(),
        "--blob",
        blob.to_str().unwrap(),
        "--rust",
        rust.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&blob).unwrap().starts_with(b"EMBXTREE\x02\x00"));
    assert!(std::fs::read_to_string(&rust).unwrap().contains("xgboost 3.2.0 multi:softprob"));
}

/// `--threads` spreads rows over workers without changing a byte of the output; 0 is a
/// one-line usage error with no output written.
#[test]
fn threads_do_not_change_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let model = fixture("xgb_binary_missing", "model.json");
    let data = fixture("xgb_binary_missing", "data.csv");
    let mlp = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/mlp/lunarlander_dqn");
    let mlp_args = |s: &'static str| mlp.join(s).to_str().unwrap().to_string();
    let commands: [(&str, Vec<String>); 3] = [
        (
            "explain-trees",
            vec![
                "--model".into(),
                model.to_str().unwrap().into(),
                "--data".into(),
                data.to_str().unwrap().into(),
            ],
        ),
        (
            "predict",
            vec![
                "--model".into(),
                model.to_str().unwrap().into(),
                "--data".into(),
                data.to_str().unwrap().into(),
            ],
        ),
        (
            "explain-mlp",
            vec![
                "--model".into(),
                mlp_args("model.safetensors"),
                "--background".into(),
                mlp_args("background.csv"),
                "--data".into(),
                mlp_args("inputs.csv"),
            ],
        ),
    ];
    for (command, args) in &commands {
        let run = |threads: &str| {
            let out = dir.path().join(format!("{command}-{threads}.csv"));
            let mut all: Vec<&str> = vec![command];
            all.extend(args.iter().map(String::as_str));
            all.extend(["--out", out.to_str().unwrap(), "--chunk-rows", "7", "--threads", threads]);
            (embex(&all), out)
        };
        let (one, one_out) = run("1");
        assert!(one.status.success(), "{command}: {}", String::from_utf8_lossy(&one.stderr));
        let (two, two_out) = run("2");
        assert!(two.status.success(), "{command}: {}", String::from_utf8_lossy(&two.stderr));
        let text = std::fs::read_to_string(&one_out).unwrap();
        assert!(text.lines().count() > 8, "{command}: {text}");
        assert_eq!(text, std::fs::read_to_string(&two_out).unwrap(), "{command}");
        let (zero, zero_out) = run("0");
        assert!(!zero.status.success(), "{command}");
        let err = String::from_utf8_lossy(&zero.stderr);
        assert_eq!(err.lines().count(), 1, "{command}: {err}");
        assert!(err.contains("--threads: at least 1"), "{command}: {err}");
        assert!(!zero_out.exists(), "{command}");
    }
}

/// `--interactions`: the contract's long table, the same values chunk by chunk, on any thread
/// count and as Parquet; with `--background` a one-line error and no file.
#[test]
fn explain_trees_interactions() {
    let dir = tempfile::tempdir().unwrap();
    let (model, data) = (fixture("xgb_multiclass", "model.json"), fixture("xgb_multiclass", "data.csv"));
    let run = |out: &Path, extra: &[&str]| {
        let mut args =
            vec!["explain-trees", "--model", model.to_str().unwrap(), "--data", data.to_str().unwrap()];
        args.extend(["--interactions", "--out", out.to_str().unwrap()]);
        args.extend(extra);
        embex(&args)
    };
    let whole = dir.path().join("whole.csv");
    let o = run(&whole, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&whole).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("row,output,feature,sepal_length,sepal_width,petal_length,petal_width"));
    assert_eq!(text.lines().count(), 1 + 15 * 3 * 4);
    assert!(lines.next().unwrap().starts_with("0,0,sepal_length,"));
    let chunked = dir.path().join("chunked.csv");
    assert!(run(&chunked, &["--chunk-rows", "4", "--threads", "2"]).status.success());
    assert_eq!(std::fs::read_to_string(&chunked).unwrap(), text);
    let pq = dir.path().join("phi.parquet");
    let o = run(&pq, &["--chunk-rows", "4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let reader = parquet::file::reader::SerializedFileReader::new(std::fs::File::open(&pq).unwrap()).unwrap();
    use parquet::file::reader::FileReader;
    let mut from_parquet =
        String::from("row,output,feature,sepal_length,sepal_width,petal_length,petal_width\n");
    for row in reader.get_row_iter(None).unwrap() {
        let row = row.unwrap();
        let cells: Vec<String> = row
            .get_column_iter()
            .map(|(_, f)| match f {
                parquet::record::Field::Long(v) => v.to_string(),
                parquet::record::Field::Str(s) => s.clone(),
                parquet::record::Field::Float(v) => v.to_string(),
                other => panic!("unexpected {other:?}"),
            })
            .collect();
        from_parquet.push_str(&cells.join(","));
        from_parquet.push('\n');
    }
    assert_eq!(from_parquet, text);
    let refused = dir.path().join("refused.csv");
    let o = run(&refused, &["--background", data.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.trim().lines().count() == 1, "{err}");
    assert!(err.contains("--interactions with --background") && err.contains("path-dependent"), "{err}");
    assert!(!refused.exists());
}
