//! The LunarLander application (`firmware/src/bin/lunarlander.rs`): the trained DQN
//! (`generated/lunar.rs`) explaining every step of an episode the host played in Box2D, every
//! record compared with the host's. Built with embex's `lunarlander` feature (a default; see
//! [`super`]).

use crate::firmware::{
    App, CALIBRATION, Check, Target, budget, check_generated, compare_records, generated, runner,
};
use embex_core::background::Admission;
use embex_core::shap::deep::DeepBackground;
use embex_io::codegen::mlp_to_rust;
use embex_io::error::{Error, Result};
use embex_io::mlp::load as load_mlp;
use embex_tasks::control::{self, Controller};
use std::path::Path;

/// The LunarLander application (`firmware/src/bin/lunarlander.rs`): the host plays
/// [`control::LUNAR_CHECK`]'s episodes in Box2D with the trained DQN and writes their observations; the device fills its
/// reservoir from the warm-up states and explains every state of the last episode with DeepSHAP;
/// the host makes the same calls (`Controller::act_explain_deep`) on the same states, and every
/// record is compared. Prints `app=lunarlander target=thumbv7em-none-eabihf records=...`.
pub fn check(args: &Check, work: &Path) -> Result<()> {
    use crate::sim::env::EnvId;
    use crate::sim::task::Task;
    let model = load_mlp(&args.lunar_policy, None)?;
    let budget = budget(App::Lunarlander, Target::M4f)?;
    let source = generated(args, "lunar.rs");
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

    eprintln!("building the LunarLander application (--bin lunarlander)");
    let elf = runner::build(&args.firmware, Target::M4f, App::Lunarlander, &[])?;
    let (flash, ram) = runner::elf_sizes(&elf)?;
    let log = runner::run_qemu(Target::M4f, &elf, &dir, args.timeout)?;
    runner::keep_log(&elf, &dir, &log)?;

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

    let (stats, frames_path, device) = runner::AppOutput::read(&dir, "lunar", "the LunarLander application")?;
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
    println!("budget app=lunarlander {}", budget.line());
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
    let over = budget.over(flash, ram, stack, act_deep_max, (per_step, step_max));
    if !over.is_empty() {
        return Err(Error::file(&elf, over.join("; ")));
    }
    Ok(())
}
