//! `embex firmware check`: build the firmware for each target, run it in QEMU, and compare every
//! record it wrote with the same run on the host, bit for bit.
//!
//! The host runs the very loop the firmware runs (`embex_tasks::control::run_episode` over the
//! simulated devices, libm trigonometry, the same reservoir seed), with the policy loaded from
//! the safetensors file the firmware's compiled-in model was generated from; the generated
//! source is regenerated and compared first, so a stale `model.rs` is caught.
//!
//! Targets ([`Target`], `--targets`, all by default): the Cortex-M4F (`mps2-an386`), the
//! Cortex-M0 (`microbit`, soft float, 8 references to fit its 16 KiB of RAM) and RISC-V
//! (`riscv32imac`, `virt`, soft float). Their images are built one after the other and run in
//! QEMU side by side. Each counts instructions under `qemu -icount shift=0` (SysTick on
//! Cortex-M at 40 or 62.5 instructions per tick, `minstret` on RISC-V) and first times a loop of
//! 2,000,000 instructions; a reading off by more than 0.1% fails the check.
//!
//! Printed for the M4F: `records=<n> identical=<m> flash=<b> ram=<b> stack=<b>
//! insn_per_step=<n>`, where flash is every section the image loads (`.vector_table + .text +
//! .rodata + .data` on Cortex-M) and ram = .data + .bss + .uninit from the ELF, stack is the
//! high-water mark the device measured (painted stack), and insn_per_step the mean guest
//! instructions per explained step (act + DeepSHAP + exact Shapley + TreeSHAP + sentence and
//! frames). Then `parts app=cartpole ...` (mean instructions of each part of an explained step:
//! act, DeepSHAP, exact Shapley, TreeSHAP, sentences and frames), `step app=cartpole mean=<n>
//! max=<n>` (the whole explained step, mean and worst) and `budget app=cartpole ...` (the
//! limits, among them the 50 Hz loop's); then the same four lines for each other target, as
//! `app=cartpole target=<triple> ...`; then the triage application (`app=triage ...`, see
//! [`triage_check`]).

use clap::{Args, Subcommand};
use embex_core::background::Admission;
use embex_core::explain::Record;
use embex_core::shap::deep::DeepBackground;
use embex_io::codegen::mlp_to_rust;
use embex_io::error::{Error, Result};
use embex_io::frames::decode_stream;
use embex_io::mlp::load as load_mlp;
use embex_tasks::control::sim::{CartPolePlant, Rig};
use embex_tasks::control::{self, CARTPOLE_CHECK, Controller};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use wait_timeout::ChildExt;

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
    /// The policy the firmware's `src/model.rs` was generated from.
    #[arg(long, default_value_os_t = repo().join("fixtures/mlp/cartpole_ppo_small/model.safetensors"))]
    pub policy: PathBuf,
    /// The tree model the firmware's `src/danger.rs` was generated from.
    #[arg(long, default_value_os_t = repo().join("fixtures/trees/cartpole_xgb/model.json"))]
    pub tree: PathBuf,
    /// The policy the firmware's `src/lunar.rs` (the LunarLander application) was generated from.
    #[arg(long, default_value_os_t = repo().join("fixtures/mlp/lunarlander_dqn_trained/model.safetensors"))]
    pub lunar_policy: PathBuf,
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

/// A target the CartPole application is built for, with the QEMU machine it runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// Cortex-M4F (`thumbv7em-none-eabihf`), QEMU `mps2-an386`; also the triage application
    /// and DeepSHAP's buffer-size sweep.
    M4f,
    /// Cortex-M0 (`thumbv6m-none-eabi`, no FPU), QEMU `microbit` (16 KiB of RAM: 8 references).
    M0,
    /// RISC-V (`riscv32imac-unknown-none-elf`, no FPU; the ESP32-C3 class), QEMU `virt`.
    Riscv32,
}

impl std::fmt::Display for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Target::M4f => "m4f",
            Target::M0 => "m0",
            Target::Riscv32 => "riscv32",
        })
    }
}

impl Target {
    /// Every target, in the order they are reported.
    pub const ALL: [Target; 3] = [Target::M4f, Target::M0, Target::Riscv32];

    /// The Rust target triple.
    pub fn triple(self) -> &'static str {
        match self {
            Target::M4f => "thumbv7em-none-eabihf",
            Target::M0 => "thumbv6m-none-eabi",
            Target::Riscv32 => "riscv32imac-unknown-none-elf",
        }
    }

    /// The QEMU program, its machine arguments, and the Debian package that has it.
    pub fn qemu(self) -> (&'static str, &'static [&'static str], &'static str) {
        match self {
            Target::M4f => {
                ("qemu-system-arm", &["-machine", "mps2-an386", "-cpu", "cortex-m4"], "qemu-system-arm")
            }
            Target::M0 => ("qemu-system-arm", &["-machine", "microbit"], "qemu-system-arm"),
            Target::Riscv32 => {
                ("qemu-system-riscv32", &["-machine", "virt", "-bios", "none"], "qemu-system-misc")
            }
        }
    }

    /// The check run the image makes (the firmware picks the same one for its target).
    pub fn check_run(self) -> control::CheckRun {
        match self {
            Target::M0 => control::CARTPOLE_CHECK_SMALL,
            Target::M4f | Target::Riscv32 => CARTPOLE_CHECK,
        }
    }

    /// The CartPole application's budgets on this target.
    pub fn budget(self) -> Budget {
        match self {
            Target::M4f => BUDGET,
            Target::M0 => M0_BUDGET,
            Target::Riscv32 => RISCV_BUDGET,
        }
    }
}

fn repo() -> PathBuf {
    embex_io::codegen::repo_root()
}

/// Runs a firmware command.
pub fn run(cmd: &FirmwareCommand) -> Result<()> {
    match cmd {
        FirmwareCommand::Check(args) => check(args),
    }
}

/// The CartPole application's budgets, those of a small Cortex-M4F part (64 KiB flash, 40 KiB
/// RAM: 32 KiB of static data and an 8 KiB stack). `firmware/memory-cartpole.x` gives the linker the
/// flash length; static RAM, the stack and the instructions are checked here, naming the figure
/// that is over. The whole explained step (act, DeepSHAP, exact Shapley, TreeSHAP, sentence and
/// frames) must fit CartPole's 50 Hz loop on a 168 MHz part at one instruction per cycle:
/// 3,360,000 instructions at worst, 3,000,000 on average; the action and its DeepSHAP
/// explanation within a tenth of it (300,000 at worst), so a step can be acted on and explained
/// early and the exact values follow.
pub const BUDGET: Budget = Budget {
    flash: 64 * 1024,
    ram: 32 * 1024,
    stack: 8 * 1024,
    insn: 300_000,
    insn_what: "act + DeepSHAP worst step",
    step: Some(StepBudget { mean: 3_000_000, max: 3_360_000 }),
};

