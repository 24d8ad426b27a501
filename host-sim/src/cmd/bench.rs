//! `embex bench`: attribution time per row, for comparison with the reference tools.
//!
//! Only the attribution is timed (model and CSV loading, and the one-off forward passes of the
//! background that fill the reference cache, are not). The rows are explained in passes for
//! `--warmup` seconds (at least one pass; a core that has just woken takes tens of
//! milliseconds to reach its steady clock, and a pass over a few rows of a small network lasts
//! about a millisecond), then until `--seconds` have elapsed (at least three timed passes);
//! the last line printed is
//! `us_per_row=<float>`, the time per row for all outputs of the median pass (the statistic
//! `tools/bench_mlp.py` takes for the reference tools, and one that a pass slowed by another
//! process does not move); the line before it also gives the mean.

use crate::cmd::explain_mlp::{self, ExplainMlpArgs};
use crate::cmd::explain_trees::{self, ExplainTreesArgs};
use clap::{Args, Subcommand};
use embex_io::error::{Error, Result};
use embex_io::interactions::InteractionSink;
use embex_io::stream::Sink;
use std::time::Instant;

/// What to benchmark.
#[derive(Debug, Clone, Subcommand)]
pub enum BenchCommand {
    /// Time `explain-mlp` (same arguments; `--threads 1` for one core's figure).
    ExplainMlp(BenchMlpArgs),
    /// Time `explain-trees` (same arguments; `--threads 1` for one core's figure).
    ExplainTrees(BenchTreesArgs),
}

/// Arguments of `embex bench explain-trees`.
#[derive(Debug, Clone, Args)]
pub struct BenchTreesArgs {
    /// The `explain-trees` arguments; `--out` receives the attributions of the last pass (CSV, or
    /// Parquet for a path ending in `.parquet`).
    #[command(flatten)]
    pub explain: ExplainTreesArgs,
    /// Minimum time to measure for.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Minimum time of untimed passes first (at least one), for the core's clock to settle.
    #[arg(long, default_value_t = 0.25)]
    pub warmup: f64,
}

/// Arguments of `embex bench explain-mlp`.
#[derive(Debug, Clone, Args)]
pub struct BenchMlpArgs {
    /// The `explain-mlp` arguments; `--out` receives the attributions of the last pass (CSV, or
    /// Parquet for a path ending in `.parquet`).
    #[command(flatten)]
    pub explain: ExplainMlpArgs,
    /// Minimum time to measure for.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Minimum time of untimed passes first (at least one), for the core's clock to settle.
    #[arg(long, default_value_t = 0.25)]
    pub warmup: f64,
}

/// Runs a benchmark.
pub fn run(cmd: &BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::ExplainMlp(args) => bench_mlp(args),
        BenchCommand::ExplainTrees(args) => bench_trees(args),
    }
}

/// The CPU level the kernels ran on (`embex_levels`: `EMBEX_LEVEL` or the best this CPU has).
fn level() -> Result<embex_levels::Level> {
    embex_levels::choice().map(embex_levels::Choice::level).map_err(Error::usage)
}

/// Runs `f` (one pass over all rows) untimed for at least `warmup` seconds (one pass at
/// least), then in timed passes for at least `seconds` (three at least) on `threads` workers
/// (all cores when `None`); returns the last pass's result, every timed pass's time and the
/// workers.
fn timed<T: Send>(
    threads: Option<usize>,
    (warmup, seconds): (f64, f64),
    f: impl Fn(bool) -> Result<T> + Sync,
) -> Result<(T, Passes, usize)> {
    let pool = crate::workers::thread_pool(threads)?;
    let workers = pool.current_num_threads();
    let parallel = workers > 1;
    pool.install(|| -> Result<_> {
        let start = Instant::now();
        let mut out = f(parallel)?;
        while start.elapsed().as_secs_f64() < warmup {
            out = std::hint::black_box(f(parallel)?);
        }
        let start = Instant::now();
        let mut passes = Passes::default();
        while passes.count() < 3 || start.elapsed().as_secs_f64() < seconds {
            let t0 = Instant::now();
            out = std::hint::black_box(f(parallel)?);
            passes.seconds.push(t0.elapsed().as_secs_f64());
        }
        Ok((out, passes, workers))
    })
}

/// The time of every timed pass.
#[derive(Debug, Default)]
struct Passes {
    seconds: Vec<f64>,
}

impl Passes {
    fn count(&self) -> usize {
        self.seconds.len()
    }

