//! `embex explain-trees`: TreeSHAP of a tree ensemble for every row of a CSV.
//!
//! Path-dependent TreeSHAP by default (what XGBoost's `pred_contribs`, LightGBM's
//! `pred_contrib` and `shap.TreeExplainer` compute); with `--background`, interventional
//! TreeSHAP against those rows. Output per the CLI contract: `row,output,base_value,prediction,
//! <features>` in margin space, `base_value + sum(features) == prediction`.

use crate::error::{Error, Result};
use crate::import::forest::{self, TreeFormat, TreeModel};
use crate::import::grid::InputGrid;
use crate::table::{AttributionRow, Table, render_attributions, write_atomic};
use clap::Args;
use embex_core::shap::Attribution;
use embex_core::trees::Ensemble;
use embex_core::trees::shap::{TreeShap, explain_classic, interventional};
use rayon::prelude::*;
use std::path::PathBuf;

/// Arguments of `embex explain-trees`.
#[derive(Debug, Clone, Args)]
pub struct ExplainTreesArgs {
    /// The model file (XGBoost JSON, LightGBM text, exported scikit-learn JSON, embex blob).
    #[arg(long)]
    pub model: PathBuf,
    /// The model's format (detected from the file when omitted).
    #[arg(long, value_enum)]
    pub format: Option<TreeFormat>,
    /// Rows to explain (CSV with a header of feature names; empty or `nan` = missing).
    #[arg(long)]
    pub data: PathBuf,
    /// Reference rows: explain with interventional TreeSHAP against them.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// Path-dependent algorithm: the fast exact quadrature walk, or the classic O(L D^2) one
    /// (the same values; for comparison).
    #[arg(long, value_enum, default_value_t = Algorithm::Fast)]
    pub algorithm: Algorithm,
    /// Output CSV: `row,output,base_value,prediction,<features>`.
    #[arg(long)]
    pub out: PathBuf,
}

/// Path-dependent TreeSHAP algorithms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Algorithm {
    /// Gauss-Legendre quadrature of the path polynomial, order from each tree's depth (exact).
    Fast,
    /// Lundberg et al.'s Algorithm 2 (what XGBoost's pred_contribs runs).
    Classic,
}

/// A loaded and checked explanation job.
pub struct Job {
    /// The model.
    pub model: TreeModel,
    /// Rows to explain.
    pub data: Table,
    /// Interventional background, if any.
    pub background: Option<Table>,
    /// Path-dependent algorithm.
    pub algorithm: Algorithm,
    shap: TreeShap,
}

/// Loads the data table, checks it against `model`, and puts every value on the model's input
/// grid ([`InputGrid`]: the f32 that splits as the training library splits the file's number),
/// warning on stderr, one line per feature, where no f32 can.
pub fn load_data(model: &TreeModel, path: &std::path::Path) -> Result<Table> {
    let mut data = Table::read(path)?;
    data.expect_width(model.features, &format!("the model ({})", model.path.display()))?;
    for u in InputGrid::new(model).apply(&mut data) {
        eprintln!("{}", u.message(&data));
    }
    Ok(data)
}

impl Job {
    /// Loads and checks the files named by `args`.
    pub fn load(args: &ExplainTreesArgs) -> Result<Job> {
        let model = forest::load(&args.model, args.format)?;
        let data = load_data(&model, &args.data)?;
        let background = match &args.background {
            Some(p) => {
                let b = load_data(&model, p)?;
                if b.rows() == 0 {
                    return Err(Error::file(p, "no rows"));
                }
                Some(b)
            }
            None => None,
        };
        Ok(Job { model, data, background, algorithm: args.algorithm, shap: TreeShap::new() })
    }

    /// Attributions for every row and output, in row order (`parallel`: over the rayon pool).
    /// Path-dependent rows go through [`TreeShap::explain_rows`] in blocks.
    pub fn run(&self, parallel: bool) -> Result<Vec<AttributionRow>> {
        let m = self.model.view()?;
        let rows: Vec<usize> = (0..self.data.rows()).collect();
        let block = |chunk: &[usize]| -> Result<Vec<AttributionRow>> {
            match (&self.background, self.algorithm) {
                (None, Algorithm::Fast) => self.explain_block(&m, chunk),
                _ => Ok(chunk.iter().map(|&r| self.explain_row(&m, r)).collect::<Result<Vec<_>>>()?.concat()),
            }
        };
        const CHUNK: usize = 4 * embex_core::trees::shap::BATCH;
        let per_block: Vec<Result<Vec<AttributionRow>>> = if parallel {
            rows.par_chunks(CHUNK).map(block).collect()
        } else {
            rows.chunks(CHUNK).map(block).collect()
        };
        let mut out = Vec::with_capacity(rows.len() * m.groups());
        for r in per_block {
            out.extend(r?);
        }
        Ok(out)
    }

    /// Path-dependent attributions of consecutive rows `chunk`.
    fn explain_block(&self, m: &Ensemble<'_>, chunk: &[usize]) -> Result<Vec<AttributionRow>> {
        let (f, g) = (m.features(), m.groups());
        let (Some(&first), n) = (chunk.first(), chunk.len()) else { return Ok(Vec::new()) };
        let xs = &self.data.values[first * f..(first + n) * f];
        let (mut phi, mut base, mut pred) = (vec![0.0; n * g * f], vec![0.0; g], vec![0.0; n * g]);
        self.shap
            .explain_rows(m, xs, &mut phi, &mut base, &mut pred)
            .map_err(|e| Error::file(&self.data.path, format!("rows {first}..{}: {e}", first + n)))?;
        let mut out = Vec::with_capacity(n * g);
        for (i, &row) in chunk.iter().enumerate() {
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

    /// Attributions of one row for every output.
    pub fn explain_row(&self, m: &Ensemble<'_>, row: usize) -> Result<Vec<AttributionRow>> {
        let (f, g) = (m.features(), m.groups());
        let (mut phi, mut base, mut pred) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
        let mut out = Attribution::new(g, f, &mut phi, &mut base, &mut pred).map_err(Error::usage)?;
        let x = self.data.row(row);
        let r = match (&self.background, self.algorithm) {
            (None, Algorithm::Fast) => self.shap.explain(m, x, &mut out),
            (None, Algorithm::Classic) => explain_classic(m, x, &mut out),
            (Some(b), _) => interventional(m, x, &b.values, &mut out),
        };
        r.map_err(|e| Error::file(&self.data.path, format!("row {row}: {e}")))?;
        Ok((0..g)
            .map(|j| AttributionRow {
                row,
                output: j,
                base_value: out.base()[j],
                prediction: out.prediction()[j],
                phi: out.phi(j).to_vec(),
            })
            .collect())
    }
}

/// Runs `embex explain-trees`.
pub fn run(args: &ExplainTreesArgs) -> Result<()> {
    let job = Job::load(args)?;
    let rows = job.run(true)?;
    write_atomic(&args.out, render_attributions(&job.data.names, &rows).as_bytes())?;
    let m = job.model.view()?;
    eprintln!(
        "explained {} rows x {} outputs of {} ({}, {} trees, depth {}) -> {}",
        job.data.rows(),
        m.groups(),
        args.model.display(),
        job.model.description,
        m.trees(),
        m.max_depth(),
        args.out.display()
    );
    Ok(())
}