/// The Cortex-M0 image's budgets: the microbit's nRF51 (256 KiB of flash, 16 KiB of RAM), its
/// RAM split into 10 KiB of static data and a 6 KiB stack (cortex-m-rt puts the stack at the
/// top of RAM, growing towards the static data, so the two must add up to 16 KiB at most). No
/// instruction budget: soft-float explanation does not fit a 50 Hz loop on an M0
/// (`docs/firmware.md` says how far it is).
pub const M0_BUDGET: Budget = Budget {
    flash: 256 * 1024,
    ram: 10 * 1024,
    stack: 6 * 1024,
    insn: u64::MAX,
    insn_what: "act + DeepSHAP worst step",
    step: None,
};

/// The RISC-V image's budgets: the regions of `firmware/memory-riscv.x` (256 KiB for code and
/// read-only data, 64 KiB of static data, a 16 KiB stack), well inside an ESP32-C3-class part
/// (4 MiB of flash, 400 KiB of SRAM). No instruction budget, as on the M0.
pub const RISCV_BUDGET: Budget = Budget {
    flash: 256 * 1024,
    ram: 64 * 1024,
    stack: 16 * 1024,
    insn: u64::MAX,
    insn_what: "act + DeepSHAP worst step",
    step: None,
};

/// The LunarLander application's budgets (`--features lunar`): a 512 KiB-flash / 128 KiB-RAM
/// Cortex-M4F part (the STM32F411 class, `firmware/memory-lunar.x`), 96 KiB of static data and
/// a 16 KiB stack; act + DeepSHAP of the worst step within LunarLander's 50 Hz frame on a
/// 168 MHz core at one instruction per cycle.
pub const LUNAR_BUDGET: Budget = Budget {
    flash: 512 * 1024,
    ram: 96 * 1024,
    stack: 16 * 1024,
    insn: 3_360_000,
    insn_what: "act + DeepSHAP worst step",
    step: None,
};

/// The exploration application's budgets (`--features explore`): a 256 KiB-flash / 64 KiB-RAM
/// Cortex-M4F part (`firmware/memory-explore.x`), 32 KiB of static data, a 16 KiB stack, and
/// every decision (its planning and the moves and looks since the last one) within 10 ms of a
/// 168 MHz core at one instruction per cycle.
pub const EXPLORE_BUDGET: Budget = Budget {
    flash: 256 * 1024,
    ram: 32 * 1024,
    stack: 16 * 1024,
    insn: 1_680_000,
    insn_what: "worst decision",
    step: None,
};

/// The triage application's budgets (`--features triage`): a 256 KiB-flash Cortex-M4F part
/// (`firmware/memory-triage.x`), 32 KiB of static data, a 16 KiB stack, and for the worst
/// mission second (both labels predicted, explained and said) half a second of a 168 MHz core
/// at one instruction per cycle: the models run once per mission second, and the other half
/// is the rest of the device's work.
pub const TRIAGE_BUDGET: Budget = Budget {
    flash: 256 * 1024,
    ram: 32 * 1024,
    stack: 16 * 1024,
    insn: 84_000_000,
    insn_what: "worst mission second (both labels)",
    step: None,
};

/// Limits one firmware application must stay within.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    /// Bytes of flash: `.vector_table + .text + .rodata + .data`.
    pub flash: u64,
    /// Bytes of static RAM: `.data + .bss + .uninit`.
    pub ram: u64,
    /// Bytes of stack, high-water mark.
    pub stack: u64,
    /// Guest instructions of the budgeted part of a step (CartPole: act + DeepSHAP over the
    /// reference buffer, worst step).
    pub insn: u64,
    /// What `insn` counts, as error messages name it.
    pub insn_what: &'static str,
    /// Instructions of the whole explained control step, if the application has a loop rate.
    pub step: Option<StepBudget>,
}

/// The whole explained step's instructions: mean over the episode and worst step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepBudget {
    /// Mean instructions per explained step.
    pub mean: u64,
    /// The worst explained step.
    pub max: u64,
}

impl Budget {
    /// The budget as one line: `flash=<B> ram=<B> stack=<B> insn=<n> (<what insn counts>)`
    /// and, with a step budget, `step_mean=<n> step_max=<n>`.
    pub fn line(&self) -> String {
        let step = self.step.map_or(String::new(), |s| format!(" step_mean={} step_max={}", s.mean, s.max));
        let insn = if self.insn == u64::MAX {
            String::new()
        } else {
            format!(" insn={} ({})", self.insn, self.insn_what)
        };
        format!("flash={} ram={} stack={}{insn}{step}", self.flash, self.ram, self.stack)
    }

    /// One line per figure over its budget (empty when all fit); `step` is the measured
    /// (mean, worst) of the whole explained step, checked when the budget has one.
    pub fn over(&self, flash: u64, ram: u64, stack: u64, insn: u64, step: (u64, u64)) -> Vec<String> {
        let (mean_max, worst_max) = self.step.map_or((u64::MAX, u64::MAX), |s| (s.mean, s.max));
        [
            ("flash", flash, self.flash, "B"),
            ("static RAM", ram, self.ram, "B"),
            ("stack high-water mark", stack, self.stack, "B"),
            (self.insn_what, insn, self.insn, "instructions"),
            ("the mean explained step", step.0, mean_max, "instructions"),
            ("the worst explained step", step.1, worst_max, "instructions"),
        ]
        .into_iter()
        .filter(|(_, have, max, _)| have > max)
        .map(|(what, have, max, unit)| format!("{what} is {have} {unit}, over the budget of {max} {unit}"))
        .collect()
    }
}

/// What the device reported.
#[derive(Debug, Default)]
struct DeviceStats {
    stack: u64,
    insn_per_step: u64,
    insn_step_max: u64,
    insn_act_deepshap_max: u64,
    insn_deepshap_max: u64,
    dropped: u64,
    /// Mean instructions per explained step, per part (`act`, `deepshap`, `exact`, `treeshap`,
    /// `sentence_frames`), in the order they run.
    parts: Vec<(String, u64)>,
    /// The counter's reading of a loop of 2,000,000 instructions.
    calibration: u64,
}

