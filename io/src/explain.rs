//! A model and a table of inputs to attribution rows, with the core's algorithms.
//!
//! [`MlpJob`] explains a dense network (DeepSHAP, integrated gradients, gradients, exact
//! Shapley values) against a background table; [`TreeJob`] a tree ensemble (path-dependent
//! TreeSHAP, or interventional against a background). Each checks its inputs once in `new`
//! (widths, finite values, method limits) and then explains any range of rows; rows are
//! independent, so a caller may hand ranges to threads (the `embex` CLI does, with rayon). The
//! result is one [`AttributionRow`] per (row, output), in row order, in the model's raw output
//! space: `base_value + sum(phi) == prediction` for the additive methods.
//!
//! A long input can be explained chunk by chunk ([`crate::table::TableReader`]): the job is made
//! with the first chunk as its `data`, and every later chunk is checked with `check_data` and
//! explained with the `*_in` methods, which take the table to read. Rows are numbered in the
//! file (a chunk's [`Table::first_row`] plus the row within it), in attribution rows and in
//! messages alike, so the rows of all chunks are the rows of the whole file.

use crate::error::{Error, Result};
use crate::interactions::InteractionRow;
use crate::mlp::MlpModel;
use crate::table::{AttributionRow, Table, TableReader};
use crate::trees::TreeModel;
use embex_core::mlp::Mlp;
use embex_core::shap::{self, Attribution, deep::References};
use embex_core::trees::Ensemble;
use embex_core::trees::shap::{
    BATCH, TreeShap, TreeShapError, explain_classic, explain_leaves, interventional, interventional_log_loss,
    interventional_probability,
};
use embex_levels::dispatch;
use std::fmt;
use std::fs::File;
use std::ops::Range;
use std::path::Path;
use std::str::FromStr;

/// Attribution methods for dense networks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MlpMethod {
    /// DeepSHAP (DeepLIFT rescale averaged over the background); additive.
    Deepshap,
    /// Integrated gradients from the baseline (Gauss-Legendre quadrature); additive up to the
    /// quadrature error.
    Ig,
    /// Plain gradients at each row (not additive).
    Grad,
    /// Gradient times input (not additive).
    Gradxinput,
    /// Exact interventional Shapley values (at most [`shap::exact::MAX_FEATURES`] features);
    /// additive.
    Exact,
}

impl MlpMethod {
    /// Every method, by its command-line name.
    pub const ALL: [MlpMethod; 5] =
        [MlpMethod::Deepshap, MlpMethod::Ig, MlpMethod::Grad, MlpMethod::Gradxinput, MlpMethod::Exact];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            MlpMethod::Deepshap => "deepshap",
            MlpMethod::Ig => "ig",
            MlpMethod::Grad => "grad",
            MlpMethod::Gradxinput => "gradxinput",
            MlpMethod::Exact => "exact",
        }
    }
}

impl fmt::Display for MlpMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for MlpMethod {
    type Err = Error;

    fn from_str(s: &str) -> Result<MlpMethod> {
        MlpMethod::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            Error::usage(format!("'{s}' is not a method (deepshap, ig, grad, gradxinput, exact)"))
        })
    }
}

/// A dense network, its background and the rows to explain, checked.
#[derive(Debug, Clone)]
pub struct MlpJob {
    /// The network.
    pub model: MlpModel,
    /// Reference rows.
    pub background: Table,
    /// Rows to explain.
    pub data: Table,
    /// Integrated-gradients (and gradient) baseline: a given row, or the background mean.
    pub baseline: Vec<f32>,
    /// Method.
    pub method: MlpMethod,
    /// Quadrature points of integrated gradients.
    pub steps: usize,
}

impl MlpJob {
    /// Rows a worker explains at a time when a table is spread over a pool
    /// ([`crate::stream`]): enough to amortise the hand-off, few enough to balance the load.
    pub const BLOCK: usize = 64;

