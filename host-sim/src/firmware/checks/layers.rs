//! The activations application (`firmware/src/bin/layers.rs`): two networks whose hidden layers
//! use LeakyReLU, SiLU, GELU, Hardtanh (`generated/layers_a.rs`) and ELU, SELU, GELU's tanh form,
//! Softplus (`generated/layers_b.rs`), read from the ONNX fixtures, explain the fixture's inputs
//! with DeepSHAP and exact Shapley values on the device; every record compared with the host's.

use crate::firmware::{
    App, CALIBRATION, Check, Target, budget, check_generated, compare_records, generated, runner,
};
use embex_core::background::Admission;
use embex_core::explain::Record;
use embex_core::shap::deep::DeepBackground;
use embex_io::codegen::mlp_to_rust;
use embex_io::error::{Error, Result};
use embex_io::mlp::{MlpModel, load as load_mlp};
use embex_io::table::Table;
use embex_tasks::control::{Controller, LAYERS_CHECK};
use std::path::Path;

/// Inputs of both networks.
const F: usize = 6;

/// Builds and runs the application on the Cortex-M4F, makes the same calls on the host
/// (`Controller::decide`, then `Controller::explain`: a DeepSHAP and an exact Shapley record per
/// network and input) and compares. The references are the first network's fixture's
/// `background.csv`, the inputs its `inputs.csv`. Prints `app=layers target=... records=...`.
pub fn check(args: &Check, work: &Path) -> Result<()> {
    let [path_a, path_b] = &args.layers;
    let (a, b) = (load_mlp(path_a, None)?, load_mlp(path_b, None)?);
    for (model, file) in [(&a, "layers_a.rs"), (&b, "layers_b.rs")] {
        check_generated(
            &generated(args, file),
            &mlp_to_rust(model, &embex_io::codegen::source_label(&model.path)),
            &model.path,
        )?;
    }
    let data = path_a.parent().unwrap_or(Path::new("."));
    let (refs, inputs) = (rows(&data.join("background.csv"))?, rows(&data.join("inputs.csv"))?);

    let dir = work.join("layers");
    std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
    let mut input = u32::try_from(refs.len()).map_err(Error::usage)?.to_le_bytes().to_vec();
    input.extend(refs.iter().chain(&inputs).flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes())));
    let input_path = dir.join("embex-layers-input.bin");
    std::fs::write(&input_path, &input).map_err(|e| Error::file(&input_path, e))?;

    let host = host_records(&a, &b, &refs, &inputs)?;
    // The Cortex-M4F, and RISC-V (soft float: libm's erf, expm1 and log1p in software) when
    // the check runs it; the Cortex-M0's 16 KiB do not hold two buffers of 32 references.
    let targets =
        [Target::M4f, Target::Riscv32].into_iter().filter(|t| *t == Target::M4f || args.targets.contains(t));
    for target in targets {
        run_on(args, target, &dir, &host, inputs.len())?;
    }
    Ok(())
}

/// Builds the application for `target`, runs it in QEMU in `dir` (which holds the input file)
/// and compares its records with `host`'s.
fn run_on(args: &Check, target: Target, dir: &Path, host: &[Record], inputs: usize) -> Result<()> {
    let budget = budget(App::Layers, target)?;
    eprintln!("building the activations application (--bin layers) for {}", target.triple());
    let elf = runner::build(&args.firmware, target, App::Layers, &[])?;
    let (flash, ram) = runner::elf_sizes(&elf)?;
    let log = runner::run_qemu(target, &elf, dir, args.timeout)?;
    runner::keep_log(&elf, dir, &log)?;

    let (stats, frames_path, device) = runner::AppOutput::read(dir, "layers", "the activations application")?;
    let field = |key: &str| stats.field(key);
    let (identical, first_difference) = compare_records(host, &device);
    let (stack, per_row, row_max) = (field("stack")?, field("insn_per_row")?, field("insn_row_max")?);
    println!(
        "app=layers target={} records={} identical={identical} flash={flash} ram={ram} stack={stack} insn_per_row={per_row}",
        target.triple(),
        host.len()
    );
    println!("budget app=layers target={} {}", target.triple(), budget.line());
    let calibration = field("calibration")?;
    eprintln!(
        "layers on {}: {} records over {inputs} inputs ({} on the device, {} faults), {} references; worst input {row_max} insn (both networks, DeepSHAP and exact Shapley); calibration loop {calibration} of {CALIBRATION}",
        target.triple(),
        host.len(),
        device.records.len(),
        field("faults")?,
        field("refs")?
    );
    if host.is_empty() {
        return Err(Error::file(dir, "no input to explain"));
    }
    if let Some(first) = first_difference {
        return Err(Error::file(
            &frames_path,
            format!(
                "activations record {first} differs between the device ({}) and the host",
                target.triple()
            ),
        ));
    }
    stats.check_calibration(calibration)?;
    let over = budget.over(flash, ram, stack, row_max, (per_row, row_max));
    if !over.is_empty() {
        return Err(Error::file(&elf, over.join("; ")));
    }
    Ok(())
}

/// The rows of a CSV of `F` features.
fn rows(path: &Path) -> Result<Vec<[f32; F]>> {
    let t = Table::read(path)?;
    (0..t.rows())
        .map(|r| {
            <[f32; F]>::try_from(t.row(r)).map_err(|_| Error::file(path, format!("expected {F} features")))
        })
        .collect()
}

/// The device's calls on the host: both networks fill their buffers from `refs`, then explain
/// each input, network A's records first.
fn host_records(a: &MlpModel, b: &MlpModel, refs: &[[f32; F]], inputs: &[[f32; F]]) -> Result<Vec<Record>> {
    let run = LAYERS_CHECK;
    let mut per_net: Vec<Vec<(Record, Record)>> = Vec::new();
    for model in [a, b] {
        let policy = model.view()?;
        let mut buf_in = vec![0.0; run.refs * F];
        let mut buf_tr = vec![0.0; run.refs * policy.trace_len()];
        let background =
            DeepBackground::new(&policy, &mut buf_in, &mut buf_tr, Admission::Reservoir, run.reservoir_seed)
                .map_err(|e| Error::file(&model.path, e))?;
        let mut scratch = vec![0.0; Controller::<F>::scratch_needed(&policy)];
        let mut ctl: Controller<'_, '_, F> =
            Controller::new(policy, background, &mut scratch).map_err(|e| Error::file(&model.path, e))?;
        for r in refs {
            ctl.observe(*r).map_err(|e| Error::file(&model.path, e))?;
        }
        let mut outputs = vec![0.0f32; model.outputs()];
        let mut recs = Vec::new();
        for (step, x) in inputs.iter().enumerate() {
            let step = u32::try_from(step).map_err(Error::usage)?;
            let (action, fault) = ctl.decide(x, &mut outputs).map_err(|e| Error::file(&model.path, e))?;
            if fault.is_some() {
                return Err(Error::file(&model.path, format!("input {step} faults on the host")));
            }
            recs.push(
                ctl.explain(step, x, action, &outputs, &mut |_| {})
                    .map_err(|e| Error::file(&model.path, e))?,
            );
        }
        per_net.push(recs);
    }
    let [ra, rb] = &per_net[..] else { return Err(Error::usage("two networks")) };
    Ok(ra
        .iter()
        .zip(rb)
        .flat_map(|((d1, e1), (d2, e2))| [d1.clone(), e1.clone(), d2.clone(), e2.clone()])
        .collect())
}
