//! `embex firmware check`: build each firmware application for each target, run it in QEMU, and
//! compare every record it wrote with the same run on the host, bit for bit.
//!
//! The work is [`crate::firmware::check`]'s (what it prints, the targets, the budgets); this
//! command holds the arguments.

use crate::firmware::{self, Target};
use clap::{Args, Subcommand};
use embex_io::error::Result;
use std::path::PathBuf;

/// `embex firmware ...`.
#[derive(Debug, Clone, Subcommand)]
pub enum FirmwareCommand {
    /// Build, run in QEMU, compare with the host, report sizes and costs.
    Check(CheckArgs),
}

/// Arguments of `embex firmware check`.
#[derive(Debug, Clone, Args)]
pub struct CheckArgs {
    /// The firmware workspace.
    #[arg(long, default_value_os_t = repo().join("firmware"))]
    pub firmware: PathBuf,
    /// The policy the firmware's `src/generated/model.rs` was generated from.
    #[arg(long, default_value_os_t = repo().join("fixtures/mlp/cartpole_ppo_small/model.safetensors"))]
    pub policy: PathBuf,
    /// The tree model the firmware's `src/generated/danger.rs` was generated from.
    #[arg(long, default_value_os_t = repo().join("fixtures/trees/cartpole_xgb/model.json"))]
    pub tree: PathBuf,
    /// The policy the firmware's `src/generated/lunar.rs` (the LunarLander application) was
    /// generated from.
    #[arg(long, default_value_os_t = repo().join("fixtures/mlp/lunarlander_dqn_trained/model.safetensors"))]
    pub lunar_policy: PathBuf,
    /// The two networks the firmware's `src/generated/layers_a.rs` and `layers_b.rs` (the
    /// activations application) were generated from.
    #[arg(long, num_args = 2, value_names = ["A", "B"], default_values_os_t = [
        repo().join("fixtures/onnx/mixed_leaky_silu_gelu_hardtanh/model.onnx"),
        repo().join("fixtures/onnx/mixed_elu_selu_gelu_tanh_softplus/model.onnx"),
    ])]
    pub layers: Vec<PathBuf>,
    /// Give up on QEMU after this many seconds.
    #[arg(long, default_value_t = 600)]
    pub timeout: u64,
    /// Keep QEMU's outputs (defmt log, frames) in this folder.
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// The targets to build, run and compare (the Cortex-M4F's line comes first, as before).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Target::ALL)]
    pub targets: Vec<Target>,
}

fn repo() -> PathBuf {
    embex_io::codegen::repo_root()
}

/// Runs a firmware command.
pub fn run(cmd: &FirmwareCommand) -> Result<()> {
    match cmd {
        FirmwareCommand::Check(args) => firmware::check(&firmware::Check {
            firmware: args.firmware.clone(),
            policy: args.policy.clone(),
            tree: args.tree.clone(),
            lunar_policy: args.lunar_policy.clone(),
            layers: [args.layers[0].clone(), args.layers[1].clone()],
            timeout: args.timeout,
            keep: args.keep.clone(),
            targets: args.targets.clone(),
        }),
    }
}