    /// Checks that every table has the model's width and finite values, that `steps` is in
    /// `1..=`[`embex_core::quadrature::MAX_POINTS`] and that exact Shapley values are feasible.
    /// `baseline` is a table whose first row is the baseline (default: the background mean).
    pub fn new(
        model: MlpModel,
        background: Table,
        data: Table,
        baseline: Option<Table>,
        method: MlpMethod,
        steps: usize,
    ) -> Result<MlpJob> {
        for t in [Some(&background), Some(&data), baseline.as_ref()].into_iter().flatten() {
            check_mlp_table(&model, t)?;
        }
        let n = model.inputs();
        if background.rows() == 0 {
            return Err(Error::file(&background.path, "no rows"));
        }
        let baseline = match baseline {
            Some(t) => t.row(0).to_vec(),
            None => background.column_means(),
        };
        if method == MlpMethod::Exact && n > shap::exact::MAX_FEATURES {
            return Err(Error::usage(format!(
                "--method exact enumerates 2^features coalitions: the model has {n} features, at most {} are supported",
                shap::exact::MAX_FEATURES
            )));
        }
        if steps == 0 || steps > embex_core::quadrature::MAX_POINTS {
            return Err(Error::usage(format!(
                "--steps {steps}: expected 1 to {}",
                embex_core::quadrature::MAX_POINTS
            )));
        }
        Ok(MlpJob { model, background, data, baseline, method, steps })
    }

    /// Checks a further table of rows to explain (a later chunk of the input) as `new` checks
    /// `data`: the model's width, finite values.
    pub fn check_data(&self, data: &Table) -> Result<()> {
        check_mlp_table(&self.model, data)
    }

    /// Attributions of every row, in row order, on this thread.
    pub fn run(&self) -> Result<Vec<AttributionRow>> {
        let mlp = self.model.view()?;
        let mut traces = vec![0.0; self.background.rows() * mlp.trace_len()];
        let refs = self.references(&mlp, &mut traces)?;
        self.explain_rows(&mlp, &refs, 0..self.data.rows())
    }

