//! `embex explain-mlp`: attributions of a dense network for every row of a CSV.
//!
//! The work is [`embex_io::explain::MlpJob`]'s, streamed by [`embex_io::stream`] (`--data` in
//! chunks, each chunk's rows over the rayon pool, the table written as CSV, or Parquet for an
//! `--out` ending in `.parquet`); this command reads the arguments and supplies the pool.

use crate::cmd::{chunk_rows_arg, method_arg, parse_activation};
use crate::workers::{ByteProgress, thread_pool};
use clap::Args;
use embex_core::mlp::{Activation, Mlp};
use embex_core::shap::{self, deep::References};
use embex_io::explain::{MlpJob, MlpMethod, open_mlp_table, read_mlp_table};
use embex_io::stream::{self, Sink};
use embex_io::table::AttributionRow;
use embex_io::{Result, mlp};
use std::path::PathBuf;

/// Arguments of `embex explain-mlp`.
#[derive(Debug, Clone, Args)]
pub struct ExplainMlpArgs {
    /// The network: a safetensors file (nn.Sequential or stable-baselines3 PPO/DQN state dict),
    /// a stable-baselines3 model.zip, or a .onnx file (torch.onnx.export of a dense network:
    /// Gemm or MatMul+Add layers, Relu, Tanh, Sigmoid, Identity, Flatten). Explained outputs:
    /// PPO/A2C with Discrete actions the action logits, with Box actions the Gaussian mean
    /// (log_std ignored); DQN the Q-values; SAC/TD3 the deterministic action in the
    /// environment's units (tanh, then low + 0.5*(a+1)*(high-low), before clipping); an ONNX
    /// graph ending in Softmax the softmax's inputs (the logits).
    #[arg(long)]
    pub model: PathBuf,
    /// Reference states (CSV, one per row): the background of DeepSHAP and exact Shapley, and
    /// the baseline (its mean) of integrated gradients.
    #[arg(long)]
    pub background: PathBuf,
    /// Rows to explain (CSV with a header of feature names).
    #[arg(long)]
    pub data: PathBuf,
    /// Attribution method: deepshap (additive), ig (integrated gradients, Gauss-Legendre),
    /// grad and gradxinput (local, not additive), exact (Shapley values, at most 12 features).
    #[arg(long, value_parser = method_arg(), default_value_t = MlpMethod::Deepshap)]
    pub method: MlpMethod,
    /// Quadrature points for integrated gradients.
    #[arg(long, default_value_t = shap::gradient::DEFAULT_STEPS)]
    pub steps: usize,
    /// Hidden activation, overriding a safetensors file's metadata: identity, relu, tanh,
    /// sigmoid, hardtanh, leaky_relu(slope), elu(alpha), selu, silu, gelu, gelu_tanh,
    /// softplus(beta, threshold); not for .onnx files, whose graph names its activations.
    #[arg(long, value_parser = parse_activation)]
    pub activation: Option<Activation>,
    /// stable-baselines3 `VecNormalize` statistics (`vec_normalize.pkl`) the policy was trained
    /// behind: folded into the network as its first stage (normalize, then clip to clip_obs), so
    /// the data and background are raw observations and attributions are in their units.
    #[arg(long, value_name = "VECNORM.pkl")]
    pub obs_normalization: Option<PathBuf>,
    /// Integrated-gradients baseline: the first row of this CSV instead of the background mean.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Output table: `row,output,base_value,prediction,<features>`; Parquet when the path ends
    /// in `.parquet` (the same columns), CSV otherwise.
    #[arg(long)]
    pub out: PathBuf,
    /// Rows of --data read, explained and written at a time (default: 2^19 cells' worth, 17,476
    /// rows of 30 features): memory grows with it, the output does not change (`bench` reads
    /// the whole table).
    #[arg(long, value_parser = chunk_rows_arg())]
    pub chunk_rows: Option<usize>,
    /// Worker threads the rows are spread over (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Loads and checks the files named by `args`.
pub fn load(args: &ExplainMlpArgs) -> Result<MlpJob> {
    let model = mlp::load_with(&args.model, args.activation, args.obs_normalization.as_deref())?;
    let background = read_mlp_table(&model, &args.background)?;
    let data = read_mlp_table(&model, &args.data)?;
    let baseline = args.baseline.as_deref().map(|p| read_mlp_table(&model, p)).transpose()?;
    MlpJob::new(model, background, data, baseline, args.method, args.steps)
}

/// Every row of `job` against built references, row by row over the rayon pool, in row order.
pub fn run_parallel(job: &MlpJob, mlp: &Mlp<'_>, refs: &References<'_>) -> Result<Vec<AttributionRow>> {
    stream::explain_all(job.data.rows(), 1, |rows| job.explain_rows(mlp, refs, rows))
}

/// Runs `embex explain-mlp`: `--data` chunk by chunk (see [`embex_io::stream`]), on
/// `--threads` workers.
pub fn run(args: &ExplainMlpArgs) -> Result<()> {
    thread_pool(args.threads)?.install(|| run_here(args))
}

fn run_here(args: &ExplainMlpArgs) -> Result<()> {
    let model = mlp::load_with(&args.model, args.activation, args.obs_normalization.as_deref())?;
    // Every table's header is checked against the model before its rows are read.
    let background = read_mlp_table(&model, &args.background)?;
    let mut data = stream::chunked(open_mlp_table(&model, &args.data)?, args.chunk_rows);
    let first = stream::first_chunk(&mut data, &args.data)?;
    let baseline = args.baseline.as_deref().map(|p| read_mlp_table(&model, p)).transpose()?;
    let mut job = MlpJob::new(model, background, first, baseline, args.method, args.steps)?;
    let first = stream::take_rows(&mut job.data);
    let mlp = job.model.view()?;
    let mut traces = vec![0.0; job.background.rows() * mlp.trace_len()];
    let refs = job.references(&mlp, &mut traces)?;
    let mut out = Sink::create(&args.out, &job.data.names)?;
    let mut progress = ByteProgress::default();
    let rows = out.explain_chunks(
        first,
        &mut data,
        MlpJob::BLOCK,
        |chunk| job.check_data(chunk),
        |chunk, rows| job.explain_rows_in(&mlp, &refs, chunk, rows),
        |read, len| progress.show(read, len),
    )?;
    drop(progress);
    out.finish()?;
    eprintln!(
        "explained {} rows x {} outputs of {} ({}, {} parameters) with {} -> {}",
        rows,
        job.model.outputs(),
        args.model.display(),
        job.model.layout,
        mlp.parameters(),
        args.method,
        args.out.display()
    );
    Ok(())
}
