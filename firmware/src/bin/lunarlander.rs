//! The LunarLander application (built with `--features shared-pattern`): the trained
//! 8-128-64-32-4 ReLU DQN (`generated::lunar`, written by `embex convert` from
//! `fixtures/mlp/lunarlander_dqn_trained/model.safetensors`) explains every step of an episode
//! on the device.
//!
//! LunarLander's physics (Box2D) run on the host, which plays the episodes with the same
//! network and records their observations in the host file `embex-lunar-input.bin`: a `u32`
//! (little-endian) count of warm-up states, then one row of 8 `f32` per state, warm-up states
//! first. The device reads it through semihosting as it would read its sensors: the warm-up
//! states fill the reservoir of 32 references (Algorithm 1 of the thesis, chapter 3), then
//! every explained state is acted on and explained with DeepSHAP
//! (`Controller::act_explain_deep`), said in a sentence on the defmt log, and its record
//! framed to `embex-lunar-frames.bin`. The figures go to `embex-lunar-stats.txt`; `embex
//! firmware check` compares every record with the host's.

#![no_std]
#![no_main]
#![deny(unsafe_code)]

use core::cell::RefCell;
use critical_section::Mutex;
use embex_core::background::Admission;
use embex_core::explain::frame;
use embex_core::explain::sentence::SentenceTable;
use embex_core::shap::deep::{DeepBackground, ReferenceStore};
use embex_firmware::board::{self, between};
use embex_firmware::generated::lunar;
use embex_firmware::hostfile::HostFile;
use embex_firmware::{rejected, stack};
use embex_tasks::control::{self, Controller, LUNAR_CHECK, Phase};
use embex_tasks::env::lunarlander::{ACTION_NAMES, SENTENCES};

const F: usize = lunar::INPUTS;
const T: usize = lunar::TRACE_LEN;
const REFS: usize = LUNAR_CHECK.refs;
const SCRATCH: usize = control::deep_scratch_len(F, &lunar::LAYER_OUTPUTS);

/// The reference buffer (30 KiB, zeroed: in `.bss`) and the explanations' scratch.
static STORE: Mutex<RefCell<ReferenceStore<REFS, F, T>>> = Mutex::new(RefCell::new(ReferenceStore::new()));
static SCRATCH_BUF: Mutex<RefCell<[f32; SCRATCH]>> = Mutex::new(RefCell::new([0.0; SCRATCH]));

/// Per-run figures.
#[derive(Default)]
struct Stats {
    warmup: u32,
    records: u32,
    dropped: u32,
    faults: u32,
    steps: u32,
    step_sum: u64,
    step_max: u32,
    act_sum: u64,
    deep_sum: u64,
    act_deep_max: u32,
}

#[cfg_attr(target_arch = "arm", cortex_m_rt::entry)]
#[cfg_attr(target_arch = "riscv32", riscv_rt::entry)]
fn main() -> ! {
    board::run_once(run)
}

/// Runs the recorded episode; `true` when every explained step's record was written.
fn run(cs: critical_section::CriticalSection<'_>) -> bool {
    match (STORE.borrow(cs).try_borrow_mut(), SCRATCH_BUF.borrow(cs).try_borrow_mut()) {
        (Ok(mut store), Ok(mut scratch)) => replay(&mut store, &mut scratch[..]),
        _ => false,
    }
}