    /// The background with its forward passes cached in `traces` (`background rows *
    /// mlp.trace_len()` values): DeepSHAP's reference cache, built once for every row.
    pub fn references<'t>(&'t self, mlp: &Mlp<'_>, traces: &'t mut [f32]) -> Result<References<'t>> {
        References::build(mlp, &self.background.values, traces)
            .map_err(|e| Error::file(&self.background.path, e))
    }

    /// Attributions of data rows `rows` against already built references.
    pub fn explain_rows(
        &self,
        mlp: &Mlp<'_>,
        refs: &References<'_>,
        rows: Range<usize>,
    ) -> Result<Vec<AttributionRow>> {
        self.explain_rows_in(mlp, refs, &self.data, rows)
    }

    /// Attributions of rows `rows` (indices into `data`) of a table checked by
    /// [`MlpJob::check_data`], such as a later chunk of the input.
    pub fn explain_rows_in(
        &self,
        mlp: &Mlp<'_>,
        refs: &References<'_>,
        data: &Table,
        rows: Range<usize>,
    ) -> Result<Vec<AttributionRow>> {
        let mut out = Vec::with_capacity(rows.len() * mlp.outputs());
        for row in rows {
            out.extend(self.explain_row_in(mlp, refs, data, row)?);
        }
        Ok(out)
    }

    /// Attributions of one data row for every output.
    pub fn explain_row(
        &self,
        mlp: &Mlp<'_>,
        refs: &References<'_>,
        row: usize,
    ) -> Result<Vec<AttributionRow>> {
        self.explain_row_in(mlp, refs, &self.data, row)
    }

    /// Attributions of row `row` of `data` (checked by [`MlpJob::check_data`]) for every output;
    /// the attribution rows and messages give its row in the file, `data.first_row + row`.
    pub fn explain_row_in(
        &self,
        mlp: &Mlp<'_>,
        refs: &References<'_>,
        data: &Table,
        row: usize,
    ) -> Result<Vec<AttributionRow>> {
        let (f, o) = (mlp.inputs(), mlp.outputs());
        let x = data.row(row);
        let row = data.first_row + row;
        let (mut phi, mut base, mut pred) = (vec![0.0; f * o], vec![0.0; o], vec![0.0; o]);
        let mut out = Attribution::new(o, f, &mut phi, &mut base, &mut pred).map_err(Error::usage)?;
        let level = embex_levels::choice().map_err(Error::usage)?;
        let result = match self.method {
            MlpMethod::Deepshap => {
                let mut scratch = vec![0.0; shap::deep::scratch_len(mlp)];
                dispatch!(level, |isa| shap::deep::deep_shap_on(isa, mlp, refs, x, &mut out, &mut scratch))
            }
            MlpMethod::Ig => {
                let mut scratch = vec![0.0; shap::gradient::scratch_len(mlp)];
                let (baseline, steps) = (&self.baseline, self.steps);
                dispatch!(level, |isa| {
                    shap::gradient::integrated_gradients_on(
                        isa,
                        mlp,
                        x,
                        baseline,
                        steps,
                        &mut out,
                        &mut scratch,
                    )
                })
            }
            MlpMethod::Grad | MlpMethod::Gradxinput => {
                let mut scratch = vec![0.0; shap::gradient::scratch_len(mlp)];
                let times_input = self.method == MlpMethod::Gradxinput;
                shap::gradient::gradients(mlp, x, &self.baseline, times_input, &mut out, &mut scratch)
            }
            MlpMethod::Exact => {
                let mut scratch = vec![0.0; shap::exact::scratch_len(mlp)];
                dispatch!(level, |isa| {
                    shap::exact::exact_shapley_on(isa, mlp, refs.inputs(), x, &mut out, &mut scratch)
                })
            }
        };
        result.map_err(|e| Error::file(&data.path, format!("row {row}: {e}")))?;
        Ok(rows_of(row, &out))
    }
}

/// The checks of a table of network inputs: the model's width, then finite values.
fn check_mlp_table(model: &MlpModel, t: &Table) -> Result<()> {
    t.expect_width(model.inputs(), &mlp_what(model))?;
    t.expect_finite()
}

/// The network as width messages name it: `the model (<path>)`.
fn mlp_what(model: &MlpModel) -> String {
    format!("the model ({})", model.path.display())
}

/// Opens the CSV table at `path` as inputs of `model` (a background, data, a baseline): its
/// header must have one column per network input, checked before any row is read, with the
/// message [`MlpJob::new`] gives for a table of the wrong width. A table a million columns
/// wide costs its header line, not a row of a million cells.
pub fn open_mlp_table(model: &MlpModel, path: &Path) -> Result<TableReader<File>> {
    TableReader::open_width(path, model.inputs(), &mlp_what(model))
}

/// [`open_mlp_table`], then every row as one table.
pub fn read_mlp_table(model: &MlpModel, path: &Path) -> Result<Table> {
    open_mlp_table(model, path)?.into_table()
}

/// Path-dependent TreeSHAP algorithms (all exact; the same values to rounding).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TreeAlgorithm {
    /// Gauss-Legendre quadrature of the path polynomial, order from each tree's depth.
    Fast,
    /// Lundberg et al.'s Algorithm 2 (what XGBoost's `pred_contribs` runs).
    Classic,
    /// Leaf by leaf in f32, for trees up to depth 6: what the firmware runs
    /// ([`embex_core::trees::shap::explain_leaves`]).
    Leaves,
}

impl TreeAlgorithm {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TreeAlgorithm::Fast => "fast",
            TreeAlgorithm::Classic => "classic",
            TreeAlgorithm::Leaves => "leaves",
        }
    }
}

impl fmt::Display for TreeAlgorithm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TreeAlgorithm {
    type Err = Error;