/// Instructions of the firmware's calibration loop (`board::calibrate`).
const CALIBRATION: u64 = embex_tasks::control::CALIBRATION_INSTRUCTIONS as u64;

fn check(args: &CheckArgs) -> Result<()> {
    let mut targets = args.targets.clone();
    targets.sort_by_key(|t| Target::ALL.iter().position(|a| a == t));
    targets.dedup();
    check_tools(&targets)?;
    let (model, tree) = check_models(args)?;
    let tmp =
        tempfile::tempdir().map_err(|e| Error::usage(format!("cannot make a temporary folder: {e}")))?;
    let work = args.keep.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    std::fs::create_dir_all(&work).map_err(|e| Error::file(&work, e))?;

    // Every image first (cargo builds one target at a time), then all of them in QEMU side by
    // side while the host makes the same runs.
    let mut images = Vec::new();
    for &target in &targets {
        eprintln!("building the firmware for {} ({})", target.triple(), args.firmware.display());
        let elf = build_firmware(&args.firmware, target, &[])?;
        let sizes = elf_sizes(&elf)?;
        let dir = if target == Target::M4f { work.clone() } else { work.join(target.to_string()) };
        std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
        images.push((target, elf, dir, sizes));
    }
    let (devices, hosts) = std::thread::scope(|scope| {
        let runs: Vec<_> = images
            .iter()
            .map(|(target, elf, dir, _)| scope.spawn(move || run_device(*target, elf, dir, args.timeout)))
            .collect();
        // The host's runs, one per distinct check run (the M0's keeps 8 references).
        let mut hosts: Vec<(control::CheckRun, Result<Vec<Record>>)> = Vec::new();
        for &target in &targets {
            let run = target.check_run();
            if !hosts.iter().any(|(r, _)| *r == run) {
                eprintln!("running the same episode on the host ({} references)", run.refs);
                hosts.push((run, host_run(&model, &tree, run)));
            }
        }
        let devices: Vec<Result<(DeviceStats, embex_io::frames::Decoded)>> = runs
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(Error::usage("the QEMU thread panicked"))))
            .collect();
        (devices, hosts)
    });

    let mut failures: Vec<Error> = Vec::new();
    for ((target, elf, dir, (flash, ram)), device) in images.iter().zip(devices) {
        let host = match hosts.iter().find(|(r, _)| *r == target.check_run()) {
            Some((_, Ok(h))) => h,
            Some((_, Err(e))) => return Err(Error::file(&model.path, e.to_string())),
            None => return Err(Error::usage("no host run for a target")),
        };
        match device.and_then(|(stats, frames)| {
            report_target(*target, elf, dir, (*flash, *ram), &stats, &frames, host)
        }) {
            Ok(()) => {}
            Err(e) => failures.push(e),
        }
    }
    if targets.contains(&Target::M4f) {
        if let Err(e) = triage_check(args, &work) {
            failures.push(e);
        }
        if let Err(e) = lunar_check(args, &work) {
            failures.push(e);
        }
        if let Err(e) = explore_check(args, &work) {
            failures.push(e);
        }
        refs_sweep(args, &work)?;
    }
    let mut failures = failures.into_iter();
    match failures.next() {
        None => Ok(()),
        Some(first) => {
            for other in failures {
                eprintln!("also: {other}");
            }
            Err(first)
        }
    }
}

/// Prints one target's lines (the Cortex-M4F's as `records=...` first, the others as
/// `app=cartpole target=<triple> ...`); fails on a record that differs from the host's, a
/// counter that misreads the calibration loop, or a budget.
fn report_target(
    target: Target,
    elf: &Path,
    dir: &Path,
    (flash, ram): (u64, u64),
    stats: &DeviceStats,
    device: &embex_io::frames::Decoded,
    host: &[Record],
) -> Result<()> {
    let records = host.len();
    let (identical, first_difference) = compare_records(host, device);
    let figures = format!(
        "records={records} identical={identical} flash={flash} ram={ram} stack={} insn_per_step={}",
        stats.stack, stats.insn_per_step
    );
    let (app, lead) = match target {
        Target::M4f => ("app=cartpole".to_string(), figures),
        _ => {
            let app = format!("app=cartpole target={}", target.triple());
            (app.clone(), format!("{app} {figures}"))
        }
    };
    println!("{lead}");
    let parts: Vec<String> = stats.parts.iter().map(|(k, v)| format!("{k}={v}")).collect();
    println!("parts {app} (mean instructions per explained step): {}", parts.join(" "));
    println!("step {app} mean={} max={}", stats.insn_per_step, stats.insn_step_max);
    let budget = target.budget();
    println!("budget {app} {}", budget.line());
    let (qemu, machine, _) = target.qemu();
    eprintln!(
        "{} ({qemu} {}): {} records ({} damaged frames, {} missing, {} dropped on the device); act+DeepSHAP max {} insn, DeepSHAP max {} insn over {} references; calibration loop {} of {CALIBRATION} instructions",
        target.triple(),
        machine.join(" "),
        device.records.len(),
        device.damaged.len(),
        device.missing.len(),
        stats.dropped,
        stats.insn_act_deepshap_max,
        stats.insn_deepshap_max,
        target.check_run().refs,
        stats.calibration,
    );
    if let Some(first) = first_difference {
        return Err(Error::file(
            dir.join("embex-frames.bin"),
            format!("record {first} differs between the device ({}) and the host", target.triple()),
        ));
    }
    // Within 0.1%: the calling sequence adds a few instructions, a timer tick is up to 62.5.
    if stats.calibration.abs_diff(CALIBRATION) > CALIBRATION / 1000 {
        return Err(Error::file(
            dir.join("embex-stats.txt"),
            format!(
                "the instruction counter read {} for a loop of {CALIBRATION} instructions on {}: its instructions-per-tick figure is wrong",
                stats.calibration,
                target.triple()
            ),
        ));
    }
    let step = (stats.insn_per_step, stats.insn_step_max);
    let over = budget.over(flash, ram, stats.stack, stats.insn_act_deepshap_max, step);
    if !over.is_empty() {
        return Err(Error::file(elf, format!("{}: {}", target.triple(), over.join("; "))));
    }
    Ok(())
}

