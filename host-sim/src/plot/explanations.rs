//! Figures of any attribution table `embex explain-*` writes (`embex plot`): the table of
//! `row,output,base_value,prediction,<features>` (CSV or Parquet) and the feature values it
//! explains (CSV with the same header of features and the same rows), drawn with the kit.
//!
//! Everything is read and checked, and every figure drawn in memory, before any file is
//! written ([`render`], then [`write`]): a bad input is one error naming the file and leaves
//! no output. What is checked: the table's columns ([`embex_io::table::Attributions`]); the
//! data's features (names and order) and rows against the table's; that the output asked for
//! has a line for every row; that every row asked for exists; that no attribution drawn is
//! NaN or infinite (nor, for waterfall and force plots, the base value and the output). A
//! missing feature value is drawn as shap draws it: grey in a beeswarm, a grey tick on the
//! left edge of a dependence plot, `name = missing` in a label, a gap in a trajectory.
//!
//! ```
//! use embex_host_sim::plot::explanations::{Kind, Request, render};
//! # let dir = std::env::temp_dir().join(format!("embex-plot-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! let (phi, x) = (dir.join("phi.csv"), dir.join("x.csv"));
//! std::fs::write(&phi, "row,output,base_value,prediction,a,b\n0,0,0.5,1,0.75,-0.25\n1,0,0.5,0,-0.5,0\n")?;
//! std::fs::write(&x, "a,b\n1,2\n3,4\n")?;
//! let mut request = Request::new(Kind::Waterfall, &phi, &x, &dir.join("figures"));
//! let files = render(&request)?;
//! let names: Vec<_> = files.iter().map(|f| f.path.file_name().unwrap().to_owned()).collect();
//! assert_eq!(names, ["waterfall_row0.svg", "waterfall_row0.png"]);
//! request.output = 1;
//! let err = render(&request).unwrap_err();
//! assert!(err.to_string().ends_with("phi.csv: --output 1 is not in the table (outputs 0 to 0)"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::{Dependence, Force, Names, Rendered, Summary, Trajectory, Waterfall};
use crate::plot::summary::{Half, Panel};
use embex_io::error::{Error, Result};
use embex_io::table::{AttributionRow, Attributions, MAX_ATTRIBUTION_INDEX, Table};
use std::path::{Path, PathBuf};

/// The kinds of figure `embex plot` draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Mean |attribution| per feature as bars, largest on top (shap's bar plot).
    Summary,
    /// A dot per row per feature at its attribution, coloured by the feature's value.
    Beeswarm,
    /// shap's waterfall of one row, from E[f(X)] to f(x).
    Waterfall,
    /// The kit's force plot of one row.
    Force,
    /// One feature's value against its attribution, a dot per row.
    Dependence,
    /// Each feature's attribution and value over the rows in order.
    Trajectory,
}

impl Kind {
    /// Every kind, in the order `--help` lists them.
    pub const ALL: [Kind; 6] =
        [Kind::Summary, Kind::Beeswarm, Kind::Waterfall, Kind::Force, Kind::Dependence, Kind::Trajectory];

    /// The kind's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Summary => "summary",
            Kind::Beeswarm => "beeswarm",
            Kind::Waterfall => "waterfall",
            Kind::Force => "force",
            Kind::Dependence => "dependence",
            Kind::Trajectory => "trajectory",
        }
    }

    /// Whether the kind draws one figure per row (rather than one over the rows).
    pub fn per_row(self) -> bool {
        matches!(self, Kind::Waterfall | Kind::Force)
    }
}

impl std::str::FromStr for Kind {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Kind, String> {
        Kind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Kind::ALL.iter().map(|k| k.name()).collect();
            format!("'{s}' is not one of {}", names.join(", "))
        })
    }
}

/// What to draw, from which files, to where.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The kind of figure.
    pub kind: Kind,
    /// The attribution table (CSV, or Parquet for a path ending in `.parquet`).
    pub explanations: PathBuf,
    /// The feature values (CSV), the rows the table explains.
    pub data: PathBuf,
    /// The directory the figures go to.
    pub out: PathBuf,
    /// The rows drawn, in this order: per-row kinds draw one figure each (default: row 0),
    /// the others draw these rows (default: every row).
    pub rows: Option<Vec<usize>>,
    /// The model output drawn.
    pub output: usize,
    /// The feature of a dependence plot (required there), or the one feature of a trajectory.
    pub feature: Option<String>,
    /// Most rows of a waterfall, the "N other features" row included.
    pub max_display: usize,
}

impl Request {
    /// A request with the defaults: every row (row 0 for a per-row kind), output 0, no
    /// feature, 10 rows of a waterfall.
    pub fn new(kind: Kind, explanations: &Path, data: &Path, out: &Path) -> Request {
        Request {
            kind,
            explanations: explanations.to_path_buf(),
            data: data.to_path_buf(),
            out: out.to_path_buf(),
            rows: None,
            output: 0,
            feature: None,
            max_display: 10,
        }
    }
}