    fn from_str(s: &str) -> Result<TreeAlgorithm> {
        [TreeAlgorithm::Fast, TreeAlgorithm::Classic, TreeAlgorithm::Leaves]
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| Error::usage(format!("'{s}' is not an algorithm (fast, classic, leaves)")))
    }
}

/// A tree ensemble, the rows to explain and an optional interventional background, checked.
#[derive(Debug, Clone)]
pub struct TreeJob {
    /// The model.
    pub model: TreeModel,
    /// Rows to explain (on the model's input grid: [`crate::trees::load_data`]).
    pub data: Table,
    /// Interventional background, if any.
    pub background: Option<Table>,
    /// Path-dependent algorithm.
    pub algorithm: TreeAlgorithm,
    /// Interventional attributions in probability space ([`TreeJob::in_probability`]).
    probability: bool,
    /// Interventional attributions of the log loss against these labels, one per row of
    /// `data` ([`TreeJob::in_log_loss`]).
    labels: Option<Vec<f32>>,
    shap: TreeShap,
}

impl TreeJob {
    /// Consecutive rows explained together by [`TreeJob::run`] (the fast algorithm reads each
    /// tree once per [`BATCH`] rows; two batches a block, so that a few hundred rows still make
    /// several blocks for the threads).
    pub const BLOCK: usize = 2 * BATCH;

    /// Checks the tables' widths against the model and that a background has rows.
    pub fn new(
        model: TreeModel,
        data: Table,
        background: Option<Table>,
        algorithm: TreeAlgorithm,
    ) -> Result<TreeJob> {
        let what = format!("the model ({})", model.path.display());
        data.expect_width(model.features, &what)?;
        if let Some(b) = &background {
            b.expect_width(model.features, &what)?;
            if b.rows() == 0 {
                return Err(Error::file(&b.path, "no rows"));
            }
        }
        model.view()?;
        Ok(TreeJob {
            model,
            data,
            background,
            algorithm,
            probability: false,
            labels: None,
            shap: TreeShap::new(),
        })
    }

    /// Explains in probability space (`model_output="probability"` in shap): interventional
    /// only, for a model with one logistic output
    /// ([`embex_core::trees::shap::interventional_probability`]); anything else is an error
    /// saying why.
    pub fn in_probability(mut self) -> Result<TreeJob> {
        let m = self.model.view()?;
        let path = &self.model.path;
        if self.background.is_none() {
            return Err(Error::file(
                path,
                "probability output needs a background (interventional TreeSHAP), as in shap",
            ));
        }
        if m.groups() != 1 || m.parts().link != embex_core::trees::Link::Logistic {
            return Err(Error::file(
                path,
                TreeShapError::Probability { link: m.parts().link, outputs: m.groups() }.to_string(),
            ));
        }
        self.probability = true;
        Ok(self)
    }

    /// Explains the log loss of each row's prediction against its label (`model_output=
    /// "log_loss"` in shap): interventional only, for a model with one logistic output, one
    /// label in [0, 1] per row of `data`
    /// ([`embex_core::trees::shap::interventional_log_loss`]); the base values are then each
    /// row's mean loss over the background.
    pub fn in_log_loss(self, labels: Vec<f32>) -> Result<TreeJob> {
        let mut job = self
            .in_probability()
            .map_err(|e| Error::usage(e.to_string().replace("probability output", "log-loss output")))?;
        job.probability = false;
        if labels.len() != job.data.rows() {
            return Err(Error::file(
                &job.data.path,
                format!("{} labels for {} rows", labels.len(), job.data.rows()),
            ));
        }
        if let Some((i, y)) = labels.iter().enumerate().find(|(_, y)| !(0.0..=1.0).contains(*y)) {
            return Err(Error::file(
                &job.data.path,
                format!("label {i} is {y}: log loss needs labels in [0, 1] (binary cross-entropy)"),
            ));
        }
        job.labels = Some(labels);
        Ok(job)
    }