/// The triage application (`--features triage`): builds it, writes the recorded mission it
/// reads, runs it in QEMU, compares every record with the host's (the same core functions on
/// the same rows) and prints its line; fails on a differing record or a budget.
fn triage_check(args: &CheckArgs, work: &Path) -> Result<()> {
    use crate::demos::triage as demo;
    use crate::sim::triage::features;
    let models = demo::Models::shipped()?;
    for (l, file) in [(0, "next_victim.rs"), (1, "knowledge.rs")] {
        let model = &models.primary(l).tree;
        let source = args.firmware.join("src").join(file);
        check_generated(&source, &embex_io::codegen::trees_to_rust(model), &model.path)?;
    }
    eprintln!("building the triage application (--features triage)");
    let elf = build_firmware(&args.firmware, Target::M4f, &["--features", "triage"])?;
    let (flash, ram) = elf_sizes(&elf)?;
    let dir = work.join("triage");
    std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
    // The recorded mission: the demo's first test mission (seed 2, mission 0), every second.
    let mission = &features::missions(demo::SEED, 1)[0];
    let rows = features::rows(0, mission);
    let input: Vec<u8> = rows.iter().flat_map(|r| r.x.iter().flat_map(|v| v.to_le_bytes())).collect();
    let input_path = dir.join("embex-triage-input.bin");
    std::fs::write(&input_path, &input).map_err(|e| Error::file(&input_path, e))?;
    let log = run_qemu(Target::M4f, &elf, &dir, args.timeout)?;
    keep_log(&elf, &dir, &log)?;
    let (stats, frames_path, device) = AppOutput::read(&dir, "triage", "the triage application")?;
    let field = |key: &str| stats.field(key);
    // The host: the same rows through the same core functions (`triage::predict`, TreeSHAP,
    // `triage::record`), in the device's order (per second: next victim, then knowledge).
    let shap = embex_core::trees::shap::TreeShap::new();
    let views = [models.primary(0).tree.view()?, models.primary(1).tree.view()?];
    let mut host = Vec::with_capacity(rows.len() * 2);
    for (second, row) in rows.iter().enumerate() {
        for (l, view) in views.iter().enumerate() {
            host.push(demo::explain(&shap, models.primary(l), view, second as u32, &row.x)?.record);
        }
    }
    let (identical, first_difference) = compare_records(&host, &device);
    let stack = field("stack")?;
    let (per_step, step_max, per_prediction) =
        (field("insn_per_step")?, field("insn_step_max")?, field("insn_per_prediction")?);
    println!(
        "app=triage target=thumbv7em-none-eabihf records={} identical={identical} flash={flash} ram={ram} stack={stack} insn_per_step={per_step}",
        host.len()
    );
    println!("budget app=triage {}", TRIAGE_BUDGET.line());
    eprintln!(
        "triage: {} mission seconds, 2 predictions each; instructions per prediction (predict + TreeSHAP + sentence + frame) {per_prediction}, worst second {step_max}",
        rows.len()
    );
    if let Some(first) = first_difference {
        return Err(Error::file(
            &frames_path,
            format!("triage record {first} differs between the device and the host"),
        ));
    }
    let over = TRIAGE_BUDGET.over(flash, ram, stack, step_max, (per_step, step_max));
    if !over.is_empty() {
        return Err(Error::file(&elf, over.join("; ")));
    }
    Ok(())
}

/// The LunarLander application (`--features lunar`): the host plays [`control::LUNAR_CHECK`]'s
/// episodes in Box2D with the trained DQN and writes their observations; the device fills its
/// reservoir from the warm-up states and explains every state of the last episode with DeepSHAP;
/// the host makes the same calls (`Controller::act_explain_deep`) on the same states, and every
/// record is compared. Prints `app=lunarlander target=thumbv7em-none-eabihf records=...`.
#[cfg(feature = "lunarlander")]
fn lunar_check(args: &CheckArgs, work: &Path) -> Result<()> {
    use crate::sim::env::EnvId;
    use crate::sim::task::Task;
    let model = load_mlp(&args.lunar_policy, None)?;
    let source = args.firmware.join("src/lunar.rs");
    check_generated(
        &source,
        &mlp_to_rust(&model, &embex_io::codegen::source_label(&args.lunar_policy)),
        &args.lunar_policy,
    )?;
    let policy = model.view()?;
    let task = Task::new(EnvId::LunarLanderV3)?;
    task.check_policy(&policy, &args.lunar_policy)?;
    let run = control::LUNAR_CHECK;
    let mut warmup: Vec<[f32; 8]> = Vec::new();
    let mut returns = Vec::new();
    for i in 0..run.warmup_episodes {
        let e = task.episode(&policy, u64::from(run.warmup_seed + i), |obs, _, _| {
            warmup.push(<[f32; 8]>::try_from(obs).unwrap_or([f32::NAN; 8]));
        })?;
        returns.push(e.ret);
    }
    let mut explained: Vec<[f32; 8]> = Vec::new();
    let episode = task.episode(&policy, u64::from(run.explain_seed), |obs, _, _| {
        explained.push(<[f32; 8]>::try_from(obs).unwrap_or([f32::NAN; 8]));
    })?;
    explained.truncate(run.max_steps as usize);
    eprintln!(
        "LunarLander: {} warm-up states (returns {}), an explained episode of {} steps (return {:.1})",
        warmup.len(),
        returns.iter().map(|r| format!("{r:.1}")).collect::<Vec<_>>().join(", "),
        explained.len(),
        episode.ret
    );
    let dir = work.join("lunar");
    std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
    let mut input = u32::try_from(warmup.len()).map_err(Error::usage)?.to_le_bytes().to_vec();
    input.extend(warmup.iter().chain(&explained).flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes())));
    let input_path = dir.join("embex-lunar-input.bin");
    std::fs::write(&input_path, &input).map_err(|e| Error::file(&input_path, e))?;

    eprintln!("building the LunarLander application (--features lunar)");
    let elf = build_firmware(&args.firmware, Target::M4f, &["--features", "lunar"])?;
    let (flash, ram) = elf_sizes(&elf)?;
    let log = run_qemu(Target::M4f, &elf, &dir, args.timeout)?;
    keep_log(&elf, &dir, &log)?;

    // The host: the same calls on the same states.
    const F: usize = 8;
    let mut inputs = vec![0.0; run.refs * F];
    let mut traces = vec![0.0; run.refs * policy.trace_len()];
    let background =
        DeepBackground::new(&policy, &mut inputs, &mut traces, Admission::Reservoir, run.reservoir_seed)
            .map_err(|e| Error::file(&model.path, e))?;
    let mut scratch = vec![0.0; embex_core::shap::deep::scratch_len(&policy)];
    let mut ctl: Controller<'_, '_, F> =
        Controller::deep_only(policy, background, &mut scratch).map_err(|e| Error::file(&model.path, e))?;
    for state in &warmup {
        ctl.observe(*state).map_err(|e| Error::file(&model.path, e))?;
    }
    let mut outputs = [0f32; 4];
    let mut host = Vec::with_capacity(explained.len());
    for (step, state) in explained.iter().enumerate() {
        let step = u32::try_from(step).map_err(Error::usage)?;
        let done = ctl
            .act_explain_deep(step, state, &mut outputs, &mut |_| {})
            .map_err(|e| Error::file(&model.path, e))?;
        host.extend(done.record);
    }

    let (stats, frames_path, device) = AppOutput::read(&dir, "lunar", "the LunarLander application")?;
    let field = |key: &str| stats.field(key);
    let (identical, first_difference) = compare_records(&host, &device);
    let (stack, per_step, step_max) = (field("stack")?, field("insn_per_step")?, field("insn_step_max")?);
    let act_deep_max = field("insn_act_deepshap_max")?;
    println!(
        "app=lunarlander target=thumbv7em-none-eabihf records={} identical={identical} flash={flash} ram={ram} stack={stack} insn_per_step={per_step}",
        host.len()
    );
    println!(
        "parts app=lunarlander (mean instructions per explained step): act={} deepshap={}",
        field("insn_act")?,
        field("insn_deepshap")?
    );
    println!("step app=lunarlander mean={per_step} max={step_max}");
    println!("budget app=lunarlander {}", LUNAR_BUDGET.line());
    let calibration = field("calibration")?;
    eprintln!(
        "lunarlander: {} records ({} on the device, {} faults); act+DeepSHAP max {act_deep_max} insn over {} references; calibration loop {calibration} of {CALIBRATION}",
        host.len(),
        device.records.len(),
        field("faults")?,
        field("refs")?
    );
    if host.is_empty() {
        return Err(Error::file(&input_path, "the recorded LunarLander episode has no step to explain"));
    }
    if let Some(first) = first_difference {
        return Err(Error::file(
            &frames_path,
            format!("LunarLander record {first} differs between the device and the host"),
        ));
    }
    stats.check_calibration(calibration)?;
    let over = LUNAR_BUDGET.over(flash, ram, stack, act_deep_max, (per_step, step_max));
    if !over.is_empty() {
        return Err(Error::file(&elf, over.join("; ")));
    }
    Ok(())
}

