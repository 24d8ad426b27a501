//! `--data` in chunks (`--chunk-rows`): `explain-trees`, `explain-mlp` and `predict` write the
//! bytes the whole-table path writes (CSV and Parquet), print the same warnings with the whole
//! file's counts, number rows in the file, and on an error in a late chunk leave nothing behind.

use embex_host_sim::cmd::explain_mlp::{self, ExplainMlpArgs};
use embex_host_sim::cmd::explain_trees::{self, ExplainTreesArgs};
use embex_io::explain::{MlpMethod, TreeAlgorithm};
use embex_io::stream::Sink;
use embex_io::trees;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures")
}

fn embex(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_embex")).args(args).output().expect("run embex")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Chunk lengths that put boundaries everywhere, mid-file, and none (the default).
const CHUNKS: [Option<usize>; 4] = [Some(1), Some(3), Some(64), None];

/// Runs `args` plus `--chunk-rows n --out out`; returns stderr with the output path replaced by
/// `OUT`, after checking the run succeeded.
fn run_ok(args: &[&str], n: Option<usize>, out: &Path) -> String {
    let n = n.map(|n| n.to_string());
    let mut all = args.to_vec();
    all.extend(["--out", s(out)]);
    if let Some(n) = &n {
        all.extend(["--chunk-rows", n]);
    }
    let o = embex(&all);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{all:?}: {err}");
    err.replace(s(out), "OUT")
}

/// The files in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn trees_args(case: &str, model: &str, background: bool, out: PathBuf) -> ExplainTreesArgs {
    let dir = fixtures().join("trees").join(case);
    ExplainTreesArgs {
        model: dir.join(model),
        format: None,
        data: dir.join("data.csv"),
        background: background.then(|| dir.join("background.csv")),
        algorithm: TreeAlgorithm::Fast,
        interactions: false,
        out,
        chunk_rows: None,
        threads: None,
    }
}

#[test]
fn explain_trees_in_chunks_writes_the_whole_table_bytes() {
    let cases = [
        ("boundary_lgb_timestamps", "model.txt", false), // warnings counted over the whole file
        ("xgb_multiclass", "model.json", false),         // several outputs per row
        ("xgb_interventional", "model.json", true),      // a background
        ("sk_hgb_binary_missing", "model.json", false),  // f64 grid, NaN
        ("lgb_categorical", "model.txt", false),
    ];
    for (case, model, background) in cases {
        let tmp = tempfile::tempdir().unwrap();
        let whole = trees_args(case, model, background, tmp.path().join("whole"));
        let job = explain_trees::load(&whole).unwrap();
        let rows = explain_trees::run_parallel(&job).unwrap();
        // What the whole-table path prints: the data's warnings, then the background's.
        let (data, unresolved) = trees::load_data(&job.model, &whole.data).unwrap();
        let mut warnings: String = unresolved.iter().map(|u| u.message(&data) + "\n").collect();
        if let Some(b) = &whole.background {
            let (table, unresolved) = trees::load_data(&job.model, b).unwrap();
            warnings.extend(unresolved.iter().map(|u| u.message(&table) + "\n"));
        }
        if case == "boundary_lgb_timestamps" {
            assert!(warnings.contains("feature 'timestamp'"), "the case must warn: {warnings}");
        }
        let mut args = vec!["explain-trees", "--model", s(&whole.model), "--data", s(&whole.data)];
        if let Some(b) = &whole.background {
            args.extend(["--background", s(b)]);
        }
        for ext in ["csv", "parquet"] {
            let expected = tmp.path().join(format!("expected.{ext}"));
            Sink::write_all(&expected, &job.data.names, &rows).unwrap();
            let expected = std::fs::read(&expected).unwrap();
            for n in CHUNKS {
                let out = tmp.path().join(format!("phi{n:?}.{ext}"));
                let err = run_ok(&args, n, &out);
                assert!(std::fs::read(&out).unwrap() == expected, "{case}: chunks of {n:?}, .{ext}");
                let (lines, last) = err.rsplit_once("explained ").unwrap();
                assert_eq!(lines, warnings, "{case}: chunks of {n:?}");
                assert!(last.starts_with(&format!("{} rows x", job.data.rows())), "{case}: {last}");
            }
        }
    }
}

