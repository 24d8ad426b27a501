//! `embex plot` over what `embex explain-trees` writes: every kind of figure as SVG and PNG
//! that parse, the waterfall's labels against the table, CSV and Parquet input alike, and
//! every bad input a one-line error naming its file, a non-zero exit and no file written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixture(case: &str, file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/trees").join(case).join(file)
}

fn embex(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_embex")).args(args).output().expect("run embex")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Explains `case`'s data with its model into `out` (CSV or Parquet by extension).
fn explain(case: &str, model: &str, out: &Path) {
    let o = embex(&[
        "explain-trees",
        "--model",
        s(&fixture(case, model)),
        "--data",
        s(&fixture(case, "data.csv")),
        "--out",
        s(out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `embex plot <kind> --explanations phi --data data --out out <extra>`.
fn plot(kind: &str, phi: &Path, data: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["plot", kind, "--explanations", s(phi), "--data", s(data), "--out", s(out)];
    args.extend(extra);
    embex(&args)
}

/// Runs `plot` expecting success; returns the file names it printed, one per line.
fn plot_ok(kind: &str, phi: &Path, data: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let o = plot(kind, phi, data, out, extra);
    assert!(o.status.success(), "plot {kind} {extra:?}: {}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).unwrap();
    stdout
        .lines()
        .map(|line| {
            let path = Path::new(line);
            assert_eq!(path.parent(), Some(out), "{line}");
            path.file_name().unwrap().to_str().unwrap().to_string()
        })
        .collect()
}

/// A CSV file as its header and rows of cells.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r.records().map(|rec| rec.unwrap().iter().map(str::to_string).collect()).collect();
    (header, rows)
}

/// The texts of an SVG document with their y coordinates, in document order.
fn svg_texts(svg: &str) -> Vec<(f64, String)> {
    let doc = roxmltree::Document::parse(svg).expect("the SVG parses");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            let y = n.attribute("y").and_then(|y| y.parse().ok()).unwrap_or(f64::NAN);
            let text: String = n.descendants().filter(|d| d.is_text()).filter_map(|d| d.text()).collect();
            (y, text.trim().to_string())
        })
        .collect()
}

/// Checks `dir/name` is a figure: an SVG that parses, or a PNG that decodes to a picture that
/// is not one colour.
fn assert_figure(dir: &Path, name: &str) {
    let bytes = std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert!(!bytes.is_empty(), "{name} is empty");
    if name.ends_with(".svg") {
        let svg = String::from_utf8(bytes).unwrap();
        assert!(svg.starts_with("<svg"), "{name}: {}", &svg[..40.min(svg.len())]);
        assert!(!svg_texts(&svg).is_empty(), "{name} has no text");
    } else {
        assert!(name.ends_with(".png"), "{name}");
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(info.width >= 800 && info.height >= 400, "{name}: {}x{}", info.width, info.height);
        let pixels = &buf[..info.buffer_size()];
        assert!(pixels.chunks(3).any(|p| p != &pixels[..3]), "{name} is one colour");
    }
}

/// The file names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_str().unwrap().to_string())
        .collect();
    names.sort();
    names
}

/// The feature of largest |phi| in `phi`'s line for `row` and `output` (the first of equals,
/// as the waterfall orders them) and its value in `data`, formatted as the label shows it.
fn top_label(phi: &Path, data: &Path, row: usize, output: usize) -> String {
    let (header, lines) = read_csv(phi);
    let line = lines
        .iter()
        .find(|l| l[0].parse::<usize>() == Ok(row) && l[1].parse::<usize>() == Ok(output))
        .expect("the line");
    let phis: Vec<f32> = line[4..].iter().map(|v| v.parse().unwrap()).collect();
    let mut top = 0;
    for (i, v) in phis.iter().enumerate() {
        if v.abs() > phis[top].abs() {
            top = i;
        }
    }
    let (names, rows) = read_csv(data);
    assert_eq!(names[top], header[4 + top]);
    let value: f64 = rows[row][top].parse().unwrap();
    format!("{} = {value:.3}", names[top])
}

/// The wine table (13 features, 12 rows, 3 classes) explained by LightGBM: every kind of plot
/// of class 1, each a parsing SVG and PNG, and nothing else in the directory.
#[test]
fn every_kind_writes_an_svg_and_a_png_that_parse() {
    let dir = tempfile::tempdir().unwrap();
    let phi = dir.path().join("phi.csv");
    explain("lgb_multiclass", "model.txt", &phi);
    let data = fixture("lgb_multiclass", "data.csv");
    let (features, _) = read_csv(&data);
    let out = dir.path().join("figures");
    let both = |stem: &str| vec![format!("{stem}.svg"), format!("{stem}.png")];
    let trajectories: Vec<String> = features.iter().flat_map(|f| both(&format!("trajectory_{f}"))).collect();
    let cases: Vec<(&str, Vec<&str>, Vec<String>)> = vec![
        ("summary", vec![], both("summary")),
        ("beeswarm", vec![], both("beeswarm")),
        (
            "waterfall",
            vec!["--rows", "0,5,10-11"],
            ["0", "5", "10", "11"].iter().flat_map(|r| both(&format!("waterfall_row{r}"))).collect(),
        ),
        ("waterfall", vec![], both("waterfall_row0")),
        ("force", vec!["--rows", "3"], both("force_row3")),
        ("dependence", vec!["--feature", "proline"], both("dependence_proline")),
        ("trajectory", vec![], trajectories),
        ("trajectory", vec!["--feature", "hue", "--rows", "2-6"], both("trajectory_hue")),
    ];
    let mut all = Vec::new();
    for (kind, extra, expected) in cases {
        let mut args = vec!["--output", "1"];
        args.extend(extra);
        let written = plot_ok(kind, &phi, &data, &out, &args);
        assert_eq!(written, expected, "plot {kind} {args:?}");
        for name in &written {
            assert_figure(&out, name);
        }
        all.extend(written);
    }
    all.sort();
    all.dedup();
    assert_eq!(listing(&out), all, "only the printed files, no temporary ones");

    // The beeswarm and the summary name every feature; the beeswarm says which output.
    for name in ["beeswarm.svg", "summary.svg"] {
        let texts: Vec<String> =
            svg_texts(&std::fs::read_to_string(out.join(name)).unwrap()).into_iter().map(|t| t.1).collect();
        for f in &features {
            assert!(texts.contains(f), "{name} has no label {f}: {texts:?}");
        }
        assert!(texts.iter().any(|t| t.contains("output 1")), "{name}: {texts:?}");
    }
}

/// The waterfall's top label is the feature of largest |phi| in the table's line, with its
/// value from the data; 13 features in 10 rows leave 4 summed at the bottom; the reference
/// values are the line's base value and prediction.
#[test]
fn the_waterfall_labels_the_largest_attribution_first() {
    let dir = tempfile::tempdir().unwrap();
    let phi = dir.path().join("phi.csv");
    explain("lgb_multiclass", "model.txt", &phi);
    let data = fixture("lgb_multiclass", "data.csv");
    let (header, lines) = read_csv(&phi);
    let out = dir.path().join("figures");
    for (row, output) in [(0, 0), (4, 2), (9, 1)] {
        let args = ["--rows", &row.to_string(), "--output", &output.to_string()].map(str::to_string);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        plot_ok("waterfall", &phi, &data, &out, &args);
        let svg = std::fs::read_to_string(out.join(format!("waterfall_row{row}.svg"))).unwrap();
        let mut labels: Vec<(f64, String)> = svg_texts(&svg)
            .into_iter()
            .filter(|(_, t)| {
                (t.contains(" = ") && !t.starts_with("f(x)") && !t.starts_with("E[f(X)]"))
                    || t.ends_with("other features")
            })
            .collect();
        labels.sort_by(|a, b| a.0.total_cmp(&b.0));
        let texts: Vec<&str> = labels.iter().map(|l| l.1.as_str()).collect();
        assert_eq!(texts.len(), 10, "row {row} output {output}: {texts:?}");
        assert_eq!(texts[0], top_label(&phi, &data, row, output), "row {row} output {output}: {texts:?}");
        assert_eq!(texts[9], "4 other features", "row {row}: {texts:?}");
        let line = lines.iter().find(|l| l[0] == row.to_string() && l[1] == output.to_string()).unwrap();
        let (base, prediction): (f64, f64) = (line[2].parse().unwrap(), line[3].parse().unwrap());
        let all: Vec<String> = svg_texts(&svg).into_iter().map(|t| t.1).collect();
        assert!(all.contains(&format!("E[f(X)] = {base:.3}")), "{all:?}");
        assert!(all.contains(&format!("f(x) = {prediction:.3}")), "{all:?}");
        assert_eq!(header[..4], ["row", "output", "base_value", "prediction"]);
    }
    // With room for every feature, no row is summed.
    plot_ok("waterfall", &phi, &data, &out, &["--max-display", "13"]);
    let svg = std::fs::read_to_string(out.join("waterfall_row0.svg")).unwrap();
    assert!(!svg_texts(&svg).iter().any(|t| t.1.ends_with("other features")));
}

/// A table read from Parquet draws the same figures as the same table read from CSV (titles
/// aside, which name the file), over data with missing values: grey in the beeswarm, ticks
/// on the dependence plot's edge, `missing` in a waterfall label.
#[test]
fn parquet_and_csv_tables_draw_the_same_figures() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, parquet) = (dir.path().join("phi.csv"), dir.path().join("phi.parquet"));
    explain("xgb_binary_missing", "model.json", &csv);
    explain("xgb_binary_missing", "model.json", &parquet);
    let data = fixture("xgb_binary_missing", "data.csv");
    let runs: [(&str, &[&str], &str); 3] = [
        ("beeswarm", &[], "beeswarm.svg"),
        ("dependence", &["--feature", "f26_worst_concavity"], "dependence_f26_worst_concavity.svg"),
        ("waterfall", &["--rows", "1", "--max-display", "30"], "waterfall_row1.svg"),
    ];
    let (a, b) = (dir.path().join("from_csv"), dir.path().join("from_parquet"));
    for (kind, extra, svg) in runs {
        plot_ok(kind, &csv, &data, &a, extra);
        plot_ok(kind, &parquet, &data, &b, extra);
        let from_csv = std::fs::read_to_string(a.join(svg)).unwrap().replace("phi.csv", "PHI");
        let from_parquet = std::fs::read_to_string(b.join(svg)).unwrap().replace("phi.parquet", "PHI");
        assert!(from_csv == from_parquet, "{kind}: the figures differ");
        assert_figure(&b, &svg.replace(".svg", ".png"));
    }
    let texts = |name: &str| -> Vec<String> {
        svg_texts(&std::fs::read_to_string(a.join(name)).unwrap()).into_iter().map(|t| t.1).collect()
    };
    let (names, rows) = read_csv(&data);
    let missing = |i: usize| rows.iter().filter(|r| r[i].is_empty()).count();
    let f26 = names.iter().position(|n| n == "f26_worst_concavity").unwrap();
    let note = format!("{} rows with f26_worst_concavity missing: grey ticks on the left edge", missing(f26));
    assert!(missing(f26) > 1);
    assert!(texts("dependence_f26_worst_concavity.svg").contains(&note), "no note '{note}'");
    // Every feature of row 1 is shown: those it lacks say so.
    let labels = texts("waterfall_row1.svg");
    let lacking: Vec<&String> =
        names.iter().zip(&rows[1]).filter(|(_, v)| v.is_empty()).map(|(n, _)| n).collect();
    assert!(!lacking.is_empty());
    for name in lacking {
        assert!(labels.contains(&format!("{name} = missing")), "{name}: {labels:?}");
    }
    // The beeswarm draws a grey dot (shap's colour of a missing value) for each missing cell.
    let beeswarm = std::fs::read_to_string(a.join("beeswarm.svg")).unwrap();
    let doc = roxmltree::Document::parse(&beeswarm).unwrap();
    let grey = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle") && n.attribute("fill") == Some("#787878"))
        .count();
    assert_eq!(grey, (0..names.len()).map(missing).sum::<usize>());
}