/// Without LunarLander (Box2D) in this build, the LunarLander application cannot be fed.
#[cfg(not(feature = "lunarlander"))]
fn lunar_check(_args: &CheckArgs, _work: &Path) -> Result<()> {
    Err(Error::usage(
        "the LunarLander application needs LunarLander-v3's physics: build embex with its default features (lunarlander)",
    ))
}

/// Each target's QEMU is on PATH, or an error that says how to install it. (defmt-print, which
/// turns the firmware's defmt log into text, is optional: the check reads what it needs from
/// files the firmware writes.)
fn check_tools(targets: &[Target]) -> Result<()> {
    for target in targets {
        let (qemu, _, package) = target.qemu();
        if which(qemu).is_none() {
            return Err(Error::usage(format!(
                "{qemu} not found (runs the {} image); install it with: apt-get install {package}",
                target.triple()
            )));
        }
    }
    Ok(())
}

/// The model files, after checking that the firmware's compiled-in sources were generated
/// from them.
fn check_models(args: &CheckArgs) -> Result<(embex_io::mlp::MlpModel, embex_io::trees::TreeModel)> {
    let model = load_mlp(&args.policy, None)?;
    let policy_rs = mlp_to_rust(&model, &embex_io::codegen::source_label(&args.policy));
    check_generated(&args.firmware.join("src/model.rs"), &policy_rs, &args.policy)?;
    let tree = embex_io::trees::load(&args.tree, None)?;
    check_generated(
        &args.firmware.join("src/danger.rs"),
        &embex_io::codegen::trees_to_rust(&tree),
        &args.tree,
    )?;
    Ok((model, tree))
}

/// Boots `elf` in QEMU with `work` as its folder; returns the stats line and the decoded frames.
fn run_device(
    target: Target,
    elf: &Path,
    work: &Path,
    timeout: u64,
) -> Result<(DeviceStats, embex_io::frames::Decoded)> {
    let (qemu, machine, _) = target.qemu();
    eprintln!("running the {} image in {qemu} ({}, -icount shift=0)", target.triple(), machine.join(" "));
    let log = run_qemu(target, elf, work, timeout)?;
    let text = keep_log(elf, work, &log)?;
    let stats_path = work.join("embex-stats.txt");
    let stats = std::fs::read_to_string(&stats_path).ok().and_then(|s| parse_stats(&s)).ok_or_else(|| {
        let last: Vec<&str> = text.as_deref().unwrap_or("").lines().rev().take(3).collect();
        Error::file(
            &stats_path,
            format!("the firmware did not write its stats; last lines of its log: {}", last.join(" | ")),
        )
    })?;
    let frames_path = work.join("embex-frames.bin");
    let bytes =
        std::fs::read(&frames_path).map_err(|e| Error::file(&frames_path, format!("cannot read: {e}")))?;
    Ok((stats, decode_stream(&bytes)))
}

/// DeepSHAP's cost per buffer size, from the 64-reference build; leaves the main image in place.
fn refs_sweep(args: &CheckArgs, work: &Path) -> Result<()> {
    let sweep_elf = build_firmware(&args.firmware, Target::M4f, &["--features", "refs-sweep"])?;
    let sweep_dir = work.join("refs-sweep");
    std::fs::create_dir_all(&sweep_dir).map_err(|e| Error::file(&sweep_dir, e))?;
    keep_log(&sweep_elf, &sweep_dir, &run_qemu(Target::M4f, &sweep_elf, &sweep_dir, args.timeout)?)?;
    let sweep_path = sweep_dir.join("embex-sweep.txt");
    let sweep_text = std::fs::read_to_string(&sweep_path)
        .map_err(|e| Error::file(&sweep_path, format!("the firmware did not write its sweep: {e}")))?;
    let sweep: Vec<String> = sweep_text
        .lines()
        .filter_map(|l| {
            let rest = l.split("sweep refs=").nth(1)?;
            let (n, insn) = rest.split_once(" insn_deepshap=")?;
            Some(format!("refs{}={}", n.trim(), insn.trim()))
        })
        .collect();
    eprintln!("DeepSHAP alone, instructions per explanation: {}", sweep.join(" "));
    build_firmware(&args.firmware, Target::M4f, &[])?;
    Ok(())
}