#[test]
fn explain_mlp_in_chunks_writes_the_whole_table_bytes() {
    let dir = fixtures().join("mlp").join("cartpole_ppo");
    for method in [MlpMethod::Deepshap, MlpMethod::Exact, MlpMethod::Ig] {
        let tmp = tempfile::tempdir().unwrap();
        let whole = ExplainMlpArgs {
            model: dir.join("model.safetensors"),
            background: dir.join("background.csv"),
            data: dir.join("inputs.csv"),
            method,
            steps: 50,
            activation: None,
            obs_normalization: None,
            baseline: None,
            out: tmp.path().join("whole"),
            chunk_rows: None,
            threads: None,
        };
        let job = explain_mlp::load(&whole).unwrap();
        let mlp = job.model.view().unwrap();
        let mut traces = vec![0.0; job.background.rows() * mlp.trace_len()];
        let refs = job.references(&mlp, &mut traces).unwrap();
        let rows = explain_mlp::run_parallel(&job, &mlp, &refs).unwrap();
        let args = [
            "explain-mlp",
            "--model",
            s(&whole.model),
            "--background",
            s(&whole.background),
            "--data",
            s(&whole.data),
            "--method",
            method.name(),
        ];
        for ext in ["csv", "parquet"] {
            let expected = tmp.path().join(format!("expected.{ext}"));
            Sink::write_all(&expected, &job.data.names, &rows).unwrap();
            let expected = std::fs::read(&expected).unwrap();
            for n in CHUNKS {
                let out = tmp.path().join(format!("phi{n:?}.{ext}"));
                let err = run_ok(&args, n, &out);
                assert!(std::fs::read(&out).unwrap() == expected, "{method}: chunks of {n:?}, .{ext}");
                assert!(err.starts_with(&format!("explained {} rows x 2 outputs", job.data.rows())), "{err}");
            }
        }
    }
}

/// `predict` in chunks gives the lines of the whole table (the margins and link of every row,
/// rows numbered in the file).
#[test]
fn predict_in_chunks_writes_the_whole_table_bytes() {
    for (case, model) in [("boundary_lgb_timestamps", "model.txt"), ("xgb_multiclass", "model.json")] {
        let dir = fixtures().join("trees").join(case);
        let model = trees::load(&dir.join(model), None).unwrap();
        let (data, _) = trees::load_data(&model, &dir.join("data.csv")).unwrap();
        let m = model.view().unwrap();
        let mut expected = String::from("row,output,margin,probability\n");
        let (mut margin, mut prob) = (vec![0.0; m.groups()], vec![0.0; m.groups()]);
        for r in 0..data.rows() {
            m.predict_margin(data.row(r), &mut margin).unwrap();
            prob.copy_from_slice(&margin);
            m.apply_link(&mut prob);
            for j in 0..m.groups() {
                let _ = writeln!(expected, "{r},{j},{},{}", margin[j], prob[j]);
            }
        }
        let tmp = tempfile::tempdir().unwrap();
        for n in CHUNKS {
            let out = tmp.path().join(format!("pred{n:?}.csv"));
            run_ok(&["predict", "--model", s(&model.path), "--data", s(&data.path)], n, &out);
            assert!(std::fs::read_to_string(&out).unwrap() == expected, "{case}: chunks of {n:?}");
        }
    }
    let dir = fixtures().join("mlp").join("cartpole_ppo");
    let model = embex_io::mlp::load(&dir.join("model.safetensors"), None).unwrap();
    let net = model.view().unwrap();
    let data = embex_io::table::Table::read(&dir.join("inputs.csv")).unwrap();
    let mut expected = String::from("row,output,prediction\n");
    let (mut y, mut scratch) = (vec![0.0; net.outputs()], vec![0.0; net.trace_len()]);
    for r in 0..data.rows() {
        net.forward(data.row(r), &mut y, &mut scratch).unwrap();
        for (j, v) in y.iter().enumerate() {
            let _ = writeln!(expected, "{r},{j},{v}");
        }
    }
    let tmp = tempfile::tempdir().unwrap();
    for n in CHUNKS {
        let out = tmp.path().join(format!("pred{n:?}.csv"));
        run_ok(&["predict", "--model", s(&dir.join("model.safetensors")), "--data", s(&data.path)], n, &out);
        assert!(std::fs::read_to_string(&out).unwrap() == expected, "network: chunks of {n:?}");
    }
}

/// `text` with line `line` (1-based, the header is line 1) replaced by `with`.
fn with_line(text: &str, line: usize, with: &str) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    lines[line - 1] = with;
    lines.join("\n") + "\n"
}

