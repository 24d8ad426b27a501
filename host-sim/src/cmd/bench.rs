//! `embex bench`: attribution time per row, for comparison with the reference tools.
//!
//! Only the attribution is timed (model and CSV loading, and the one-off forward passes of the
//! background that fill the reference cache, are not). The rows are explained in passes until `--seconds` have elapsed (at least
//! three passes after a warm-up); the last line printed is `us_per_row=<float>`, the mean time
//! per row for all outputs.

use crate::cmd::explain_mlp::{ExplainMlpArgs, Job};
use crate::cmd::explain_trees::{ExplainTreesArgs, Job as TreesJob};
use crate::error::{Error, Result};
use crate::table::{render_attributions, write_atomic};
use clap::{Args, Subcommand};
use std::time::Instant;

/// What to benchmark.
#[derive(Debug, Clone, Subcommand)]
pub enum BenchCommand {
    /// Time `explain-mlp` (same arguments, plus --threads).
    ExplainMlp(BenchMlpArgs),
    /// Time `explain-trees` (same arguments, plus --threads).
    ExplainTrees(BenchTreesArgs),
}

/// Arguments of `embex bench explain-trees`.
#[derive(Debug, Clone, Args)]
pub struct BenchTreesArgs {
    /// The `explain-trees` arguments; `--out` receives the attributions of the last pass.
    #[command(flatten)]
    pub explain: ExplainTreesArgs,
    /// Worker threads (rows are spread over them).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Minimum time to measure for.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
}

/// Arguments of `embex bench explain-mlp`.
#[derive(Debug, Clone, Args)]
pub struct BenchMlpArgs {
    /// The `explain-mlp` arguments; `--out` receives the attributions of the last pass.
    #[command(flatten)]
    pub explain: ExplainMlpArgs,
    /// Worker threads (rows are spread over them).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Minimum time to measure for.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
}

/// Runs a benchmark.
pub fn run(cmd: &BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::ExplainMlp(args) => bench_mlp(args),
        BenchCommand::ExplainTrees(args) => bench_trees(args),
    }
}

/// Runs `f` (one pass over all rows) in passes for at least `seconds` on `threads` workers.
fn timed<T: Send>(
    threads: usize,
    seconds: f64,
    f: impl Fn(bool) -> Result<T> + Sync,
) -> Result<(T, u32, std::time::Duration)> {
    if threads == 0 {
        return Err(Error::usage("--threads must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::usage(format!("cannot start {threads} threads: {e}")))?;
    let parallel = threads > 1;
    pool.install(|| -> Result<_> {
        let mut out = f(parallel)?; // warm-up
        let start = Instant::now();
        let mut passes = 0u32;
        while passes < 3 || start.elapsed().as_secs_f64() < seconds {
            out = std::hint::black_box(f(parallel)?);
            passes += 1;
        }
        Ok((out, passes, start.elapsed()))
    })
}

fn bench_trees(args: &BenchTreesArgs) -> Result<()> {
    let job = TreesJob::load(&args.explain)?;
    let (rows, passes, elapsed) = timed(args.threads, args.seconds, |parallel| job.run(parallel))?;
    write_atomic(&args.explain.out, render_attributions(&job.data.names, &rows).as_bytes())?;
    let m = job.model.view()?;
    let n = job.data.rows() as f64 * f64::from(passes);
    println!(
        "method={} rows={} outputs={} trees={} max_depth={} threads={} passes={passes}",
        if job.background.is_some() { "interventional" } else { "path-dependent" },
        job.data.rows(),
        m.groups(),
        m.trees(),
        m.max_depth(),
        args.threads
    );
    println!("us_per_row={:.3}", elapsed.as_secs_f64() * 1e6 / n);
    Ok(())
}

fn bench_mlp(args: &BenchMlpArgs) -> Result<()> {
    if args.threads == 0 {
        return Err(Error::usage("--threads must be at least 1"));
    }
    let job = Job::load(&args.explain)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .map_err(|e| Error::usage(format!("cannot start {} threads: {e}", args.threads)))?;
    let parallel = args.threads > 1;
    let mlp = job.model.view()?;
    // The reference cache is built once, as on the device when states enter the buffer.
    let mut traces = vec![0.0; job.background.rows() * mlp.trace_len()];
    let refs = job.references(&mlp, &mut traces)?;
    let (rows, passes, elapsed) = pool.install(|| -> Result<_> {
        let mut rows = job.run_with(&mlp, &refs, parallel)?; // warm-up
        let start = Instant::now();
        let mut passes = 0u32;
        while passes < 3 || start.elapsed().as_secs_f64() < args.seconds {
            rows = std::hint::black_box(job.run_with(&mlp, &refs, parallel)?);
            passes += 1;
        }
        Ok((rows, passes, start.elapsed()))
    })?;
    write_atomic(&args.explain.out, render_attributions(&job.data.names, &rows).as_bytes())?;
    let n = job.data.rows() as f64 * f64::from(passes);
    println!(
        "method={:?} rows={} outputs={} background={} threads={} passes={passes}",
        args.explain.method,
        job.data.rows(),
        job.model.outputs(),
        job.background.rows(),
        args.threads
    );
    println!("us_per_row={:.3}", elapsed.as_secs_f64() * 1e6 / n);
    Ok(())
}
