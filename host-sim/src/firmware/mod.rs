//! The firmware check: build each firmware application for each target, run it in QEMU, and
//! compare every record it wrote with the same run on the host, bit for bit
//! (`embex firmware check`, [`check`]).
//!
//! The host runs the very loop the firmware runs (`embex_tasks::control::run_episode` over the
//! simulated devices, libm trigonometry, the same reservoir seed), with the policy loaded from
//! the safetensors file the firmware's compiled-in model was generated from; the generated
//! source is regenerated and compared first, so a stale `generated/model.rs` is caught.
//!
//! Targets ([`Target`], all by default): the Cortex-M4F (`mps2-an386`), the Cortex-M0
//! (`microbit`, soft float, 8 references to fit its 16 KiB of RAM) and RISC-V (`riscv32imac`,
//! `virt`, soft float). Their images are built one after the other and run in QEMU side by
//! side. Each counts instructions under `qemu -icount shift=0` (SysTick on Cortex-M at 40 or
//! 62.5 instructions per tick, `minstret` on RISC-V) and first times a loop of
//! [`CALIBRATION`] instructions; a reading off by more than 0.1% fails the check.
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
//! `app=cartpole target=<triple> ...`; then the other applications on the M4F (`app=triage`,
//! `app=lunarlander`, `app=explore`, `app=layers`), and DeepSHAP's cost per buffer size (on stderr).
//!
//! | module | what it holds |
//! |---|---|
//! | [`budgets`] | every image's budgets, one table |
//! | [`runner`] | cargo, QEMU, the ELF's sizes, the defmt log, the files the firmware writes |
//! | [`checks`] | one check per application (`cartpole`, `triage`, `lunarlander`, `explore`, `layers`) |
//! | [`triples`] | the target triples, also read by `cargo xtask` |

pub mod budgets;
pub mod checks;
pub mod runner;
pub mod triples;

use embex_core::explain::Record;
use embex_io::error::{Error, Result};
use embex_tasks::control;
use std::path::{Path, PathBuf};

/// What `embex firmware check` checks: the firmware workspace, the model files its generated
/// sources were written from, and the targets.
#[derive(Debug, Clone)]
pub struct Check {
    /// The firmware workspace (`firmware/`).
    pub firmware: PathBuf,
    /// The CartPole policy `src/generated/model.rs` was generated from.
    pub policy: PathBuf,
    /// The tree model `src/generated/danger.rs` was generated from.
    pub tree: PathBuf,
    /// The LunarLander policy `src/generated/lunar.rs` was generated from.
    pub lunar_policy: PathBuf,
    /// The networks `src/generated/layers_a.rs` and `layers_b.rs` were generated from (the
    /// activations application; the first one's folder also holds its references and inputs).
    pub layers: [PathBuf; 2],
    /// Seconds before QEMU is given up on.
    pub timeout: u64,
    /// Where QEMU's outputs (defmt log, frames) are kept; a temporary folder if `None`.
    pub keep: Option<PathBuf>,
    /// The targets the CartPole application is built, run and compared for.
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

    /// The Rust target triple ([`triples`]).
    pub fn triple(self) -> &'static str {
        match self {
            Target::M4f => triples::M4F,
            Target::M0 => triples::M0,
            Target::Riscv32 => triples::RISCV32,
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

    /// The CartPole check run the image makes (the firmware picks the same one for its target).
    pub fn check_run(self) -> control::CheckRun {
        match self {
            Target::M0 => control::CARTPOLE_CHECK_SMALL,
            Target::M4f | Target::Riscv32 => control::CARTPOLE_CHECK,
        }
    }
}

/// A firmware application: one binary of the firmware workspace (`firmware/src/bin/`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum App {
    /// The CartPole control loop, on every target.
    Cartpole,
    /// The chapter-4 triage models explaining a recorded mission.
    Triage,
    /// The trained DQN explaining a recorded LunarLander episode.
    Lunarlander,
    /// Nearest-frontier exploration of FourRooms maps with clutter.
    Explore,
    /// Two networks with every activation beyond ReLU and tanh, explaining recorded inputs.
    Layers,
}

impl App {
    /// The binary's name, also the `app=` of the printed lines.
    pub fn bin(self) -> &'static str {
        match self {
            App::Cartpole => "cartpole",
            App::Triage => "triage",
            App::Lunarlander => "lunarlander",
            App::Explore => "explore",
            App::Layers => "layers",
        }
    }

    /// The firmware features the binary needs (`required-features` in `firmware/Cargo.toml`,
    /// beside the default `qemu`): the ReLU DQN takes DeepSHAP's shared-pattern path, as the
    /// host does; the activations application needs the core's `more-activations`.
    pub fn features(self) -> &'static [&'static str] {
        match self {
            App::Lunarlander => &["shared-pattern"],
            App::Layers => &["more-activations"],
            App::Cartpole | App::Triage | App::Explore => &[],
        }
    }
}

/// Instructions of the firmware's calibration loop (`board::calibrate`).
pub const CALIBRATION: u64 = control::CALIBRATION_INSTRUCTIONS as u64;

/// Runs the check: the CartPole application on every target of `check`, then (with the
/// Cortex-M4F among them) the other applications and DeepSHAP's buffer-size sweep. Every
/// check runs; the first failure is returned and the others are printed after `also:`.
pub fn check(check: &Check) -> Result<()> {
    let mut targets = check.targets.clone();
    targets.sort_by_key(|t| Target::ALL.iter().position(|a| a == t));
    targets.dedup();
    runner::check_tools(&targets)?;
    let tmp =
        tempfile::tempdir().map_err(|e| Error::usage(format!("cannot make a temporary folder: {e}")))?;
    let work = check.keep.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    std::fs::create_dir_all(&work).map_err(|e| Error::file(&work, e))?;

    let mut failures = checks::cartpole::check(check, &targets, &work)?;
    if targets.contains(&Target::M4f) {
        for app in
            [checks::triage::check, checks::lunarlander::check, checks::explore::check, checks::layers::check]
        {
            if let Err(e) = app(check, &work) {
                failures.push(e);
            }
        }
        checks::cartpole::refs_sweep(check, &work)?;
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

/// The budgets of `app` on `target`, or an error naming the pair [`budgets::BUDGETS`] lacks.
fn budget(app: App, target: Target) -> Result<budgets::Budget> {
    budgets::budget(app, target).ok_or_else(|| {
        Error::usage(format!("no budget for the {} application on {}", app.bin(), target.triple()))
    })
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

/// A generated model's source in the firmware workspace (`src/generated/<file>`).
fn generated(check: &Check, file: &str) -> PathBuf {
    check.firmware.join("src/generated").join(file)
}

/// How many of the host's records the device wrote identically (numbered as the host's, the
/// same bits), and the first record that differs or is missing, unless every one matched and
/// the device wrote no more.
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

fn same_bits(a: &Record, b: &Record) -> bool {
    match (postcard::to_allocvec(a), postcard::to_allocvec(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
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
}