/// Fails unless `generated` holds `expected`, the source `embex convert` makes from `source`.
fn check_generated(generated: &Path, expected: &str, source: &Path) -> Result<()> {
    let actual = std::fs::read_to_string(generated)
        .map_err(|e| Error::file(generated, format!("cannot read: {e}")))?;
    if actual == expected {
        return Ok(());
    }
    Err(Error::file(
        generated,
        format!(
            "not generated from {}: run embex convert --model {} --rust {}",
            source.display(),
            embex_io::codegen::source_label(source),
            generated.display()
        ),
    ))
}

/// `cargo build --release --target <triple>` in the firmware workspace; returns the ELF's path.
fn build_firmware(dir: &Path, target: Target, extra: &[&str]) -> Result<PathBuf> {
    let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["build", "--release", "--quiet", "--target", target.triple()])
        .args(extra)
        .current_dir(dir)
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .map_err(|e| Error::usage(format!("cannot run cargo: {e}")))?;
    if !status.success() {
        return Err(Error::file(
            dir,
            format!(
                "firmware build for {} failed (a panic path left in the image fails the link; a missing target: rustup target add {})",
                target.triple(),
                target.triple()
            ),
        ));
    }
    Ok(dir.join("target").join(target.triple()).join("release/embex-firmware"))
}

/// How many of the host's records the device wrote identically (numbered as the host's, the
/// same bits), and the first record that differs or is missing, unless every one matched and
/// the device wrote no more.
/// The exploration application (`--features explore`): the device explores the maps of
/// [`explore::CHECK_EPISODES`] with NFBE and frames every decision; the host runs the same
/// episodes and every record is compared, then the coverage. Prints `app=explore
/// target=thumbv7em-none-eabihf records=...` (`insn_per_step` is per decision).
fn explore_check(args: &CheckArgs, work: &Path) -> Result<()> {
    use embex_tasks::nav::explore::{self, CHECK_EPISODES, Config, Nearest, RECORD_WORDS};
    let dir = work.join("explore");
    std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
    eprintln!("building the exploration application (--features explore)");
    let elf = build_firmware(&args.firmware, Target::M4f, &["--features", "explore"])?;
    let (flash, ram) = elf_sizes(&elf)?;
    let log = run_qemu(Target::M4f, &elf, &dir, args.timeout)?;
    keep_log(&elf, &dir, &log)?;

    let mut host = Vec::new();
    let (mut seen, mut reachable) = (0u64, 0u64);
    let mut planner = Box::new(explore::planner());
    for (episode, &(seed, gamma)) in CHECK_EPISODES.iter().enumerate() {
        let e =
            explore::run(&explore::layout(seed, gamma), &Config::HUMAN, &mut Nearest, &mut planner, |d| {
                host.push(d.record(episode as u16))
            })
            .map_err(|e| Error::usage(format!("exploration episode {episode} on the host: {e}")))?;
        seen += u64::from(e.seen_free);
        reachable += u64::from(e.reachable_free);
    }

    let (stats, frames_path, bytes) = AppOutput::read_raw(&dir, "explore", "the exploration application")?;
    let mut scratch = [0u8; embex_core::explain::frame::MAX_FRAME];
    let device: Vec<Option<(u32, explore::Record)>> = bytes
        .split(|b| *b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (seq, words) =
                embex_core::explain::frame::decode_words::<RECORD_WORDS>(p, &mut scratch).ok()?;
            Some((seq, explore::Record::from_words(&words)?))
        })
        .collect();
    let matches = |i: usize, h: &explore::Record| {
        device.get(i).is_some_and(|d| d.is_some_and(|(seq, r)| seq as usize == i && r == *h))
    };
    let identical = host.iter().enumerate().filter(|(i, h)| matches(*i, h)).count();
    let field = |key: &str| stats.field(key);
    let (stack, per_decision, decision_max) =
        (field("stack")?, field("insn_per_decision")?, field("insn_decision_max")?);
    println!(
        "app=explore target=thumbv7em-none-eabihf records={} identical={identical} flash={flash} ram={ram} stack={stack} insn_per_step={per_decision}",
        host.len()
    );
    println!("step app=explore mean={per_decision} max={decision_max}");
    println!("budget app=explore {}", EXPLORE_BUDGET.line());
    let (dev_seen, dev_reachable) = (field("seen_free")?, field("reachable_free")?);
    let calibration = field("calibration")?;
    eprintln!(
        "explore: {} decisions over {} episodes ({} on the device); coverage {dev_seen} of {dev_reachable} reachable free cells on the device, {seen} of {reachable} on the host; calibration loop {calibration} of {CALIBRATION}",
        host.len(),
        CHECK_EPISODES.len(),
        device.len()
    );
    if identical != host.len() || device.len() != host.len() {
        let first = host.iter().enumerate().position(|(i, h)| !matches(i, h)).unwrap_or(host.len());
        return Err(Error::file(
            &frames_path,
            format!(
                "exploration record {first} differs between the device and the host ({identical} of {} identical, {} on the device)",
                host.len(),
                device.len()
            ),
        ));
    }
    if (dev_seen, dev_reachable) != (seen, reachable) {
        return Err(Error::file(
            &stats.path,
            format!(
                "the device saw {dev_seen} of {dev_reachable} free cells, the host {seen} of {reachable}"
            ),
        ));
    }
    stats.check_calibration(calibration)?;
    let over = EXPLORE_BUDGET.over(flash, ram, stack, decision_max, (0, 0));
    if !over.is_empty() {
        return Err(Error::file(&elf, over.join("; ")));
    }
    Ok(())
}

fn compare_records(host: &[Record], device: &embex_io::frames::Decoded) -> (usize, Option<usize>) {
    let matches = |i: usize, h: &Record| {
        device.records.get(i).is_some_and(|(seq, d)| *seq as usize == i && same_bits(d, h))
    };
    let identical = host.iter().enumerate().filter(|(i, h)| matches(*i, h)).count();
    if identical == host.len() && device.records.len() == host.len() {
        return (identical, None);
    }
    let first = host.iter().enumerate().position(|(i, h)| !matches(i, h)).unwrap_or(host.len());
    (identical, Some(first))
}