/// Files for the bad-input cases, beside a good table and data.
struct Bad {
    dir: tempfile::TempDir,
    phi: PathBuf,
    data: PathBuf,
}

impl Bad {
    fn new() -> Bad {
        let dir = tempfile::tempdir().unwrap();
        let phi = dir.path().join("phi.csv");
        explain("lgb_multiclass", "model.txt", &phi);
        let data = dir.path().join("x.csv");
        std::fs::copy(fixture("lgb_multiclass", "data.csv"), &data).unwrap();
        Bad { dir, phi, data }
    }

    /// Writes `text` to a new file `name` in the directory.
    fn file(&self, name: &str, text: impl AsRef<[u8]>) -> PathBuf {
        let p = self.dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// Runs `plot` expecting failure: a non-zero exit, one line on stderr naming `named` with
    /// `message`, nothing on stdout, and no output directory.
    fn fails(&self, kind: &str, phi: &Path, data: &Path, extra: &[&str], named: &Path, message: &str) {
        let out = self.dir.path().join("figures");
        let before = listing(self.dir.path());
        let o = plot(kind, phi, data, &out, extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "plot {kind} {extra:?} succeeded");
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert_eq!(err.lines().count(), 1, "not one line: {err}");
        let want = format!("error: {}: ", named.display());
        assert!(err.starts_with(&want), "'{err}' does not name {}", named.display());
        assert!(err.contains(message), "'{err}' does not say '{message}'");
        assert!(o.stdout.is_empty(), "{}", String::from_utf8_lossy(&o.stdout));
        assert!(!out.exists(), "plot {kind} {extra:?} wrote {out:?}");
        assert_eq!(listing(self.dir.path()), before, "files written beside the inputs");
    }
}

#[test]
fn bad_input_is_one_line_naming_the_file_and_writes_nothing() {
    let b = Bad::new();
    let (phi, data) = (&b.phi, &b.data);
    let text = std::fs::read_to_string(phi).unwrap();
    let data_text = std::fs::read_to_string(data).unwrap();

    let missing = b.dir.path().join("absent.csv");
    b.fails("summary", &missing, data, &[], &missing, "cannot read");
    b.fails("summary", phi, &missing, &[], &missing, "cannot read");
    // The data file is no attribution table.
    b.fails("beeswarm", data, data, &[], data, "not an attribution table");
    // A line given twice.
    let second = text.lines().nth(1).unwrap();
    let twice = b.file("twice.csv", format!("{text}{second}\n"));
    b.fails("summary", &twice, data, &[], &twice, "row 0, output 0 appears twice");
    // A row number that is no whole number.
    let fraction = b.file("fraction.csv", text.replacen("\n0,0,", "\n0.5,0,", 1));
    b.fails("summary", &fraction, data, &[], &fraction, "column 'row': 0.5 is not a whole number");
    // Data with other features, fewer columns, fewer rows.
    let renamed = b.file("renamed.csv", data_text.replacen("ash,", "ashes,", 1));
    b.fails(
        "beeswarm",
        phi,
        &renamed,
        &[],
        &renamed,
        "column 3 is 'ashes', but feature 3 of phi.csv is 'ash'",
    );
    let narrow: String = data_text.lines().map(|l| format!("{}\n", l.rsplit_once(',').unwrap().0)).collect();
    let narrow = b.file("narrow.csv", narrow);
    b.fails("summary", phi, &narrow, &[], &narrow, "12 columns, but phi.csv explains 13 features");
    let short: String = data_text.lines().take(11).map(|l| format!("{l}\n")).collect();
    let short = b.file("short.csv", short);
    b.fails("waterfall", phi, &short, &[], &short, "10 rows, but phi.csv explains 12 rows");
    // An output, a row, a feature that is not there.
    b.fails("summary", phi, data, &["--output", "3"], phi, "--output 3 is not in the table (outputs 0 to 2)");
    b.fails(
        "waterfall",
        phi,
        data,
        &["--rows", "0,12"],
        phi,
        "--rows: row 12 is not in the table (rows 0 to 11)",
    );
    b.fails("trajectory", phi, data, &["--rows", "3-40"], phi, "row 12 is not in the table");
    b.fails(
        "dependence",
        phi,
        data,
        &["--feature", "colour"],
        phi,
        "--feature 'colour' is not one of its features",
    );
    b.fails("dependence", phi, data, &[], phi, "a dependence plot needs --feature NAME");
    // An output with no line for a row.
    let gap: String = text.lines().filter(|l| !l.starts_with("7,2,")).map(|l| format!("{l}\n")).collect();
    let gap = b.file("gap.csv", gap);
    b.fails("summary", &gap, data, &["--output", "2"], &gap, "row 7 has no line for output 2");
    // A NaN attribution, and a NaN base value where one is drawn.
    let line = text.lines().find(|l| l.starts_with("4,1,")).unwrap();
    let cells: Vec<&str> = line.split(',').collect();
    let with = |i: usize, v: &str| {
        let mut c = cells.clone();
        c[i] = v;
        text.replacen(line, &c.join(","), 1)
    };
    let nan_phi = b.file("nan_phi.csv", with(6, "nan"));
    b.fails(
        "beeswarm",
        &nan_phi,
        data,
        &["--output", "1"],
        &nan_phi,
        "row 4, output 1: 'ash' is NaN, which cannot be drawn",
    );
    let nan_base = b.file("nan_base.csv", with(2, ""));
    b.fails("force", &nan_base, data, &["--output", "1", "--rows", "4"], &nan_base, "'base_value' is NaN");
    // The same table drawn where the base value is not: no error.
    let out = b.dir.path().join("ok");
    plot_ok("beeswarm", &nan_base, data, &out, &["--output", "1"]);
    std::fs::remove_dir_all(&out).unwrap();
    // A Parquet file cut short.
    let parquet = b.dir.path().join("phi.parquet");
    explain("lgb_multiclass", "model.txt", &parquet);
    let bytes = std::fs::read(&parquet).unwrap();
    let cut = b.file("cut.parquet", &bytes[..bytes.len() / 2]);
    b.fails("summary", &cut, data, &[], &cut, "not a readable Parquet file");
    // A Parquet file the parquet crate panics on: the panic is the one line, not a backtrace.
    let seed = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/seeds/attribution_table/crash-negative-column-offset.parquet");
    let hostile = b.file("hostile.parquet", std::fs::read(seed).unwrap());
    b.fails("summary", &hostile, data, &[], &hostile, "the reader failed (column start and length");
    // 3 KB whose dictionary page declares 1.6 billion values (13 GB decoded, found by the fuzz
    // run): refused before anything is decoded.
    let seed = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/seeds/attribution_table/crash-dictionary-count.parquet");
    let bomb = b.file("bomb.parquet", std::fs::read(seed).unwrap());
    b.fails(
        "summary",
        &bomb,
        data,
        &[],
        &bomb,
        "a dictionary of 24 bytes declares 1623294820 values (at most 192)",
    );
    // A row count past what the file's bytes can hold: the same refusal, before the pages.
    let rows = b.file("rows.parquet", declare_rows(&bytes, 1 << 40));
    b.fails(
        "summary",
        &rows,
        data,
        &[],
        &rows,
        "declares 1099511627776 rows of 17 columns, more than 64 values per byte",
    );
    // A figure that cannot be written (a directory where its PNG goes): the SVG written
    // before it is removed again.
    let blocked = b.dir.path().join("blocked");
    std::fs::create_dir_all(blocked.join("summary.png")).unwrap();
    let o = plot("summary", phi, data, &blocked, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.lines().count() == 1, "{err}");
    assert!(err.starts_with(&format!("error: {}", blocked.join("summary.png").display())), "{err}");
    assert_eq!(listing(&blocked), ["summary.png"], "the SVG was left behind");
    // An output path that is a file: nothing drawn is written.
    let taken = b.file("taken", "");
    let o = plot("summary", phi, data, &taken, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.lines().count() == 1, "{err}");
    assert!(err.starts_with(&format!("error: {}: cannot create the directory", taken.display())), "{err}");
}

#[test]
fn help_describes_every_kind() {
    let o = embex(&["plot", "--help"]);
    assert!(o.status.success());
    let help = String::from_utf8(o.stdout).unwrap();
    for word in [
        "summary",
        "beeswarm",
        "waterfall",
        "force",
        "dependence",
        "trajectory",
        "--explanations",
        "--rows",
        "--output",
        "--feature",
        "--max-display",
        "0,5,10-12",
    ] {
        assert!(help.contains(word), "--help lacks {word}");
    }
}

/// `parquet` (a file written by embex) with its row group declaring `rows` rows, the footer
/// re-encoded by the parquet crate's own metadata writer.
fn declare_rows(parquet: &[u8], rows: i64) -> Vec<u8> {
    use parquet::file::metadata::{
        ParquetMetaData, ParquetMetaDataReader, ParquetMetaDataWriter, RowGroupMetaData,
    };
    let bytes = bytes::Bytes::copy_from_slice(parquet);
    let meta = ParquetMetaDataReader::new().parse_and_finish(&bytes).unwrap();
    let groups = meta
        .row_groups()
        .iter()
        .map(|g| {
            RowGroupMetaData::builder(g.schema_descr_ptr())
                .set_num_rows(rows)
                .set_total_byte_size(g.total_byte_size())
                .set_column_metadata(g.columns().to_vec())
                .build()
                .unwrap()
        })
        .collect();
    let meta = ParquetMetaData::new(meta.file_metadata().clone(), groups);
    let footer_len =
        u32::from_le_bytes(parquet[parquet.len() - 8..parquet.len() - 4].try_into().unwrap()) as usize;
    let mut out = parquet[..parquet.len() - 8 - footer_len].to_vec();
    // The writer emits the footer with its length and magic.
    ParquetMetaDataWriter::new(&mut out, &meta).finish().unwrap();
    out
}
