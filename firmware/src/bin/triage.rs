//! The triage application: the search-and-rescue models of the thesis's
//! chapter 4 on the device.
//!
//! The host writes a recorded mission's feature stream, one row of the 46 model columns
//! (`embex_tasks::triage::COLUMNS`, f32 little-endian) per mission second, to the host
//! file `embex-triage-input.bin`; the device reads it row by row through semihosting, as it
//! would read a sensor, and for every second predicts both labels with the compiled-in XGBoost
//! models (`generated::next_victim`, `generated::knowledge`, written by `embex convert` from
//! `models/triage/<label>/xgboost/model.json`), explains each prediction with TreeSHAP, writes
//! the concise sentence line to the defmt log and the record (attributions per Table A.7
//! feature) as a frame to `embex-triage-frames.bin`. Every [`INTERACTION_EVERY`]th second it
//! also computes the next-victim model's TreeSHAP interaction values (46 x 46 f32, path-dependent,
//! f64 sums: `TreeShap::interactions`) and writes them, with the base value and the margin, to
//! `embex-triage-interactions.bin` as little-endian f32. The figures go to
//! `embex-triage-stats.txt`; `embex firmware check` compares every record and every interaction
//! matrix with the host's, bit for bit.

#![no_std]
#![no_main]
#![deny(unsafe_code)]

use core::cell::RefCell;
use critical_section::Mutex;
use embex_core::explain::frame;
use embex_core::shap::Attribution;
use embex_core::trees::Ensemble;
use embex_core::trees::shap::TreeShap;
use embex_firmware::board::{self, insn_since};
use embex_firmware::generated::{knowledge, next_victim};
use embex_firmware::hostfile::HostFile;
use embex_firmware::stack;
use embex_tasks::triage::{
    self, COLUMNS, FEATURES, KNOWLEDGE, Label, MAX_CLASSES, NEXT_VICTIM, Selection, feature_values,
    write_line,
};

const W: usize = COLUMNS.len();

/// TreeSHAP's quadrature rules for the triage models (depth 6, f64), computed in place at
/// start-up.
static TREE_SHAP: Mutex<RefCell<TreeShap>> = Mutex::new(RefCell::new(TreeShap::empty()));

/// The mission seconds whose next-victim interaction values are computed: every 60th.
const INTERACTION_EVERY: u32 = 60;

/// One interaction matrix of the next-victim model (one output: 46 x 46 f32, 8.3 KiB in `.bss`).
static INTERACTIONS: Mutex<RefCell<[f32; W * W]>> = Mutex::new(RefCell::new([0.0; W * W]));

#[cfg_attr(target_arch = "arm", cortex_m_rt::entry)]
#[cfg_attr(target_arch = "riscv32", riscv_rt::entry)]
fn main() -> ! {
    board::run_once(|cs| {
        match (TREE_SHAP.borrow(cs).try_borrow_mut(), INTERACTIONS.borrow(cs).try_borrow_mut()) {
            (Ok(mut tree_shap), Ok(mut matrix)) => {
                tree_shap.compute();
                run(&tree_shap, &mut matrix)
            }
            _ => false,
        }
    })
}

/// Per-run figures.
#[derive(Default)]
struct Stats {
    records: u32,
    dropped: u32,
    seconds: u32,
    second_sum: u64,
    second_max: u32,
    interactions: u32,
    interaction_sum: u64,
    interaction_max: u32,
}