/// A defect near the end of the file, read in chunks of 2: the whole-file message (the file's
/// line), a failure exit, no output and no temporary file, for every command and output form.
#[test]
fn an_error_in_a_late_chunk_leaves_no_output() {
    let trees_dir = fixtures().join("trees").join("xgb_binary_missing");
    let mlp_dir = fixtures().join("mlp").join("cartpole_ppo");
    let trees_text = std::fs::read_to_string(trees_dir.join("data.csv")).unwrap();
    let mlp_text = std::fs::read_to_string(mlp_dir.join("inputs.csv")).unwrap();
    let width = trees_text.lines().next().unwrap().split(',').count();
    let row =
        |cell: &str| [cell.to_string()].into_iter().chain((1..width).map(|_| "1".into())).collect::<Vec<_>>();
    // Invalid UTF-8: the bytes of a marker cell replaced by a lone 0xff.
    let utf8 = with_line(&trees_text, 18, &row("MARK").join(",")).into_bytes();
    let at = utf8.windows(4).position(|w| w == b"MARK").unwrap();
    let utf8 = [&utf8[..at], &[0xff][..], &utf8[at + 4..]].concat();
    let trees_bad = [
        ("not a number", with_line(&trees_text, 19, &row("x").join(",")).into_bytes(), "line 19, column"),
        ("ragged", with_line(&trees_text, 20, "1,2").into_bytes(), "line 20: 2 values"),
        ("invalid UTF-8", utf8, "line 18: not valid UTF-8"),
    ];
    let mlp_bad = [
        (
            "NaN",
            with_line(&mlp_text, 16, "0.1,nan,0.2,0.3").into_bytes(),
            "line 16, column 'cart_velocity': value is missing or NaN",
        ),
        (
            "infinite",
            with_line(&mlp_text, 17, "0.1,0.2,inf,0.3").into_bytes(),
            "line 17, column 'pole_angle': value is infinite",
        ),
        ("not a number", with_line(&mlp_text, 15, "0.1,0.2,0.3,y").into_bytes(), "'y' is not a number"),
    ];
    let trees_model = trees_dir.join("model.json");
    let mlp_model = mlp_dir.join("model.safetensors");
    let background = mlp_dir.join("background.csv");
    type Bad<'a> = [(&'a str, Vec<u8>, &'a str)];
    let commands: Vec<(&str, Vec<&str>, &Bad<'_>)> = vec![
        ("explain-trees", vec!["explain-trees", "--model", s(&trees_model)], &trees_bad),
        ("predict trees", vec!["predict", "--model", s(&trees_model)], &trees_bad),
        (
            "explain-mlp",
            vec!["explain-mlp", "--model", s(&mlp_model), "--background", s(&background)],
            &mlp_bad,
        ),
        ("predict network", vec!["predict", "--model", s(&mlp_model)], &mlp_bad[2..]),
    ];
    for (name, args, bad) in commands {
        for (defect, text, fragment) in bad {
            for ext in ["csv", "parquet"] {
                if name.starts_with("predict") && ext == "parquet" {
                    continue;
                }
                let tmp = tempfile::tempdir().unwrap();
                let data = tmp.path().join("x.csv");
                std::fs::write(&data, text).unwrap();
                let out = tmp.path().join(format!("out.{ext}"));
                let mut messages = Vec::new();
                for n in [Some("2"), None] {
                    let mut all = args.clone();
                    all.extend(["--data", s(&data), "--out", s(&out)]);
                    all.extend(n.map(|n| ["--chunk-rows", n]).into_iter().flatten());
                    let o = embex(&all);
                    let err = String::from_utf8_lossy(&o.stderr).into_owned();
                    assert!(!o.status.success(), "{name}, {defect}: accepted");
                    assert_eq!(err.lines().count(), 1, "{name}, {defect}: {err}");
                    assert!(err.contains(s(&data)) && err.contains(fragment), "{name}, {defect}: {err}");
                    assert_eq!(
                        listing(tmp.path()),
                        ["x.csv"],
                        "{name}, {defect}, chunks of {n:?}: output left"
                    );
                    messages.push(err);
                }
                assert_eq!(messages[0], messages[1], "{name}, {defect}: chunked and whole messages differ");
            }
        }
    }
}

/// Row numbers in messages are the file's, in any chunk: a network row whose attribution fails
/// is named by its row in the file. (Checked here through the library: the chunk's first row.)
#[test]
fn chunks_count_rows_from_the_file_start() {
    let dir = fixtures().join("mlp").join("cartpole_ppo");
    let mut reader = embex_io::table::TableReader::open(&dir.join("inputs.csv")).unwrap().chunk_rows(5);
    let mut firsts = Vec::new();
    while let Some(chunk) = reader.next_chunk().unwrap() {
        firsts.push((chunk.first_row, chunk.rows()));
    }
    assert_eq!(firsts, [(0, 5), (5, 5), (10, 5), (15, 1)]);
}

/// `--chunk-rows 0` is a usage error.
#[test]
fn chunk_rows_must_be_positive() {
    let dir = fixtures().join("trees").join("xgb_binary_missing");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("phi.csv");
    let o = embex(&[
        "explain-trees",
        "--model",
        s(&dir.join("model.json")),
        "--data",
        s(&dir.join("data.csv")),
        "--out",
        s(&out),
        "--chunk-rows",
        "0",
    ]);
    assert!(!o.status.success());
    assert!(!out.exists());
}