    /// Microseconds per row of the median pass (the mean of the middle two for an even count).
    fn median_us_per_row(&self, rows: usize) -> f64 {
        let mut s = self.seconds.clone();
        s.sort_by(f64::total_cmp);
        let n = s.len();
        let mid = match n {
            0 => 0.0,
            _ if n % 2 == 1 => s[n / 2],
            _ => 0.5 * (s[n / 2 - 1] + s[n / 2]),
        };
        mid * 1e6 / rows.max(1) as f64
    }

    /// Microseconds per row over all passes.
    fn mean_us_per_row(&self, rows: usize) -> f64 {
        let total: f64 = self.seconds.iter().sum();
        total * 1e6 / (rows.max(1) * self.count().max(1)) as f64
    }
}

fn bench_trees(args: &BenchTreesArgs) -> Result<()> {
    if args.explain.interactions {
        return bench_interactions(args);
    }
    let job = explain_trees::load(&args.explain)?;
    let (rows, passes, workers) = timed(args.explain.threads, (args.warmup, args.seconds), |parallel| {
        if parallel { explain_trees::run_parallel(&job) } else { job.run() }
    })?;
    Sink::write_all(&args.explain.out, &job.data.names, &rows)?;
    let m = job.model.view()?;
    let n = job.data.rows();
    println!(
        "method={} rows={} outputs={} trees={} max_depth={} threads={} level={} passes={} mean_us_per_row={:.3}",
        if job.background.is_some() { "interventional" } else { "path-dependent" },
        n,
        m.groups(),
        m.trees(),
        m.max_depth(),
        workers,
        level()?,
        passes.count(),
        passes.mean_us_per_row(n),
    );
    println!("us_per_row={:.3}", passes.median_us_per_row(n));
    Ok(())
}

/// `bench explain-trees --interactions`: the interaction values' passes, the table of the last.
fn bench_interactions(args: &BenchTreesArgs) -> Result<()> {
    explain_trees::check_interactions(&args.explain)?;
    let job = explain_trees::load(&args.explain)?;
    let m = job.model.view()?;
    let n = job.data.rows();
    let (rows, passes, workers) = timed(args.explain.threads, (args.warmup, args.seconds), |parallel| {
        if parallel {
            explain_trees::interactions_parallel(&job)
        } else {
            job.interactions_in(&m, &job.data, 0..n)
        }
    })?;
    let mut out = InteractionSink::create(&args.explain.out, &job.data.names)?;
    out.append(&job.data.names, &rows)?;
    out.finish()?;
    println!(
        "method=interactions rows={} outputs={} features={} trees={} max_depth={} threads={} level={} passes={} mean_us_per_row={:.3}",
        n,
        m.groups(),
        m.features(),
        m.trees(),
        m.max_depth(),
        workers,
        level()?,
        passes.count(),
        passes.mean_us_per_row(n),
    );
    println!("us_per_row={:.3}", passes.median_us_per_row(n));
    Ok(())
}

fn bench_mlp(args: &BenchMlpArgs) -> Result<()> {
    let job = explain_mlp::load(&args.explain)?;
    let mlp = job.model.view()?;
    // The reference cache is built once, as on the device when states enter the buffer.
    let mut traces = vec![0.0; job.background.rows() * mlp.trace_len()];
    let refs = job.references(&mlp, &mut traces)?;
    let (rows, passes, workers) = timed(args.explain.threads, (args.warmup, args.seconds), |parallel| {
        if parallel {
            explain_mlp::run_parallel(&job, &mlp, &refs)
        } else {
            job.explain_rows(&mlp, &refs, 0..job.data.rows())
        }
    })?;
    Sink::write_all(&args.explain.out, &job.data.names, &rows)?;
    let n = job.data.rows();
    println!(
        "method={:?} rows={} outputs={} background={} threads={} level={} passes={} mean_us_per_row={:.3}",
        args.explain.method,
        n,
        job.model.outputs(),
        job.background.rows(),
        workers,
        level()?,
        passes.count(),
        passes.mean_us_per_row(n),
    );
    println!("us_per_row={:.3}", passes.median_us_per_row(n));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::Passes;

    #[test]
    fn median_pass_is_reported_and_mean_kept() {
        // One pass slowed by something else moves the mean but not the median.
        let p = Passes { seconds: vec![0.002, 0.010, 0.001] };
        assert_eq!(p.median_us_per_row(2), 1000.0);
        assert!((p.mean_us_per_row(2) - 13000.0 / 6.0).abs() < 1e-9);
        let even = Passes { seconds: vec![0.004, 0.001, 0.002, 0.003] };
        assert_eq!(even.median_us_per_row(1), 2500.0);
    }
}