/// Runs the mission; `true` when every record was written.
fn run(tree_shap: &TreeShap, matrix: &mut [f32; W * W]) -> bool {
    if !board::start_clock() {
        return false;
    }
    let models: [(Label, Result<Ensemble<'static>, _>); 2] =
        [(NEXT_VICTIM, next_victim::model()), (KNOWLEDGE, knowledge::model())];
    let Some(mut input) = HostFile::open(b"embex-triage-input.bin\0") else {
        defmt::error!("cannot open embex-triage-input.bin on the host");
        return false;
    };
    let mut frames = HostFile::create(b"embex-triage-frames.bin\0");
    let mut interactions = HostFile::create(b"embex-triage-interactions.bin\0");
    let mut stats = Stats::default();
    let mut bytes = [0u8; W * 4];
    let mut x = [0f32; W];
    while input.read_exact(&mut bytes) {
        for (v, b) in x.iter_mut().zip(bytes.chunks_exact(4)) {
            *v = f32::from_le_bytes(<[u8; 4]>::try_from(b).unwrap_or([0; 4]));
        }
        let start = board::now();
        for (label, model) in &models {
            let Ok(model) = model else {
                defmt::error!("{=str} model rejected", label.name);
                return false;
            };
            if !explain(label, model, tree_shap, stats.seconds, &x, &mut frames, &mut stats) {
                stats.dropped += 1;
            }
            stats.records += 1;
        }
        let insn = insn_since(start);
        if stats.seconds % INTERACTION_EVERY == 0 {
            let start = board::now();
            let Ok(model) = &models[0].1 else { return false };
            if !interact(model, tree_shap, &x, matrix, &mut interactions) {
                stats.dropped += 1;
            }
            let insn = insn_since(start);
            stats.interactions += 1;
            stats.interaction_sum += u64::from(insn);
            stats.interaction_max = stats.interaction_max.max(insn);
        }
        stats.seconds += 1;
        stats.second_sum += u64::from(insn);
        stats.second_max = stats.second_max.max(insn);
    }
    report(&stats);
    stats.dropped == 0 && stats.seconds > 0
}

/// Predicts, explains, logs and frames one label at one second; false if the record could not
/// be made or written.
fn explain(
    label: &Label,
    model: &Ensemble<'_>,
    tree_shap: &TreeShap,
    second: u32,
    x: &[f32; W],
    frames: &mut Option<HostFile>,
    stats: &mut Stats,
) -> bool {
    let classes = label.classes.len();
    let Ok((p, class)) = triage::predict(model, x, classes) else { return false };
    let groups = model.groups().min(MAX_CLASSES);
    let (mut phi, mut base, mut margin) = ([0f32; MAX_CLASSES * W], [0f32; MAX_CLASSES], [0f32; MAX_CLASSES]);
    let (Some(phi), Some(base), Some(margin)) =
        (phi.get_mut(..groups * W), base.get_mut(..groups), margin.get_mut(..groups))
    else {
        return false;
    };
    let Ok(mut out) = Attribution::new(groups, W, phi, base, margin) else { return false };
    if tree_shap.explain(model, x, &mut out).is_err() {
        return false;
    }
    let Ok(rec) = triage::record(second, class, &out) else { return false };
    let mut values = [0f32; FEATURES.len()];
    feature_values(x, &mut values);
    let mut line: heapless::String<400> = heapless::String::new();
    let p = p.get(class).copied().unwrap_or(0.0);
    let _ = write_line(label, class, p, &rec.attributions, &values, Selection::Concise, &mut line);
    defmt::info!("t={=u32}s {=str}", second, line.as_str());
    let mut buf = [0u8; frame::MAX_FRAME];
    match (frame::encode(stats.records, &rec, &mut buf), frames.as_mut()) {
        (Ok(bytes), Some(f)) => f.write_all(bytes),
        _ => false,
    }
}

/// The next-victim model's interaction values at `x` into `matrix`, written with its base value
/// and margin to `out`; false if they could not be computed or written.
fn interact(
    model: &Ensemble<'_>,
    tree_shap: &TreeShap,
    x: &[f32; W],
    matrix: &mut [f32; W * W],
    out: &mut Option<HostFile>,
) -> bool {
    let (mut base, mut margin) = ([0f32; 1], [0f32; 1]);
    if tree_shap.interactions(model, x, matrix, &mut base, &mut margin).is_err() {
        return false;
    }
    let Some(out) = out.as_mut() else { return false };
    matrix.iter().chain(&base).chain(&margin).all(|v| out.write_all(&v.to_le_bytes()))
}

/// The closing line, also written to `embex-triage-stats.txt` for `embex firmware check`.
fn report(stats: &Stats) {
    let mean = stats.second_sum / u64::from(stats.seconds.max(1));
    let per_prediction = stats.second_sum / u64::from(stats.records.max(1));
    let written = HostFile::create(b"embex-triage-stats.txt\0").is_some_and(|mut f| {
        f.write_fields(
            b"stats",
            &[
                (b"records", u64::from(stats.records)),
                (b"dropped", u64::from(stats.dropped)),
                (b"seconds", u64::from(stats.seconds)),
                (b"stack", u64::from(stack::high_water())),
                (b"insn_per_step", mean),
                (b"insn_step_max", u64::from(stats.second_max)),
                (b"insn_per_prediction", per_prediction),
                (b"interactions", u64::from(stats.interactions)),
                (b"insn_per_interactions", stats.interaction_sum / u64::from(stats.interactions.max(1))),
                (b"insn_interactions_max", u64::from(stats.interaction_max)),
            ],
        )
    });
    if !written {
        defmt::warn!("cannot write embex-triage-stats.txt on the host");
    }
    defmt::info!(
        "stats records={=u32} dropped={=u32} seconds={=u32} insn_per_step={=u64} insn_step_max={=u32}",
        stats.records,
        stats.dropped,
        stats.seconds,
        mean,
        stats.second_max
    );
}
