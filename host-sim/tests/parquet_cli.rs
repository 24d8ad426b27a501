//! `--out *.parquet`: `explain-trees`, `explain-mlp`, `bench` and `decode` write Parquet with
//! the same columns and the same values as their CSV / JSON-lines output (f32 bit for bit), read
//! back with the parquet crate's own reader; a bad output path is a one-line error and no file.

use embex_io::frames::decode_stream;
use parquet::basic::{LogicalType, Repetition, Type as PhysicalType};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures").join(path)
}

fn embex(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_embex")).args(args).output().expect("run embex")
}

fn embex_ok(args: &[&str]) {
    let o = embex(args);
    assert!(o.status.success(), "embex {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// A column's schema: physical type, logical type, nullable.
type ColumnType = (PhysicalType, Option<LogicalType>, bool);

/// A Parquet file as the parquet crate reads it.
struct ParquetTable {
    names: Vec<String>,
    types: Vec<ColumnType>,
    rows: Vec<Vec<Field>>,
}

impl ParquetTable {
    fn read(path: &Path) -> ParquetTable {
        let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
        let schema = reader.metadata().file_metadata().schema_descr();
        let names = schema.columns().iter().map(|c| c.name().to_string()).collect();
        let types = schema
            .columns()
            .iter()
            .map(|c| {
                let nullable = c.self_type().get_basic_info().repetition() == Repetition::OPTIONAL;
                (c.physical_type(), c.logical_type_ref().cloned(), nullable)
            })
            .collect();
        let rows = reader
            .get_row_iter(None)
            .unwrap()
            .map(|r| r.unwrap().into_columns().into_iter().map(|(_, f)| f).collect())
            .collect();
        ParquetTable { names, types, rows }
    }

    fn column(&self, name: &str) -> Vec<&Field> {
        let j = self.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| &r[j]).collect()
    }
}

fn same_f32(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// The Parquet attribution table equals the CSV: names, types, row count, every value (the
/// CSV's text parsed as f32, compared bit for bit).
fn assert_same_attributions(csv_path: &Path, parquet_path: &Path) {
    let mut csv = csv::Reader::from_path(csv_path).unwrap();
    let header: Vec<String> = csv.headers().unwrap().iter().map(str::to_string).collect();
    let records: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    let t = ParquetTable::read(parquet_path);
    assert_eq!(t.names, header);
    assert_eq!(&header[..4], ["row", "output", "base_value", "prediction"]);
    for (j, ty) in t.types.iter().enumerate() {
        let want = if j < 2 { PhysicalType::INT64 } else { PhysicalType::FLOAT };
        assert_eq!(ty, &(want, None, false), "column {}", header[j]);
    }
    assert_eq!(t.rows.len(), records.len());
    for (i, (row, rec)) in t.rows.iter().zip(&records).enumerate() {
        assert_eq!(row.len(), rec.len());
        for (j, (field, text)) in row.iter().zip(rec).enumerate() {
            match field {
                Field::Long(v) => assert_eq!(*v, text.parse::<i64>().unwrap(), "row {i} col {j}"),
                Field::Float(v) => {
                    let want: f32 = text.parse().unwrap();
                    assert!(same_f32(*v, want), "row {i} column {}: {v} vs {text}", header[j]);
                }
                other => panic!("row {i} column {}: {other:?}", header[j]),
            }
        }
    }
}

/// Runs `command` with `args` and `--out` as CSV and as Parquet, and compares the two.
fn check_attributions(command: &[&str], args: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let (csv, pq) = (dir.path().join("phi.csv"), dir.path().join("phi.parquet"));
    for out in [&csv, &pq] {
        let mut a: Vec<&str> = command.to_vec();
        a.extend_from_slice(args);
        a.extend(["--out", out.to_str().unwrap()]);
        embex_ok(&a);
    }
    assert_same_attributions(&csv, &pq);
    let mut left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, ["phi.csv", "phi.parquet"], "no temporary file is left");
}

#[test]
fn explain_trees_parquet_equals_csv() {
    for (case, model) in [
        ("lgb_multiclass", "model.txt"),
        ("xgb17_binary_missing", "model.json"),
        ("sk_rf_iris", "model.json"),
        ("cb_multiclass", "model.json"),
    ] {
        let model = fixture(&format!("trees/{case}/{model}"));
        let data = fixture(&format!("trees/{case}/data.csv"));
        let args = ["--model", model.to_str().unwrap(), "--data", data.to_str().unwrap()];
        check_attributions(&["explain-trees"], &args);
        // Interventional, against the data itself as background.
        check_attributions(&["explain-trees"], &[&args[..], &["--background", args[3]]].concat());
    }
}

#[test]
fn explain_mlp_parquet_equals_csv() {
    let relu = |f: &str| fixture(&format!("mlp/random_relu/{f}")).to_str().unwrap().to_string();
    let (model, bg, x) = (relu("model.safetensors"), relu("background.csv"), relu("inputs.csv"));
    for method in ["deepshap", "ig", "grad", "exact"] {
        let args = ["--model", &model, "--background", &bg, "--data", &x, "--method", method];
        check_attributions(&["explain-mlp"], &args);
    }
    let sb3 = |f: &str| fixture(&format!("sb3/ppo_cartpole/{f}")).to_str().unwrap().to_string();
    let (model, bg, x) = (sb3("model.zip"), sb3("background.csv"), sb3("inputs.csv"));
    check_attributions(&["explain-mlp"], &["--model", &model, "--background", &bg, "--data", &x]);
}

#[test]
fn bench_parquet_equals_csv() {
    let model = fixture("trees/lgb_multiclass/model.txt");
    let data = fixture("trees/lgb_multiclass/data.csv");
    let args = ["--model", model.to_str().unwrap(), "--data", data.to_str().unwrap(), "--seconds", "0.01"];
    check_attributions(&["bench", "explain-trees"], &args);
}

/// A bad output path, or a feature named like another column: one line naming the file, a
/// non-zero exit, and no file (not even a temporary one).
#[test]
fn parquet_errors_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let model = fixture("mlp/random_relu/model.safetensors");
    let bg = fixture("mlp/random_relu/background.csv");
    let inputs = std::fs::read_to_string(fixture("mlp/random_relu/inputs.csv")).unwrap();
    let renamed = dir.path().join("x.csv");
    std::fs::write(&renamed, inputs.replacen("f0,", "prediction,", 1)).unwrap();
    let missing_dir = dir.path().join("no/such/dir/phi.parquet");
    let clash = dir.path().join("phi.parquet");
    for (data, out, says) in [
        (fixture("mlp/random_relu/inputs.csv"), &missing_dir, "cannot write"),
        (renamed.clone(), &clash, "column name 'prediction' appears twice"),
    ] {
        let o = embex(&[
            "explain-mlp",
            "--model",
            model.to_str().unwrap(),
            "--background",
            bg.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        let err = err.trim_end();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(out.to_str().unwrap()) && err.contains(says), "{err}");
        assert!(!out.exists());
    }
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, ["x.csv"]);
    let o = embex(&["decode", fixture("../fuzz/seeds/frame_stream/clean").to_str().unwrap(), "--out"]);
    assert!(!o.status.success());
    let o = embex(&[
        "decode",
        fixture("../fuzz/seeds/frame_stream/clean").to_str().unwrap(),
        "--out",
        missing_dir.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && !missing_dir.exists());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot write"));
}

/// The record columns the Parquet file must hold, in order, with their types.
fn record_schema(outputs: usize, features: usize) -> Vec<(String, ColumnType)> {
    let uint = |bits| Some(LogicalType::integer(bits, false));
    let float = |nullable| (PhysicalType::FLOAT, None, nullable);
    let mut s = vec![
        ("seq".to_string(), (PhysicalType::INT32, uint(32), false)),
        ("step".into(), (PhysicalType::INT32, uint(32), false)),
        ("method".into(), (PhysicalType::BYTE_ARRAY, Some(LogicalType::String), false)),
        ("action".into(), (PhysicalType::INT32, uint(16), false)),
    ];
    s.extend((0..outputs).map(|j| (format!("output_{j}"), float(true))));
    s.push(("base_value".into(), float(false)));
    s.push(("prediction".into(), float(false)));
    s.extend((0..features).map(|j| (format!("phi_{j}"), float(true))));
    for i in 0..embex_core::explain::TOP_K {
        s.push((format!("top_{i}_feature"), (PhysicalType::INT32, uint(8), true)));
        s.push((format!("top_{i}_value"), float(true)));
    }
    s.push(("missing_before".into(), (PhysicalType::INT32, uint(32), false)));
    s.push(("duplicate".into(), (PhysicalType::BOOLEAN, None, false)));
    s
}

fn float(f: &Field) -> Option<f32> {
    match f {
        Field::Float(v) => Some(*v),
        Field::Null => None,
        other => panic!("{other:?}"),
    }
}

/// JSON's number (or null, which is how JSON lines write NaN and infinities) equals the
/// Parquet f32.
fn json_matches(j: &serde_json::Value, v: f32) -> bool {
    match j.as_f64() {
        Some(x) => same_f32(x as f32, v),
        None => j.is_null() && !v.is_finite(),
    }
}

/// Decodes `frames` to JSON lines and to Parquet and checks that the Parquet rows are the JSON
/// lines' records (every value), with `flags` as (missing_before, duplicate) per row.
fn check_decode(frames: &Path, clean: bool, flags: Option<&[(u32, bool)]>) {
    let dir = tempfile::tempdir().unwrap();
    let (jsonl, pq) = (dir.path().join("r.jsonl"), dir.path().join("r.parquet"));
    let mut stderr = Vec::new();
    for out in [&jsonl, &pq] {
        let o = embex(&["decode", frames.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(o.status.success(), clean, "{}", String::from_utf8_lossy(&o.stderr));
        stderr.push(o.stderr);
    }
    assert_eq!(stderr[0], stderr[1], "the same report on standard error");
    let json: Vec<serde_json::Value> =
        std::fs::read_to_string(&jsonl).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let d = decode_stream(&std::fs::read(frames).unwrap());
    let k = d.records.iter().map(|(_, r)| r.outputs.len()).max().unwrap_or(0);
    let f = d.records.iter().map(|(_, r)| r.attributions.len()).max().unwrap_or(0);
    let t = ParquetTable::read(&pq);
    let schema = record_schema(k, f);
    assert_eq!(t.names, schema.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>());
    assert_eq!(t.types, schema.iter().map(|(_, ty)| ty.clone()).collect::<Vec<_>>());
    assert_eq!(t.rows.len(), json.len());
    assert_eq!(t.rows.len(), d.records.len());
    for (i, (j, (seq, r))) in json.iter().zip(&d.records).enumerate() {
        let u = |name: &str| match t.column(name)[i] {
            Field::UInt(v) => u64::from(*v),
            Field::UShort(v) => u64::from(*v),
            other => panic!("{name}: {other:?}"),
        };
        assert_eq!(u("seq"), j["seq"].as_u64().unwrap());
        assert_eq!(u("seq"), u64::from(*seq));
        assert_eq!(u("step"), j["step"].as_u64().unwrap());
        assert_eq!(u("action"), j["action"].as_u64().unwrap());
        assert_eq!(t.column("method")[i], &Field::Str(j["method"].as_str().unwrap().to_string()));
        for (name, key) in [("base_value", "base_value"), ("prediction", "prediction")] {
            let v = float(t.column(name)[i]).unwrap();
            assert!(json_matches(&j[key], v), "record {i} {name}");
        }
        // Bit for bit against the record itself too (JSON's null hides NaN and infinities).
        let bits = |name: &str| float(t.column(name)[i]).map(f32::to_bits);
        assert_eq!(bits("base_value"), Some(r.base_value.to_bits()));
        assert_eq!(bits("prediction"), Some(r.prediction().to_bits()));
        for (c, v) in r.outputs.iter().enumerate() {
            assert_eq!(bits(&format!("output_{c}")), Some(v.to_bits()));
        }
        for (c, v) in r.attributions.iter().enumerate() {
            assert_eq!(bits(&format!("phi_{c}")), Some(v.to_bits()));
        }
        for (c, v) in r.top.iter().enumerate() {
            assert_eq!(bits(&format!("top_{c}_value")), Some(v.value.to_bits()));
        }
        for (prefix, key, width) in [("output_", "outputs", k), ("phi_", "attributions", f)] {
            let list = j[key].as_array().unwrap();
            for c in 0..width {
                let v = float(t.column(&format!("{prefix}{c}"))[i]);
                match list.get(c) {
                    Some(want) => assert!(json_matches(want, v.unwrap()), "record {i} {prefix}{c}"),
                    None => assert_eq!(v, None, "record {i} {prefix}{c} is null beyond the record"),
                }
            }
        }
        let top = j["top"].as_array().unwrap();
        for c in 0..embex_core::explain::TOP_K {
            let feature = t.column(&format!("top_{c}_feature"))[i];
            let value = float(t.column(&format!("top_{c}_value"))[i]);
            match top.get(c) {
                Some(want) => {
                    assert_eq!(feature, &Field::UByte(want["feature"].as_u64().unwrap() as u8));
                    assert!(json_matches(&want["value"], value.unwrap()));
                }
                None => assert_eq!((feature, value), (&Field::Null, None)),
            }
        }
        if let Some(flags) = flags {
            let missing = u64::from(flags[i].0);
            assert_eq!(t.column("missing_before")[i], &Field::UInt(missing as u32), "record {i}");
            assert_eq!(t.column("duplicate")[i], &Field::Bool(flags[i].1), "record {i}");
        }
    }
    let missing: u64 = (0..t.rows.len())
        .map(|i| match t.column("missing_before")[i] {
            Field::UInt(v) => u64::from(*v),
            other => panic!("{other:?}"),
        })
        .sum();
    assert_eq!(missing, d.missing.len() as u64, "missing_before sums to the missing numbers");
}

/// The demo's frames, clean; then with frames lost, damaged, repeated and out of order.
#[test]
fn decode_parquet_equals_json_lines() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo");
    let o = Command::new(env!("CARGO_BIN_EXE_embex"))
        .args(["demo", "cartpole", "--episodes", "2", "--seed", "5", "--buffer", "16", "--steps", "40"])
        .arg("--out")
        .arg(&demo)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let clean = demo.join("explanations.frames");
    let bytes = std::fs::read(&clean).unwrap();
    let n = decode_stream(&bytes).records.len();
    assert!(n >= 20, "{n} records");
    check_decode(&clean, true, Some(&vec![(0, false); n]));

    // Frames are sequence numbers 0..n in order. Lose 2 and 3, damage 6 (a flipped bit),
    // repeat 9 after 10, swap 13 and 14, cut the last one short.
    let mut frames: Vec<Vec<u8>> = bytes.split_inclusive(|b| *b == 0).map(<[u8]>::to_vec).collect();
    assert_eq!(frames.len(), n);
    frames[6][3] ^= 0x10;
    let last = frames[n - 1].clone();
    let mut order: Vec<usize> = (0..n - 1).filter(|&i| i != 2 && i != 3).collect();
    let at10 = order.iter().position(|&i| i == 10).unwrap();
    order.insert(at10 + 1, 9);
    let (a, b) = (order.iter().position(|&i| i == 13).unwrap(), order.iter().position(|&i| i == 14).unwrap());
    order.swap(a, b);
    let mut faulty: Vec<u8> = order.iter().flat_map(|&i| frames[i].clone()).collect();
    faulty.extend_from_slice(&last[..last.len() / 2]);
    let faulty_path = dir.path().join("faulty.frames");
    std::fs::write(&faulty_path, &faulty).unwrap();
    let d = decode_stream(&faulty);
    // The cut-off last frame is not missing: nothing intact follows it.
    assert_eq!((d.missing.as_slice(), d.duplicates.as_slice()), ([2, 3, 6].as_slice(), [9].as_slice()));
    // Rows in stream order: 0, 1, 4, 5, 7, 8, 9, 10, 11, 12, 14, 13, 15, ..., n - 2.
    let seqs: Vec<u32> = d.records.iter().map(|(s, _)| *s).collect();
    let flags: Vec<(u32, bool)> = seqs
        .iter()
        .map(|&s| match s {
            4 => (2, false),
            7 => (1, false),
            9 => (0, true),
            _ => (0, false),
        })
        .collect();
    check_decode(&faulty_path, false, Some(&flags));
}

/// The committed fuzz seeds: records of 1, 8 and 2 outputs and 1, 32 and 3 attributions, NaN
/// values, a damaged frame and a cut-off one.
#[test]
fn decode_parquet_of_ragged_records() {
    check_decode(&fixture("../fuzz/seeds/frame_stream/clean"), true, None);
    check_decode(&fixture("../fuzz/seeds/frame_stream/damaged"), false, None);
}
