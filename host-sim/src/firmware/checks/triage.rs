//! The triage application (`firmware/src/bin/triage.rs`): the chapter-4 XGBoost models
//! (`generated/next_victim.rs`, `generated/knowledge.rs`) explaining a recorded mission, every
//! record and every 60th second's next-victim interaction matrix compared with the host's.

use crate::firmware::{App, Check, Target, budget, check_generated, compare_records, generated, runner};
use embex_io::error::{Error, Result};
use std::path::Path;

/// The triage application (`firmware/src/bin/triage.rs`): builds it, writes the recorded mission
/// it reads, runs it in QEMU, compares every record with the host's (the same core functions on
/// the same rows) and prints its line; fails on a differing record or a budget.
pub fn check(args: &Check, work: &Path) -> Result<()> {
    use crate::demos::triage as demo;
    use crate::sim::triage::features;
    let models = demo::Models::shipped()?;
    let budget = budget(App::Triage, Target::M4f)?;
    for (l, file) in [(0, "next_victim.rs"), (1, "knowledge.rs")] {
        let model = &models.primary(l).tree;
        let source = generated(args, file);
        check_generated(&source, &embex_io::codegen::trees_to_rust(model), &model.path)?;
    }
    eprintln!("building the triage application (--bin triage)");
    let elf = runner::build(&args.firmware, Target::M4f, App::Triage, &[])?;
    let (flash, ram) = runner::elf_sizes(&elf)?;
    let dir = work.join("triage");
    std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
    // The recorded mission: the demo's first test mission (seed 2, mission 0), every second.
    let mission = &features::missions(demo::SEED, 1)[0];
    let rows = features::rows(0, mission);
    let input: Vec<u8> = rows.iter().flat_map(|r| r.x.iter().flat_map(|v| v.to_le_bytes())).collect();
    let input_path = dir.join("embex-triage-input.bin");
    std::fs::write(&input_path, &input).map_err(|e| Error::file(&input_path, e))?;
    let log = runner::run_qemu(Target::M4f, &elf, &dir, args.timeout)?;
    runner::keep_log(&elf, &dir, &log)?;
    let (stats, frames_path, device) = runner::AppOutput::read(&dir, "triage", "the triage application")?;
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
    // The next-victim model's interaction values every 60th second, as the device writes them:
    // 46 x 46 values, the base value and the margin, little-endian f32.
    let view = &views[0];
    let f = view.features();
    let mut expected = Vec::new();
    let mut seconds = 0usize;
    for row in rows.iter().step_by(60) {
        let (mut phi, mut base, mut margin) = (vec![0f32; f * f], [0f32; 1], [0f32; 1]);
        shap.interactions(view, &row.x, &mut phi, &mut base, &mut margin)
            .map_err(|e| Error::file(&models.primary(0).tree.path, e))?;
        expected.extend(phi.iter().chain(&base).chain(&margin).flat_map(|v| v.to_le_bytes()));
        seconds += 1;
    }
    let inter_path = dir.join("embex-triage-interactions.bin");
    let got =
        std::fs::read(&inter_path).map_err(|e| Error::file(&inter_path, format!("not readable: {e}")))?;
    let matrix_bytes = (f * f + 2) * 4;
    let same = got.chunks(matrix_bytes).zip(expected.chunks(matrix_bytes)).filter(|(a, b)| a == b).count();
    let stack = field("stack")?;
    let (per_step, step_max, per_prediction) =
        (field("insn_per_step")?, field("insn_step_max")?, field("insn_per_prediction")?);
    println!(
        "app=triage target=thumbv7em-none-eabihf records={} identical={identical} flash={flash} ram={ram} stack={stack} insn_per_step={per_step}",
        host.len()
    );
    println!("budget app=triage {}", budget.line());
    println!(
        "interactions app=triage model=next_victim features={f} seconds={seconds} identical={same} insn_per_matrix={} insn_max={}",
        field("insn_per_interactions")?,
        field("insn_interactions_max")?
    );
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
    if got != expected {
        return Err(Error::file(
            &inter_path,
            format!(
                "{same} of {seconds} interaction matrices are identical to the host's ({} bytes, {} expected)",
                got.len(),
                expected.len()
            ),
        ));
    }
    let over = budget.over(flash, ram, stack, step_max, (per_step, step_max));
    if !over.is_empty() {
        return Err(Error::file(&elf, over.join("; ")));
    }
    Ok(())
}
