//! `embex explain-mlp`: attributions of a dense network for every row of a CSV.

use crate::error::{Error, Result};
use crate::import::safetensors::load_mlp;
use crate::model::MlpModel;
use crate::table::{AttributionRow, Table, render_attributions, write_atomic};
use clap::{Args, ValueEnum};
use embex_core::mlp::{Activation, Mlp};
use embex_core::shap::{self, Attribution, deep::References};
use rayon::prelude::*;
use std::path::PathBuf;

/// Attribution methods for dense networks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MlpMethod {
    /// DeepSHAP (DeepLIFT rescale averaged over the background); additive.
    Deepshap,
    /// Integrated gradients from the baseline (Gauss-Legendre, --steps points).
    Ig,
    /// Plain gradients at each row (not additive).
    Grad,
    /// Gradient times input (not additive).
    Gradxinput,
    /// Exact interventional Shapley values (at most 12 features); additive.
    Exact,
}

/// Arguments of `embex explain-mlp`.
#[derive(Debug, Clone, Args)]
pub struct ExplainMlpArgs {
    /// The network: a safetensors file (nn.Sequential or stable-baselines3 PPO/DQN state dict).
    #[arg(long)]
    pub model: PathBuf,
    /// Reference states (CSV, one per row): the background of DeepSHAP and exact Shapley, and
    /// the baseline (its mean) of integrated gradients.
    #[arg(long)]
    pub background: PathBuf,
    /// Rows to explain (CSV with a header of feature names).
    #[arg(long)]
    pub data: PathBuf,
    /// Attribution method.
    #[arg(long, value_enum, default_value_t = MlpMethod::Deepshap)]
    pub method: MlpMethod,
    /// Quadrature points for integrated gradients.
    #[arg(long, default_value_t = shap::gradient::DEFAULT_STEPS)]
    pub steps: usize,
    /// Hidden activation, overriding the file's metadata (identity, relu, tanh, sigmoid).
    #[arg(long, value_parser = parse_activation)]
    pub activation: Option<Activation>,
    /// Integrated-gradients baseline: the first row of this CSV instead of the background mean.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Output CSV: `row,output,base_value,prediction,<features>`.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn parse_activation(s: &str) -> std::result::Result<Activation, String> {
    Activation::from_name(s).ok_or_else(|| format!("'{s}' is not one of identity, relu, tanh, sigmoid"))
}

/// Everything an explanation run needs, loaded and checked.
pub struct Job {
    /// The network.
    pub model: MlpModel,
    /// Reference rows.
    pub background: Table,
    /// Rows to explain.
    pub data: Table,
    /// Integrated-gradients baseline.
    pub baseline: Vec<f32>,
    /// Method.
    pub method: MlpMethod,
    /// Quadrature points.
    pub steps: usize,
}

impl Job {
    /// Loads and checks the files named by `args`.
    pub fn load(args: &ExplainMlpArgs) -> Result<Job> {
        let model = load_mlp(&args.model, args.activation)?;
        let n = model.inputs();
        let what = format!("the model ({})", args.model.display());
        let background = Table::read(&args.background)?;
        background.expect_width(n, &what)?;
        background.expect_finite()?;
        let data = Table::read(&args.data)?;
        data.expect_width(n, &what)?;
        data.expect_finite()?;
        let baseline = match &args.baseline {
            Some(p) => {
                let t = Table::read(p)?;
                t.expect_width(n, &what)?;
                t.expect_finite()?;
                t.row(0).to_vec()
            }
            None => background.column_means(),
        };
        if args.method == MlpMethod::Exact && n > shap::exact::MAX_FEATURES {
            return Err(Error::usage(format!(
                "--method exact enumerates 2^features coalitions: the model has {n} features, at most {} are supported",
                shap::exact::MAX_FEATURES
            )));
        }
        if args.steps == 0 || args.steps > embex_core::quadrature::MAX_POINTS {
            return Err(Error::usage(format!(
                "--steps {}: expected 1 to {}",
                args.steps,
                embex_core::quadrature::MAX_POINTS
            )));
        }
        Ok(Job { model, background, data, baseline, method: args.method, steps: args.steps })
    }