    /// Checks a further table of rows to explain (a later chunk of the input, on the model's
    /// input grid) as `new` checks `data`: the model's width.
    pub fn check_data(&self, data: &Table) -> Result<()> {
        data.expect_width(self.model.features, &format!("the model ({})", self.model.path.display()))
    }

    /// Attributions of every row, in row order, on this thread.
    pub fn run(&self) -> Result<Vec<AttributionRow>> {
        let m = self.model.view()?;
        let mut out = Vec::with_capacity(self.data.rows() * self.model.groups);
        let rows = self.data.rows();
        for start in (0..rows).step_by(Self::BLOCK) {
            out.extend(self.explain_rows(&m, start..(start + Self::BLOCK).min(rows))?);
        }
        Ok(out)
    }

    /// Attributions of rows `rows` for every output (path-dependent rows in blocks of
    /// [`BATCH`]); `m` is the model's view, made once by the caller (`self.model.view()`).
    pub fn explain_rows(&self, m: &Ensemble<'_>, rows: Range<usize>) -> Result<Vec<AttributionRow>> {
        self.explain_rows_in(m, &self.data, rows)
    }

    /// Attributions of rows `rows` (indices into `data`) of a table checked by
    /// [`TreeJob::check_data`], such as a later chunk of the input.
    pub fn explain_rows_in(
        &self,
        m: &Ensemble<'_>,
        data: &Table,
        rows: Range<usize>,
    ) -> Result<Vec<AttributionRow>> {
        match (&self.background, self.algorithm) {
            (None, TreeAlgorithm::Fast) => self.explain_block(m, data, rows),
            _ => Ok(rows.map(|r| self.explain_row_in(m, data, r)).collect::<Result<Vec<_>>>()?.concat()),
        }
    }

    /// Path-dependent attributions of consecutive rows, with the batched fast algorithm.
    fn explain_block(
        &self,
        m: &Ensemble<'_>,
        data: &Table,
        rows: Range<usize>,
    ) -> Result<Vec<AttributionRow>> {
        let (f, g, n) = (m.features(), m.groups(), rows.len());
        let xs = data.values.get(rows.start * f..rows.end * f);
        // Rows in messages and in the output are the file's.
        let (first, end) = (data.first_row + rows.start, data.first_row + rows.end);
        let xs = xs.ok_or_else(|| Error::file(&data.path, format!("rows {first}..{end} out of range")))?;
        let (mut phi, mut base, mut pred) = (vec![0.0; n * g * f], vec![0.0; g], vec![0.0; n * g]);
        let level = embex_levels::choice().map_err(Error::usage)?;
        dispatch!(level, |isa| self.shap.explain_rows_on(isa, m, xs, &mut phi, &mut base, &mut pred))
            .map_err(|e| Error::file(&data.path, format!("rows {first}..{end}: {e}")))?;
        let mut out = Vec::with_capacity(n * g);
        for (i, row) in (first..end).enumerate() {
            for j in 0..g {
                out.push(AttributionRow {
                    row,
                    output: j,
                    base_value: base[j],
                    prediction: pred[i * g + j],
                    phi: phi[(i * g + j) * f..(i * g + j + 1) * f].to_vec(),
                });
            }
        }
        Ok(out)
    }

    /// Rows a worker explains at a time with [`TreeJob::interactions_par`] (a row is
    /// `features^2 * outputs` values).
    pub const INTERACTION_BLOCK: usize = 8;

    /// [`TreeJob::interactions_in`] of every row of the job's data, blocks of
    /// [`TreeJob::INTERACTION_BLOCK`] rows over the current rayon pool, in row order.
    pub fn interactions_par(&self, m: &Ensemble<'_>) -> Result<Vec<InteractionRow>> {
        let blocks = crate::stream::par_blocks(self.data.rows(), Self::INTERACTION_BLOCK, |rows| {
            self.interactions_in(m, &self.data, rows)
        })?;
        Ok(blocks.into_iter().flatten().collect())
    }

