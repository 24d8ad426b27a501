//! The fixture commands at every CPU level this machine has (`EMBEX_LEVEL`): every output file
//! byte for byte the baseline level's; a level the CPU lacks, or no level at all, is a one-line
//! error and no output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures")
}

fn embex(level: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_embex"))
        .env("EMBEX_LEVEL", level)
        .args(args)
        .output()
        .expect("run embex")
}

/// The header and first `rows` rows of a CSV, as a file in `dir` (the levels' kernels run on
/// every row alike: a few rows of each fixture walk every path, in a fraction of the time).
fn head(path: &Path, rows: usize, dir: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let name = path.strip_prefix(fixtures()).unwrap().to_str().unwrap().replace('/', "_");
    let out = dir.join(name);
    let lines: Vec<&str> = text.lines().take(rows + 1).collect();
    std::fs::write(&out, lines.join("\n") + "\n").unwrap();
    out.to_str().unwrap().to_owned()
}

/// One command of the list: its arguments, `OUT` standing for the output file.
struct Case {
    name: String,
    args: Vec<String>,
}

fn mlp_cases(dir: &Path) -> Vec<Case> {
    let mut cases = Vec::new();
    let models = [
        ("mlp/cartpole_ppo", "model.safetensors"),
        ("mlp/lunarlander_dqn_trained", "model.safetensors"),
        ("mlp/random_relu_deep", "model.safetensors"),
        ("mlp/random_sigmoid", "model.safetensors"),
        ("mlp/random_tanh_f16", "model.safetensors"),
        ("sb3/sac_pendulum", "model.zip"),
    ];
    // Every network has at most 12 inputs: exact Shapley values too.
    for (case, model) in models {
        let d = fixtures().join(case);
        for method in ["deepshap", "ig", "grad", "exact"] {
            cases.push(Case {
                name: format!("{case} {method}"),
                args: [
                    "explain-mlp",
                    "--model",
                    d.join(model).to_str().unwrap(),
                    "--background",
                    &head(&d.join("background.csv"), 40, dir),
                    "--data",
                    &head(&d.join("inputs.csv"), 6, dir),
                    "--method",
                    method,
                    "--out",
                    "OUT",
                ]
                .map(String::from)
                .to_vec(),
            });
        }
    }
    cases
}

fn tree_cases(dir: &Path) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut dirs: Vec<PathBuf> =
        std::fs::read_dir(fixtures().join("trees")).unwrap().map(|e| e.unwrap().path()).collect();
    dirs.sort();
    for d in dirs {
        let Some(model) = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.starts_with("model."))
            .min()
        else {
            continue;
        };
        if !d.join("data.csv").exists() {
            continue;
        }
        let name = d.file_name().unwrap().to_str().unwrap().to_owned();
        cases.push(Case {
            name: format!("trees/{name}"),
            args: [
                "explain-trees",
                "--model",
                d.join(&model).to_str().unwrap(),
                "--data",
                &head(&d.join("data.csv"), 80, dir),
                "--out",
                "OUT",
            ]
            .map(String::from)
            .to_vec(),
        });
    }
    cases
}

/// Runs `case` at `level`, returns the output file's bytes.
fn run(case: &Case, level: &str, dir: &Path) -> Vec<u8> {
    let out = dir.join(format!("{level}.csv"));
    let args: Vec<&str> =
        case.args.iter().map(|a| if a == "OUT" { out.to_str().unwrap() } else { a.as_str() }).collect();
    let o = embex(level, &args);
    assert!(o.status.success(), "{} at {level}: {}", case.name, String::from_utf8_lossy(&o.stderr));
    std::fs::read(&out).unwrap()
}

#[test]
fn every_level_writes_the_baseline_bytes() {
    let levels = embex_levels::available();
    assert_eq!(levels.first(), Some(&embex_levels::Level::Baseline));
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<Case> = mlp_cases(dir.path()).into_iter().chain(tree_cases(dir.path())).collect();
    assert!(cases.len() >= 60, "{} fixture commands", cases.len());
    let mut compared = 0;
    for case in &cases {
        let want = run(case, "baseline", dir.path());
        assert!(want.len() > 100, "{}: {} bytes", case.name, want.len());
        for level in levels.iter().skip(1) {
            let got = run(case, level.name(), dir.path());
            assert!(got == want, "{} at {level}: the output differs from the baseline level's", case.name);
            compared += 1;
        }
    }
    println!("{} commands, levels {levels:?}, {compared} outputs compared", cases.len());
}

#[test]
fn a_bad_or_missing_level_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let case = &tree_cases(dir.path())[0];
    let out = dir.path().join("never.csv");
    let args: Vec<&str> =
        case.args.iter().map(|a| if a == "OUT" { out.to_str().unwrap() } else { a.as_str() }).collect();
    let mut bad = vec![("avx9000", "not a CPU level (baseline, v3 or v4)".to_owned())];
    for level in embex_levels::Level::ALL {
        if let Some(missing) = level.missing() {
            bad.push((level.name(), format!("this CPU lacks {missing}")));
        }
    }
    for (level, why) in bad {
        let o = embex(level, &args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{level}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.starts_with("error: EMBEX_LEVEL=") && stderr.contains(&why), "{stderr}");
        assert!(!out.exists(), "{level}: an output file was written");
    }
}