/// An application's stats file (`embex-<app>-stats.txt`, `key=value` fields).
struct AppOutput {
    path: PathBuf,
    text: String,
}

impl AppOutput {
    /// The stats, the frames' path and the decoded frames (`embex-<app>-frames.bin`) that the
    /// application (`what`, for the error) left in `dir`.
    fn read(dir: &Path, app: &str, what: &str) -> Result<(AppOutput, PathBuf, embex_io::frames::Decoded)> {
        let (stats, frames, bytes) = AppOutput::read_raw(dir, app, what)?;
        Ok((stats, frames, decode_stream(&bytes)))
    }

    /// [`read`](Self::read) with the frames' bytes undecoded.
    fn read_raw(dir: &Path, app: &str, what: &str) -> Result<(AppOutput, PathBuf, Vec<u8>)> {
        let path = dir.join(format!("embex-{app}-stats.txt"));
        let text = std::fs::read_to_string(&path)
            .map_err(|e| Error::file(&path, format!("{what} did not write its stats: {e}")))?;
        let frames = dir.join(format!("embex-{app}-frames.bin"));
        let bytes = std::fs::read(&frames).map_err(|e| Error::file(&frames, format!("not readable: {e}")))?;
        Ok((AppOutput { path, text }, frames, bytes))
    }

    /// An error naming this file when the counter's reading of the calibration loop is not
    /// within 0.1% of [`CALIBRATION`].
    fn check_calibration(&self, calibration: u64) -> Result<()> {
        if calibration.abs_diff(CALIBRATION) > CALIBRATION / 1000 {
            return Err(Error::file(
                &self.path,
                format!(
                    "the instruction counter read {calibration} for a loop of {CALIBRATION} instructions"
                ),
            ));
        }
        Ok(())
    }

    /// Field `key`, or an error naming the file.
    fn field(&self, key: &str) -> Result<u64> {
        self.text
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
            .ok_or_else(|| Error::file(&self.path, format!("no {key}=<number>")))
    }
}

fn same_bits(a: &Record, b: &Record) -> bool {
    match (postcard::to_allocvec(a), postcard::to_allocvec(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

fn which(tool: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|d| d.join(tool))
        .find(|p| p.is_file())
}

/// Flash and static RAM from the ELF's sections: flash is every allocated section the image
/// loads (code, read-only data, `.data`'s initial values; on Cortex-M `.vector_table + .text +
/// .rodata + .data`), static RAM every writable one (`.data`, `.bss`, `.uninit`), leaving out
/// the stack and heap regions riscv-rt describes as sections.
fn elf_sizes(elf: &Path) -> Result<(u64, u64)> {
    use object::{Object, ObjectSection, SectionFlags, SectionKind, elf};
    let data = std::fs::read(elf).map_err(|e| Error::file(elf, format!("not readable: {e}")))?;
    let file = object::File::parse(&*data).map_err(|e| Error::file(elf, format!("not an ELF file: {e}")))?;
    let (mut flash, mut ram) = (0, 0);
    for section in file.sections() {
        let SectionFlags::Elf { sh_flags } = section.flags() else { continue };
        if sh_flags & u64::from(elf::SHF_ALLOC) == 0 || matches!(section.name(), Ok(".stack" | ".heap")) {
            continue;
        }
        let writable = sh_flags & u64::from(elf::SHF_WRITE) != 0;
        match section.kind() {
            SectionKind::UninitializedData | SectionKind::UninitializedTls => ram += section.size(),
            _ => {
                flash += section.size();
                if writable {
                    ram += section.size();
                }
            }
        }
    }
    Ok((flash, ram))
}

/// Runs the image on the target's QEMU machine; returns the raw defmt bytes it wrote to the
/// console.
fn run_qemu(target: Target, elf: &Path, work: &Path, timeout: u64) -> Result<Vec<u8>> {
    let (qemu, machine, _) = target.qemu();
    let mut child = Command::new(qemu)
        .args(machine)
        .args(["-nographic", "-monitor", "none", "-serial", "none"])
        .args(["-icount", "shift=0", "-semihosting-config", "enable=on,target=native", "-kernel"])
        .arg(elf)
        .current_dir(work)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| Error::usage(format!("cannot start {qemu}: {e}")))?;
    let mut stdout = child.stdout.take().ok_or_else(|| Error::usage("qemu has no stdout"))?;
    let reader = std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = std::io::Read::read_to_end(&mut stdout, &mut buf);
        buf
    });
    let status = match child.wait_timeout(Duration::from_secs(timeout)).map_err(Error::usage)? {
        Some(s) => s,
        None => {
            let _ = child.kill();
            let _ = child.wait();
            return Err(Error::file(elf, format!("QEMU did not finish within {timeout} s")));
        }
    };
    let log = reader.join().unwrap_or_default();
    if !status.success() {
        let mut err = String::new();
        if let Some(mut e) = child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut err);
        }
        return Err(Error::file(elf, format!("the firmware exited with {status}: {}", err.trim())));
    }
    Ok(log)
}

/// Keeps the firmware's defmt log in `work`: as text in `defmt.log` where defmt-print is on
/// PATH (returned), else the raw bytes in `defmt.bin` with the command that decodes them.
fn keep_log(elf: &Path, work: &Path, log: &[u8]) -> Result<Option<String>> {
    if which("defmt-print").is_some() {
        let text = defmt_text(elf, log)?;
        let path = work.join("defmt.log");
        std::fs::write(&path, &text).map_err(|e| Error::file(&path, e))?;
        return Ok(Some(text));
    }
    let path = work.join("defmt.bin");
    std::fs::write(&path, log).map_err(|e| Error::file(&path, e))?;
    eprintln!(
        "defmt-print not found: the firmware's defmt log is not decoded (`cargo install defmt-print`; with \
         --keep DIR the raw log stays in DIR/defmt.bin: `defmt-print -e {} < DIR/defmt.bin`)",
        elf.display()
    );
    Ok(None)
}