    /// Path-dependent interaction values of rows `rows` of `data` (checked by
    /// [`TreeJob::check_data`]): one [`InteractionRow`] per (row, output, feature), rows as in
    /// the file. The background and the algorithm are not used (interactions are
    /// path-dependent, by their own walk).
    pub fn interactions_in(
        &self,
        m: &Ensemble<'_>,
        data: &Table,
        rows: Range<usize>,
    ) -> Result<Vec<InteractionRow>> {
        let (f, g) = (m.features(), m.groups());
        let cells = f.saturating_mul(f).saturating_mul(g);
        if cells > crate::interactions::MAX_ROW_CELLS {
            return Err(Error::file(
                &self.model.path,
                format!(
                    "interaction values of {f} features x {g} outputs are {cells} values per row, more than the limit of {}",
                    crate::interactions::MAX_ROW_CELLS
                ),
            ));
        }
        let (mut phi, mut base, mut pred) = (vec![0.0; cells], vec![0.0; g], vec![0.0; g]);
        let mut out = Vec::with_capacity(rows.len() * g * f);
        for r in rows {
            let row = data.first_row + r;
            self.shap
                .interactions(m, data.row(r), &mut phi, &mut base, &mut pred)
                .map_err(|e| Error::file(&data.path, format!("row {row}: {e}")))?;
            for output in 0..g {
                for (feature, values) in
                    phi[output * f * f..(output + 1) * f * f].chunks_exact(f.max(1)).enumerate()
                {
                    out.push(InteractionRow { row, output, feature, values: values.to_vec() });
                }
            }
        }
        Ok(out)
    }

    /// Attributions of one row for every output.
    pub fn explain_row(&self, m: &Ensemble<'_>, row: usize) -> Result<Vec<AttributionRow>> {
        self.explain_row_in(m, &self.data, row)
    }

    /// Attributions of row `row` of `data` (checked by [`TreeJob::check_data`]) for every
    /// output; the attribution rows and messages give its row in the file, `data.first_row + row`.
    pub fn explain_row_in(&self, m: &Ensemble<'_>, data: &Table, row: usize) -> Result<Vec<AttributionRow>> {
        let (f, g) = (m.features(), m.groups());
        let (mut phi, mut base, mut pred) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
        let mut out = Attribution::new(g, f, &mut phi, &mut base, &mut pred).map_err(Error::usage)?;
        let x = data.row(row);
        let row = data.first_row + row;
        let r = match (&self.background, self.algorithm) {
            (None, TreeAlgorithm::Fast) => self.shap.explain(m, x, &mut out),
            (None, TreeAlgorithm::Classic) => explain_classic(m, x, &mut out),
            (None, TreeAlgorithm::Leaves) => explain_leaves(m, x, &mut out),
            (Some(b), _) if self.probability => {
                let mut scratch = vec![0.0; f];
                interventional_probability(m, x, &b.values, &mut scratch, &mut out)
            }
            (Some(b), _) if self.labels.is_some() => {
                let mut scratch = vec![0.0; f];
                let y = self.labels.as_ref().and_then(|l| l.get(row)).copied().unwrap_or(f32::NAN);
                interventional_log_loss(m, x, y, &b.values, &mut scratch, &mut out)
            }
            (Some(b), _) => interventional(m, x, &b.values, &mut out),
        };
        r.map_err(|e| Error::file(&data.path, format!("row {row}: {e}")))?;
        Ok(rows_of(row, &out))
    }
}

/// One [`AttributionRow`] per output of `out`.
fn rows_of(row: usize, out: &Attribution<'_>) -> Vec<AttributionRow> {
    (0..out.base().len())
        .map(|j| AttributionRow {
            row,
            output: j,
            base_value: out.base()[j],
            prediction: out.prediction()[j],
            phi: out.phi(j).to_vec(),
        })
        .collect()
}