    /// Attributions of every data row, for every output, in row order. `parallel` spreads rows
    /// over the current rayon pool.
    pub fn run(&self, parallel: bool) -> Result<Vec<AttributionRow>> {
        let mlp = self.model.view()?;
        let mut traces = vec![0.0; self.background.rows() * mlp.trace_len()];
        let refs = self.references(&mlp, &mut traces)?;
        self.run_with(&mlp, &refs, parallel)
    }

    /// The background with its forward passes cached in `traces` (the reference cache of
    /// DeepSHAP, built once and reused for every row).
    pub fn references<'t>(&'t self, mlp: &Mlp<'_>, traces: &'t mut [f32]) -> Result<References<'t>> {
        References::build(mlp, &self.background.values, traces)
            .map_err(|e| Error::file(&self.background.path, e))
    }

    /// Attributions of every data row against already built references.
    pub fn run_with(
        &self,
        mlp: &Mlp<'_>,
        refs: &References<'_>,
        parallel: bool,
    ) -> Result<Vec<AttributionRow>> {
        let rows: Vec<usize> = (0..self.data.rows()).collect();
        let explain = |&row: &usize| self.explain_row(mlp, refs, row);
        let per_row: Vec<Result<Vec<AttributionRow>>> = if parallel {
            rows.par_iter().map(explain).collect()
        } else {
            rows.iter().map(explain).collect()
        };
        let mut out = Vec::with_capacity(rows.len() * mlp.outputs());
        for r in per_row {
            out.extend(r?);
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
        let (f, o) = (mlp.inputs(), mlp.outputs());
        let x = self.data.row(row);
        let mut phi = vec![0.0; f * o];
        let mut base = vec![0.0; o];
        let mut pred = vec![0.0; o];
        let mut out = Attribution::new(o, f, &mut phi, &mut base, &mut pred).map_err(Error::usage)?;
        let result = match self.method {
            MlpMethod::Deepshap => {
                let mut scratch = vec![0.0; shap::deep::scratch_len(mlp)];
                shap::deep::deep_shap(mlp, refs, x, &mut out, &mut scratch)
            }
            MlpMethod::Ig => {
                let mut scratch = vec![0.0; shap::gradient::scratch_len(mlp)];
                shap::gradient::integrated_gradients(
                    mlp,
                    x,
                    &self.baseline,
                    self.steps,
                    &mut out,
                    &mut scratch,
                )
            }
            MlpMethod::Grad | MlpMethod::Gradxinput => {
                let mut scratch = vec![0.0; shap::gradient::scratch_len(mlp)];
                let times_input = self.method == MlpMethod::Gradxinput;
                shap::gradient::gradients(mlp, x, &self.baseline, times_input, &mut out, &mut scratch)
            }
            MlpMethod::Exact => {
                let mut scratch = vec![0.0; shap::exact::scratch_len(mlp)];
                shap::exact::exact_shapley(mlp, refs.inputs(), x, &mut out, &mut scratch)
            }
        };
        result.map_err(|e| Error::file(&self.data.path, format!("row {row}: {e}")))?;
        Ok((0..o)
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

/// Runs `embex explain-mlp`.
pub fn run(args: &ExplainMlpArgs) -> Result<()> {
    let job = Job::load(args)?;
    let rows = job.run(true)?;
    write_atomic(&args.out, render_attributions(&job.data.names, &rows).as_bytes())?;
    eprintln!(
        "explained {} rows x {} outputs of {} ({}, {} parameters) with {:?} -> {}",
        job.data.rows(),
        job.model.outputs(),
        args.model.display(),
        job.model.layout,
        job.model.view()?.parameters(),
        args.method,
        args.out.display()
    );
    Ok(())
}