/// Parses a selection of rows, `0,5,10-12`: row numbers and inclusive ranges, in the order
/// given, a row given twice kept once. At most 2^24 (the largest row index a table holds).
pub fn parse_rows(s: &str) -> std::result::Result<Vec<usize>, String> {
    let number = |t: &str| {
        t.trim()
            .parse::<usize>()
            .ok()
            .filter(|&n| n <= MAX_ATTRIBUTION_INDEX)
            .ok_or_else(|| format!("'{}' is not a row number from 0 to 2^24", t.trim()))
    };
    let mut rows = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for part in s.split(',') {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => {
                let n = number(part)?;
                (n, n)
            }
        };
        if lo > hi {
            return Err(format!("'{}' is a range from a higher row to a lower one", part.trim()));
        }
        rows.extend((lo..=hi).filter(|r| seen.insert(*r)));
    }
    Ok(rows)
}

/// The files read and checked: the table, the data, and output `output`'s line of each row.
struct Checked<'r> {
    request: &'r Request,
    table: Attributions,
    data: Table,
    /// Row `r`'s line for the output, by row.
    lines: Vec<AttributionRow>,
    /// The rows drawn.
    rows: Vec<usize>,
}

/// Reads and checks the request's files and draws its figures in memory (SVG and PNG each),
/// writing nothing: every bad input is an error here.
pub fn render(request: &Request) -> Result<Vec<Rendered>> {
    let c = Checked::new(request)?;
    let features: Vec<&str> = c.table.features.iter().map(String::as_str).collect();
    c.figures(&features)
}

/// Creates `out` and writes `files` into it; if one cannot be written, removes those written
/// before it (and `out`, if this made it) and returns the error.
pub fn write(out: &Path, files: &[Rendered]) -> Result<()> {
    let made = !out.exists();
    std::fs::create_dir_all(out)
        .map_err(|e| Error::file(out, format!("cannot create the directory: {e}")))?;
    for (k, f) in files.iter().enumerate() {
        if let Err(e) = f.write() {
            // Best effort: the error is the write's, whatever the clean-up meets.
            for done in &files[..k] {
                let _ = std::fs::remove_file(&done.path);
            }
            if made {
                let _ = std::fs::remove_dir(out);
            }
            return Err(e);
        }
    }
    Ok(())
}