/// The defmt log as text, decoded by defmt-print with the ELF's string table.
fn defmt_text(elf: &Path, log: &[u8]) -> Result<String> {
    use std::io::Write;
    let mut child = Command::new("defmt-print")
        .arg("-e")
        .arg(elf)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| Error::usage(format!("cannot start defmt-print: {e}")))?;
    // Fed from a thread while the output is read here: a log longer than the pipe's buffer
    // would otherwise block both sides.
    let writer = child.stdin.take().map(|mut stdin| {
        let log = log.to_vec();
        std::thread::spawn(move || {
            let _ = stdin.write_all(&log);
        })
    });
    let out = child.wait_with_output().map_err(|e| Error::usage(format!("defmt-print failed: {e}")))?;
    if let Some(w) = writer {
        let _ = w.join();
    }
    Ok(String::from_utf8_lossy(&out.stdout).to_string())
}

fn parse_stats(text: &str) -> Option<DeviceStats> {
    let line = text.lines().find(|l| l.contains("stats records="))?;
    let get = |key: &str| -> Option<u64> {
        let rest = line.split(&format!("{key}=")).nth(1)?;
        rest.split_whitespace().next()?.parse().ok()
    };
    Some(DeviceStats {
        stack: get("stack")?,
        insn_per_step: get("insn_per_step")?,
        insn_step_max: get("insn_step_max")?,
        insn_act_deepshap_max: get("insn_act_deepshap_max")?,
        insn_deepshap_max: get("insn_deepshap_max")?,
        dropped: get("dropped")?,
        calibration: get("calibration")?,
        parts: text
            .lines()
            .find(|l| l.starts_with("parts "))?
            .split_whitespace()
            .skip(1)
            .map(|kv| {
                let (k, v) = kv.split_once('=')?;
                Some((k.strip_prefix("insn_").unwrap_or(k).to_string(), v.parse().ok()?))
            })
            .collect::<Option<Vec<_>>>()?,
    })
}

/// The firmware's run, on the host: the same [`CARTPOLE_CHECK`] run (`CheckRun::run`, the
/// core code the firmware calls), every record in the order the device numbers them (per step:
/// DeepSHAP, exact Shapley, then TreeSHAP of the tree model).
pub fn host_run(
    model: &embex_io::mlp::MlpModel,
    tree: &embex_io::trees::TreeModel,
    check: control::CheckRun,
) -> Result<Vec<Record>> {
    /// Collects what the device frames: the three records of each explained step.
    struct Collect {
        records: Vec<Record>,
        tree_error: Option<control::ControlError>,
    }
    impl control::CheckObserver for Collect {
        fn explained(
            &mut self,
            r: &control::StepReport<4>,
            tree: core::result::Result<Record, control::ControlError>,
        ) {
            // The firmware writes no frame for a fault (it logs it), so neither does the host.
            self.records.push(r.deep.clone());
            self.records.push(r.exact.clone());
            match tree {
                Ok(t) => self.records.push(t),
                Err(e) => self.tree_error = Some(e),
            }
        }
    }
    let danger = tree.view()?;
    const F: usize = 4;
    let policy = model.view()?;
    let mut inputs = vec![0.0; check.refs * F];
    let mut traces = vec![0.0; check.refs * policy.trace_len()];
    let background =
        DeepBackground::new(&policy, &mut inputs, &mut traces, Admission::Reservoir, check.reservoir_seed)
            .map_err(|e| Error::file(&model.path, e))?;
    let mut scratch = vec![0.0; Controller::<F>::scratch_needed(&policy)];
    let mut ctl: Controller<'_, '_, F> =
        Controller::new(policy, background, &mut scratch).map_err(|e| Error::file(&model.path, e))?;
    let rig: Rig<CartPolePlant> = Rig::new(CartPolePlant::new(u128::from(check.warmup_seed)));
    let mut collect = Collect { records: Vec::new(), tree_error: None };
    check.run(&rig, &mut ctl, &danger, &mut collect).map_err(|e| Error::file(&model.path, e))?;
    if let Some(e) = collect.tree_error {
        return Err(Error::file(&tree.path, e));
    }
    Ok(collect.records)
}

#[cfg(test)]
mod tests {
    use super::BUDGET;

    /// Records match by number and bits; the first one that differs, is missing or is numbered
    /// wrongly is named, and a device that wrote more than the host is not a match.
    #[test]
    fn compare_records_names_the_first_difference() {
        use embex_core::explain::{Method, Record};
        let rec = |step: u32, phi: f32| {
            Record::new(step, Method::DeepShap, 0, &[1.0, 0.0], 0.5, &[phi, 0.5]).unwrap()
        };
        let host: Vec<Record> = (0..4).map(|i| rec(i, 0.25)).collect();
        let device =
            |recs: Vec<(u32, Record)>| embex_io::frames::Decoded { records: recs, ..Default::default() };
        let same: Vec<(u32, Record)> = host.iter().cloned().enumerate().map(|(i, r)| (i as u32, r)).collect();
        assert_eq!(super::compare_records(&host, &device(same.clone())), (4, None));
        let mut changed = same.clone();
        changed[2].1 = rec(2, 0.25 + f32::EPSILON);
        assert_eq!(super::compare_records(&host, &device(changed)), (3, Some(2)));
        assert_eq!(super::compare_records(&host, &device(same[..3].to_vec())), (3, Some(3)));
        let mut renumbered = same.clone();
        renumbered[1].0 = 7;
        assert_eq!(super::compare_records(&host, &device(renumbered)), (3, Some(1)));
        let mut extra = same;
        extra.push((4, rec(4, 0.25)));
        assert_eq!(super::compare_records(&host, &device(extra)), (4, Some(4)));
    }

    #[test]
    fn budget_names_every_figure_over_it() {
        let fits = (3_000_000, 3_360_000);
        assert!(BUDGET.over(65_536, 32_768, 8_192, 300_000, fits).is_empty());
        let over = BUDGET.over(65_537, 32_768, 9_000, 300_001, (3_000_001, 3_360_001));
        assert_eq!(
            over,
            [
                "flash is 65537 B, over the budget of 65536 B",
                "stack high-water mark is 9000 B, over the budget of 8192 B",
                "act + DeepSHAP worst step is 300001 instructions, over the budget of 300000 instructions",
                "the mean explained step is 3000001 instructions, over the budget of 3000000 instructions",
                "the worst explained step is 3360001 instructions, over the budget of 3360000 instructions",
            ]
        );
        assert_eq!(
            BUDGET.over(0, 40_000, 0, 0, (0, 0)),
            ["static RAM is 40000 B, over the budget of 32768 B"]
        );
        // An application without a loop rate has no step budget.
        assert!(super::TRIAGE_BUDGET.over(0, 0, 0, 0, (u64::MAX, u64::MAX)).is_empty());
    }
}
