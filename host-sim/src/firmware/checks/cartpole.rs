//! The CartPole application (`firmware/src/bin/cartpole.rs`) on every target: the control
//! loop's check run ([`control::CARTPOLE_CHECK`], 8 references on the Cortex-M0), every record
//! of every explained step compared with [`host_run`]; then, on the Cortex-M4F, DeepSHAP's cost
//! per buffer size ([`refs_sweep`]).

use crate::firmware::runner;
use crate::firmware::{App, CALIBRATION, Check, Target, budget, check_generated, compare_records, generated};
use embex_core::background::Admission;
use embex_core::explain::Record;
use embex_core::shap::deep::DeepBackground;
use embex_io::codegen::mlp_to_rust;
use embex_io::error::{Error, Result};
use embex_io::frames::decode_stream;
use embex_io::mlp::load as load_mlp;
use embex_tasks::control::sim::{CartPolePlant, Rig};
use embex_tasks::control::{self, Controller};
use std::path::Path;

/// Builds the CartPole image for each of `targets`, runs them in QEMU side by side while the
/// host makes the same runs, and prints each target's lines; returns the targets' failures
/// (records that differ, a misread calibration loop, a budget), an `Err` only when the check
/// cannot go on.
pub fn check(args: &Check, targets: &[Target], work: &Path) -> Result<Vec<Error>> {
    let (model, tree) = check_models(args)?;
    // Every image first (cargo builds one target at a time), then all of them in QEMU side by
    // side while the host makes the same runs.
    let mut images = Vec::new();
    for &target in targets {
        eprintln!("building the firmware for {} ({})", target.triple(), args.firmware.display());
        let elf = runner::build(&args.firmware, target, App::Cartpole, &[])?;
        let sizes = runner::elf_sizes(&elf)?;
        let dir = if target == Target::M4f { work.to_path_buf() } else { work.join(target.to_string()) };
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
        for &target in targets {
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
    Ok(failures)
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
    let budget = budget(App::Cartpole, target)?;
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

/// What the CartPole image reported (its `embex-stats.txt`).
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
    /// The counter's reading of the calibration loop ([`CALIBRATION`] instructions).
    calibration: u64,
}

/// The model files, after checking that the firmware's compiled-in sources were generated
/// from them.
fn check_models(args: &Check) -> Result<(embex_io::mlp::MlpModel, embex_io::trees::TreeModel)> {
    let model = load_mlp(&args.policy, None)?;
    let policy_rs = mlp_to_rust(&model, &embex_io::codegen::source_label(&args.policy));
    check_generated(&generated(args, "model.rs"), &policy_rs, &args.policy)?;
    let tree = embex_io::trees::load(&args.tree, None)?;
    check_generated(&generated(args, "danger.rs"), &embex_io::codegen::trees_to_rust(&tree), &args.tree)?;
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
    let log = runner::run_qemu(target, elf, work, timeout)?;
    let text = runner::keep_log(elf, work, &log)?;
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
pub fn refs_sweep(args: &Check, work: &Path) -> Result<()> {
    let sweep_elf = runner::build(&args.firmware, Target::M4f, App::Cartpole, &["refs-sweep"])?;
    let sweep_dir = work.join("refs-sweep");
    std::fs::create_dir_all(&sweep_dir).map_err(|e| Error::file(&sweep_dir, e))?;
    runner::keep_log(
        &sweep_elf,
        &sweep_dir,
        &runner::run_qemu(Target::M4f, &sweep_elf, &sweep_dir, args.timeout)?,
    )?;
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
    runner::build(&args.firmware, Target::M4f, App::Cartpole, &[])?;
    Ok(())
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

/// The firmware's run, on the host: the same [`control::CARTPOLE_CHECK`] run (`CheckRun::run`, the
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
