//! `embex plot`: figures of any attribution table `embex explain-mlp` or `embex explain-trees`
//! wrote, with the kit the demos draw with, each as SVG and PNG.
//!
//! The work is [`crate::plot::explanations`]'s: it reads and checks both files and draws every
//! figure in memory, so a bad input is one line naming the file and no output; this command
//! then writes the figures and prints one line per file.

use crate::cmd::{RowList, max_display_arg, plot_kind_arg, rows_arg};
use crate::plot::explanations::{self, Kind, Request};
use clap::Args;
use embex_io::Result;
use std::path::PathBuf;

/// Arguments of `embex plot`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "\
Files written in --out (one line printed per file):
  summary     summary.svg, summary.png: mean |attribution| per feature, largest on top
  beeswarm    beeswarm.svg, beeswarm.png: a dot per row per feature, coloured by its value
  waterfall   waterfall_row<R>.svg/.png per row: from E[f(X)] to f(x), 'name = value' labels
  force       force_row<R>.svg/.png per row: each feature's push from the base value
  dependence  dependence_<feature>.svg/.png: the feature's value against its attribution
  trajectory  trajectory_<feature>.svg/.png per feature: attribution and value over the rows

Example: embex plot waterfall --explanations phi.csv --data X.csv --rows 0,5,10-12 --out figs")]
pub struct PlotArgs {
    /// The figure: summary (mean |attribution| bars), beeswarm, waterfall (one row),
    /// force (one row), dependence (one feature, --feature), trajectory (over the rows).
    #[arg(value_parser = plot_kind_arg())]
    pub kind: Kind,
    /// The attribution table `embex explain-*` wrote, one line per (row, output) with the
    /// columns `row,output,base_value,prediction,<features>`; Parquet when the path ends in
    /// `.parquet`.
    #[arg(long, value_name = "PHI.csv|PHI.parquet")]
    pub explanations: PathBuf,
    /// The feature values the table explains (CSV: the same header of features, the same
    /// rows): colours of the beeswarm, `name = value` labels, the dependence plot's x axis.
    #[arg(long, value_name = "X.csv")]
    pub data: PathBuf,
    /// Directory the figures are written to (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Rows, as `0,5,10-12`: for waterfall and force one figure per row (default: row 0);
    /// for the others the rows drawn, in this order (default: every row).
    #[arg(long, value_parser = rows_arg(), value_name = "R,..")]
    pub rows: Option<RowList>,
    /// The model output drawn (a class, an action, ...): its lines of the table.
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub output: usize,
    /// The feature of a dependence plot (required there); for trajectory, draw only this one.
    #[arg(long, value_name = "NAME")]
    pub feature: Option<String>,
    /// Most rows of a waterfall: the features of largest |attribution| and one row of the N
    /// other features summed.
    #[arg(long, value_parser = max_display_arg(), value_name = "N", default_value_t = 10)]
    pub max_display: usize,
}

/// Runs `embex plot`: checks and draws everything, then writes the files and prints their paths.
pub fn run(args: &PlotArgs) -> Result<()> {
    let request = Request {
        kind: args.kind,
        explanations: args.explanations.clone(),
        data: args.data.clone(),
        out: args.out.clone(),
        rows: args.rows.as_ref().map(|r| r.0.clone()),
        output: args.output,
        feature: args.feature.clone(),
        max_display: args.max_display,
    };
    let files = explanations::render(&request)?;
    explanations::write(&args.out, &files)?;
    for f in &files {
        println!("{}", f.path.display());
    }
    Ok(())
}