fn replay(store: &mut ReferenceStore<REFS, F, T>, scratch: &mut [f32]) -> bool {
    if !board::start_clock() {
        return false;
    }
    let policy = match lunar::policy() {
        Ok(p) => p,
        Err(e) => return rejected("LunarLander policy rejected", e),
    };
    let (inputs, traces) = store.slices();
    let background = match DeepBackground::new(
        &policy,
        inputs,
        traces,
        Admission::Reservoir,
        LUNAR_CHECK.reservoir_seed,
    ) {
        Ok(b) => b,
        Err(e) => return rejected("reference buffer", e),
    };
    let mut ctl: Controller<'_, '_, F> = match Controller::deep_only(policy, background, scratch) {
        Ok(c) => c,
        Err(e) => return rejected("controller", e),
    };
    let Some(mut input) = HostFile::open(b"embex-lunar-input.bin\0") else {
        defmt::error!("cannot open embex-lunar-input.bin on the host");
        return false;
    };
    let mut count = [0u8; 4];
    if !input.read_exact(&mut count) {
        defmt::error!("embex-lunar-input.bin has no warm-up count");
        return false;
    }
    let warmup = u32::from_le_bytes(count);
    let mut frames = HostFile::create(b"embex-lunar-frames.bin\0");
    let table = SentenceTable::new(&SENTENCES);
    let mut stats = Stats { warmup, ..Stats::default() };
    let (mut bytes, mut state) = ([0u8; F * 4], [0f32; F]);
    let mut outputs = [0f32; lunar::OUTPUTS];
    let mut row = 0u32;
    while input.read_exact(&mut bytes) {
        for (v, b) in state.iter_mut().zip(bytes.chunks_exact(4)) {
            *v = f32::from_le_bytes(<[u8; 4]>::try_from(b).unwrap_or([0; 4]));
        }
        row += 1;
        if row <= warmup {
            if let Err(e) = ctl.observe(state) {
                return rejected("warm-up state", e);
            }
            continue;
        }
        let step = row - warmup - 1;
        let mut marks = [board::now(); 3];
        let mut hook = |phase: Phase| match phase {
            Phase::Acted => marks[1] = board::now(),
            Phase::DeepShap => marks[2] = board::now(),
            _ => {}
        };
        let done = match ctl.act_explain_deep(step, &state, &mut outputs, &mut hook) {
            Ok(d) => d,
            Err(e) => return rejected("explanation failed", e),
        };
        match (&done.record, done.fault) {
            (Some(rec), _) => {
                let mut sentence: heapless::String<200> = heapless::String::new();
                let _ = table.write_because(&rec.attributions, &state, &mut sentence);
                let action = ACTION_NAMES.get(done.action).copied().unwrap_or("?");
                defmt::info!("step {=u32}: {=str} because {=str}", step, action, sentence.as_str());
                let mut buf = [0u8; frame::MAX_FRAME];
                let written = match (frame::encode(stats.records, rec, &mut buf), frames.as_mut()) {
                    (Ok(b), Some(f)) => f.write_all(b),
                    _ => false,
                };
                if !written {
                    stats.dropped += 1;
                }
                stats.records += 1;
            }
            (None, fault) => {
                stats.faults += 1;
                if let Some(fault) = fault {
                    defmt::warn!("step {=u32}: fault {}, action {=usize}", step, fault, done.action);
                }
            }
        }
        let end = board::now();
        let (act, deep, whole) =
            (between(marks[0], marks[1]), between(marks[1], marks[2]), between(marks[0], end));
        stats.steps += 1;
        stats.step_sum += u64::from(whole);
        stats.step_max = stats.step_max.max(whole);
        stats.act_sum += u64::from(act);
        stats.deep_sum += u64::from(deep);
        stats.act_deep_max = stats.act_deep_max.max(act + deep);
    }
    report(&stats);
    stats.dropped == 0 && stats.steps > 0
}

/// The closing line, also written to `embex-lunar-stats.txt` for `embex firmware check`.
fn report(stats: &Stats) {
    let steps = u64::from(stats.steps.max(1));
    let mean = stats.step_sum / steps;
    let written = HostFile::create(b"embex-lunar-stats.txt\0").is_some_and(|mut f| {
        f.write_fields(
            b"stats",
            &[
                (b"records", u64::from(stats.records)),
                (b"dropped", u64::from(stats.dropped)),
                (b"faults", u64::from(stats.faults)),
                (b"warmup", u64::from(stats.warmup)),
                (b"stack", u64::from(stack::high_water())),
                (b"insn_per_step", mean),
                (b"insn_step_max", u64::from(stats.step_max)),
                (b"insn_act", stats.act_sum / steps),
                (b"insn_deepshap", stats.deep_sum / steps),
                (b"insn_act_deepshap_max", u64::from(stats.act_deep_max)),
                (b"refs", REFS as u64),
                (b"calibration", u64::from(board::calibrate())),
            ],
        )
    });
    if !written {
        defmt::warn!("cannot write embex-lunar-stats.txt on the host");
    }
    defmt::info!(
        "stats records={=u32} dropped={=u32} faults={=u32} insn_per_step={=u64} insn_step_max={=u32}",
        stats.records,
        stats.dropped,
        stats.faults,
        mean,
        stats.step_max
    );
}