impl<'r> Checked<'r> {
    fn new(request: &'r Request) -> Result<Checked<'r>> {
        let table = embex_io::stream::read_attributions(&request.explanations)?;
        let data = Table::read(&request.data)?;
        let mut c = Checked { request, table, data, lines: Vec::new(), rows: Vec::new() };
        c.check_features()?;
        c.lines = c.lines_of_output()?;
        c.rows = c.selected_rows()?;
        c.check_feature_argument()?;
        c.check_finite()?;
        Ok(c)
    }

    /// The explanations file's name, for messages and titles.
    fn table_name(&self) -> String {
        file_name(&self.request.explanations)
    }

    /// An error about the explanations file.
    fn table_error(&self, message: impl std::fmt::Display) -> Error {
        Error::file(&self.request.explanations, message)
    }

    /// The data must have the table's features, in its order.
    fn check_features(&self) -> Result<()> {
        let (ours, theirs) = (&self.data.names, &self.table.features);
        let name = self.table_name();
        if ours.len() != theirs.len() {
            return Err(Error::file(
                &self.request.data,
                format!("{} columns, but {name} explains {} features", ours.len(), theirs.len()),
            ));
        }
        if let Some(i) = ours.iter().zip(theirs).position(|(a, b)| a != b) {
            return Err(Error::file(
                &self.request.data,
                format!(
                    "column {} is '{}', but feature {} of {name} is '{}'",
                    i + 1,
                    ours[i],
                    i + 1,
                    theirs[i]
                ),
            ));
        }
        Ok(())
    }

    /// The line of `--output` for each of the data's rows, in row order.
    fn lines_of_output(&self) -> Result<Vec<AttributionRow>> {
        let k = self.request.output;
        let outputs = self.table.outputs();
        if !self.table.rows.iter().any(|r| r.output == k) {
            return Err(self.table_error(format!(
                "--output {k} is not in the table (outputs 0 to {})",
                outputs.saturating_sub(1)
            )));
        }
        let explained = self.table.rows.iter().map(|r| r.row + 1).max().unwrap_or(0);
        let n = self.data.rows();
        if explained != n {
            return Err(Error::file(
                &self.request.data,
                format!("{n} rows, but {} explains {explained} rows", self.table_name()),
            ));
        }
        let mut lines: Vec<Option<AttributionRow>> = vec![None; n];
        for r in self.table.rows.iter().filter(|r| r.output == k) {
            // r.row < explained == n: the slot exists.
            if let Some(slot) = lines.get_mut(r.row) {
                *slot = Some(r.clone());
            }
        }
        lines
            .into_iter()
            .enumerate()
            .map(|(row, line)| {
                line.ok_or_else(|| self.table_error(format!("row {row} has no line for output {k}")))
            })
            .collect()
    }

    /// `--rows`, each checked to be a row of the table, or the default selection.
    fn selected_rows(&self) -> Result<Vec<usize>> {
        let n = self.lines.len();
        let Some(rows) = &self.request.rows else {
            return Ok(if self.request.kind.per_row() { vec![0] } else { (0..n).collect() });
        };
        if let Some(r) = rows.iter().find(|&&r| r >= n) {
            return Err(
                self.table_error(format!("--rows: row {r} is not in the table (rows 0 to {})", n - 1))
            );
        }
        if rows.is_empty() {
            return Err(Error::usage("--rows selects no row"));
        }
        Ok(rows.clone())
    }

    /// `--feature`: required by a dependence plot, optional for a trajectory, a feature of the
    /// table, and refused by the other kinds.
    fn check_feature_argument(&self) -> Result<()> {
        let kind = self.request.kind;
        let features = &self.table.features;
        let list = || {
            let shown: Vec<&str> = features.iter().take(12).map(String::as_str).collect();
            let more = if features.len() > shown.len() { ", ..." } else { "" };
            format!("{}{more}", shown.join(", "))
        };
        match (&self.request.feature, kind) {
            (None, Kind::Dependence) => {
                Err(self.table_error(format!("a dependence plot needs --feature NAME, one of {}", list())))
            }
            (Some(f), Kind::Dependence | Kind::Trajectory) if !features.contains(f) => {
                Err(self.table_error(format!("--feature '{f}' is not one of its features ({})", list())))
            }
            (Some(_), Kind::Summary | Kind::Beeswarm | Kind::Waterfall | Kind::Force) => Err(Error::usage(
                format!("--feature is for dependence and trajectory plots, not {}", kind.name()),
            )),
            _ => Ok(()),
        }
    }

    /// Nothing drawn may be NaN or infinite: see the module doc.
    fn check_finite(&self) -> Result<()> {
        let k = self.request.output;
        let bad = |v: f32| {
            if v.is_nan() {
                Some("NaN")
            } else if v.is_infinite() {
                Some("infinite")
            } else {
                None
            }
        };
        for &r in &self.rows {
            let line = &self.lines[r];
            let mut values: Vec<(&str, f32)> =
                self.table.features.iter().map(String::as_str).zip(line.phi.iter().copied()).collect();
            if self.request.kind.per_row() {
                values.extend([("base_value", line.base_value), ("prediction", line.prediction)]);
            }
            if let Some((name, what)) = values.iter().find_map(|&(n, v)| bad(v).map(|w| (n, w))) {
                return Err(self
                    .table_error(format!("row {r}, output {k}: '{name}' is {what}, which cannot be drawn")));
            }
        }
        Ok(())
    }

    /// The index of feature `name` (checked to exist by [`Checked::check_feature_argument`]).
    fn feature_index(&self, name: &str) -> usize {
        self.table.features.iter().position(|f| f == name).unwrap_or(0)
    }

    /// The data's value of feature `i` at row `r`, as the file states it.
    fn value(&self, r: usize, i: usize) -> f64 {
        self.data.exact[r * self.data.width() + i]
    }

    /// Row `r`'s feature values.
    fn state(&self, r: usize) -> Vec<f64> {
        (0..self.data.width()).map(|i| self.value(r, i)).collect()
    }

    /// Row `r`'s attributions.
    fn phi(&self, r: usize) -> Vec<f64> {
        self.lines[r].phi.iter().map(|&v| f64::from(v)).collect()
    }

    fn quantity(&self) -> String {
        format!("output {}", self.request.output)
    }

    /// Every figure of the request, drawn in memory.
    fn figures(&self, features: &[&str]) -> Result<Vec<Rendered>> {
        let r = self.request;
        let name = self.table_name();
        let names = Names { env: &name, features, actions: &[] };
        let (k, n, dir) = (r.output, self.rows.len(), r.out.as_path());
        let summary = || Summary {
            names,
            method: "",
            quantity: self.quantity(),
            phi: self.rows.iter().map(|&row| self.phi(row)).collect(),
            values: self.rows.iter().map(|&row| self.state(row)).collect(),
        };
        let mut files = Vec::new();
        match r.kind {
            Kind::Summary => {
                let title = format!("{name}: mean |attribution| to output {k} per feature ({n} rows)");
                files.extend(Panel { summary: &summary(), half: Half::Bars, title }.render(dir, "summary")?);
            }
            Kind::Beeswarm => {
                let title =
                    format!("{name}: attributions to output {k}, coloured by feature value ({n} rows)");
                files.extend(
                    Panel { summary: &summary(), half: Half::Beeswarm, title }.render(dir, "beeswarm")?,
                );
            }
            Kind::Waterfall => {
                for &row in &self.rows {
                    let line = &self.lines[row];
                    let waterfall = Waterfall {
                        title: format!("{name} row {row}: output {k} from E[f(X)] to f(x)"),
                        features,
                        state: self.state(row),
                        base: f64::from(line.base_value),
                        phi: self.phi(row),
                        value: f64::from(line.prediction),
                        quantity: self.quantity(),
                        max_display: r.max_display,
                    };
                    files.extend(waterfall.render(dir, &format!("waterfall_row{row}"))?);
                }
            }
            Kind::Force => {
                for &row in &self.rows {
                    let line = &self.lines[row];
                    let force = Force {
                        names,
                        method: "",
                        quantity: self.quantity(),
                        step: row,
                        action: k,
                        state: self.state(row),
                        base: f64::from(line.base_value),
                        phi: self.phi(row),
                        value: f64::from(line.prediction),
                    };
                    let title = format!("{name} row {row}: each feature's push on output {k}");
                    let foot = format!("red: raises output {k}; blue: lowers it");
                    files.extend(force.render_titled(dir, &format!("force_row{row}"), &title, &foot)?);
                }
            }
            Kind::Dependence => {
                let f = r.feature.as_deref().unwrap_or_default();
                let i = self.feature_index(f);
                let dependence = Dependence {
                    title: format!("{name}: {f} against its attribution to output {k} ({n} rows)"),
                    feature: features[i],
                    quantity: self.quantity(),
                    points: self.rows.iter().map(|&row| (self.value(row, i), self.phi(row)[i])).collect(),
                };
                files.extend(dependence.render(dir, &format!("dependence_{}", stem_of(f)))?);
            }
            Kind::Trajectory => files.extend(self.trajectories(names)?),
        }
        Ok(files)
    }

    /// One trajectory per feature (or the `--feature` one), stems `trajectory_<feature>`.
    fn trajectories(&self, names: Names<'_>) -> Result<Vec<Rendered>> {
        let r = self.request;
        let name = self.table_name();
        let x = if r.rows.is_some() { "position in --rows" } else { "row" };
        let mut stems = std::collections::HashSet::new();
        let mut files = Vec::new();
        for (i, feature) in names.features.iter().enumerate() {
            if r.feature.as_deref().is_some_and(|f| f != *feature) {
                continue;
            }
            let trajectory = Trajectory {
                names,
                feature: i,
                quantity: self.quantity(),
                phi: vec![(
                    "attribution",
                    self.rows.iter().enumerate().map(|(s, &row)| (s, self.phi(row)[i])).collect(),
                )],
                values: self.rows.iter().map(|&row| self.value(row, i)).collect(),
                actions: Vec::new(),
            };
            // Two names may clean to one stem ("a b" and "a_b"): the later gets its index.
            let mut stem = format!("trajectory_{}", stem_of(feature));
            if !stems.insert(stem.clone()) {
                stem = format!("{stem}_{i}");
                stems.insert(stem.clone());
            }
            let title = format!("{name}: {feature} over the rows in order (output {})", r.output);
            files.extend(trajectory.render_titled(&r.out, &stem, &title, x)?);
        }
        Ok(files)
    }
}

/// The file name of `path` for titles and messages (the whole path if it has none).
fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// A feature name as part of a file name: letters, digits, `-`, `_` and `.` kept, anything
/// else `_`.
pub fn stem_of(feature: &str) -> String {
    feature.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_numbers_and_ranges_in_the_order_given() {
        assert_eq!(parse_rows("0,5,10-12"), Ok(vec![0, 5, 10, 11, 12]));
        assert_eq!(parse_rows("3, 1-2,3"), Ok(vec![3, 1, 2]));
        assert_eq!(parse_rows("7-7"), Ok(vec![7]));
        assert!(parse_rows("5-3").unwrap_err().contains("higher row to a lower"));
        assert!(parse_rows("").unwrap_err().contains("'' is not a row number"));
        assert!(parse_rows("1,,2").is_err());
        assert!(parse_rows("-1").is_err());
        assert!(parse_rows("0-99999999999").unwrap_err().contains("2^24"));
    }

    #[test]
    fn a_stem_keeps_only_safe_characters() {
        assert_eq!(stem_of("f0_mean radius/2"), "f0_mean_radius_2");
        assert_eq!(stem_of("x.y-z"), "x.y-z");
    }
}
