//! embex on a Cortex-M4F: act, explain and log every control step.
//!
//! Warm-up episodes fill a bounded reservoir of visited states (the seed's Algorithm 1, on the
//! controller); then every step of an explained episode is acted on by the compiled-in policy,
//! explained with DeepSHAP and exact Shapley values against that reservoir, put into one
//! sentence, logged with defmt for people and written as COBS/CRC-32 postcard frames for tools
//! (`embex decode`, `embex firmware check`). The plant is CartPole behind embedded-hal traits
//! (an I2C state sensor, a PWM force actuator with a direction pin, a delay); under QEMU they are
//! the simulated devices of `embex_core::control::sim`, on a board they would be real drivers.
//!
//! Nothing allocates; the release build links only if no panic path is left (see
//! `panic_handler`).
#![no_std]
#![no_main]
#![deny(unsafe_code)]

mod danger;
mod hostfile;
mod logger;
mod model;
mod stack;

use core::cell::{Cell, RefCell};
use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use critical_section::Mutex;
use embex_core::background::Admission;
use embex_core::control::sim::{CartPolePlant, Rig};
use embex_core::control::{self, Controller, Mode, Phase, Report, CARTPOLE_CHECK};
use embex_core::env::cartpole::{ACTION_NAMES, SENTENCES};
use embex_core::explain::frame;
use embex_core::explain::sentence::SentenceTable;
use embex_core::shap::deep::{DeepBackground, ReferenceStore};
use embex_core::trees::shap::TreeShap;

/// References in the on-device buffer (64 in the `refs-sweep` build, which measures DeepSHAP's
/// cost per buffer size instead of being compared with the host).
const REFS: usize = if cfg!(feature = "refs-sweep") { 64 } else { CARTPOLE_CHECK.refs };
const F: usize = model::INPUTS;
const T: usize = model::TRACE_LEN;
const SCRATCH: usize = control::scratch_len(F, &model::LAYER_OUTPUTS);
/// QEMU's SysTick runs at the mps2 board's 25 MHz against a virtual clock of one instruction
/// per nanosecond (`-icount shift=0`): one tick is 40 instructions.
const INSN_PER_TICK: u32 = 40;

/// The reference buffer's storage: zeroed, so it lives in `.bss` and costs no flash.
static STORE: Mutex<RefCell<ReferenceStore<REFS, F, T>>> = Mutex::new(RefCell::new(ReferenceStore::new()));
static SCRATCH_BUF: Mutex<RefCell<[f32; SCRATCH]>> = Mutex::new(RefCell::new([0.0; SCRATCH]));
/// TreeSHAP's quadrature rules, computed in place at start-up.
static TREE_SHAP: Mutex<RefCell<TreeShap>> = Mutex::new(RefCell::new(TreeShap::empty()));

#[entry]
fn main() -> ! {
    // One critical section for the whole run: nothing else runs on this core (no interrupts
    // are used); on a board with interrupts, hand the buffers to the task that owns the loop.
    let ok = critical_section::with(|cs| {
        match (
            STORE.borrow(cs).try_borrow_mut(),
            SCRATCH_BUF.borrow(cs).try_borrow_mut(),
            TREE_SHAP.borrow(cs).try_borrow_mut(),
        ) {
            (Ok(mut store), Ok(mut scratch), Ok(mut tree_shap)) => {
                tree_shap.compute();
                run(&mut store, &mut scratch[..], &tree_shap)
            }
            _ => false,
        }
    });
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    #[allow(clippy::empty_loop)]
    loop {}
}

/// Instructions since `earlier`, from SysTick's 24-bit down-counter.
fn insn_since(earlier: u32) -> u32 {
    (earlier.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF) * INSN_PER_TICK
}

/// Per-run figures the host reads from the log.
#[derive(Default)]
struct Stats {
    records: u32,
    dropped: u32,
    faults: u32,
    step_max: u32,
    step_sum: u64,
    deep_max: u32,
    act_deep_max: u32,
    steps: u32,
}

fn run(store: &mut ReferenceStore<REFS, F, T>, scratch: &mut [f32], tree_shap: &TreeShap) -> bool {
    let Some(mut core) = cortex_m::Peripherals::take() else { return false };
    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(0x00FF_FFFF);
    core.SYST.clear_current();
    core.SYST.enable_counter();

    let policy = match model::policy() {
        Ok(p) => p,
        Err(e) => {
            defmt::error!("policy rejected: {}", e);
            return false;
        }
    };
    let danger = match danger::model() {
        Ok(m) => m,
        Err(e) => {
            defmt::error!("danger model rejected: {}", e);
            return false;
        }
    };
    let check = CARTPOLE_CHECK;
    let (inputs, traces) = store.slices();
    let background = match DeepBackground::new(&policy, inputs, traces, Admission::Reservoir, check.reservoir_seed) {
        Ok(b) => b,
        Err(e) => {
            defmt::error!("reference buffer: {}", e);
            return false;
        }
    };
    let mut ctl: Controller<'_, '_, F> = match Controller::new(policy, background, scratch) {
        Ok(c) => c,
        Err(e) => {
            defmt::error!("controller: {}", e);
            return false;
        }
    };
    let rig: Rig<CartPolePlant> = Rig::new(CartPolePlant::new(u128::from(check.warmup_seed)));
    let mut devices = rig.devices::<F>();

    for i in 0..check.warmup_episodes {
        rig.replace(CartPolePlant::new(u128::from(check.warmup_seed + i)));
        let mut log_fault = |r: &Report<F>| {
            if let Report::Fault(f) = r {
                defmt::warn!("warm-up step {=u32}: fault {}, action {=usize}", f.step, f.fault, f.action);
            }
        };
        match control::run_episode(&mut devices, &mut ctl, Mode::WarmUp, check.max_steps, &mut |_| {}, &mut log_fault) {
            Ok(s) => defmt::info!("warm-up episode {=u32}: return {=u32}, {=u32} faults", i, s.steps, s.faults),
            Err(e) => {
                defmt::error!("warm-up episode {=u32} failed: {}", i, e);
                return false;
            }
        }
    }
    defmt::info!(
        "reference buffer: {=usize} of {=u64} visited states (reservoir)",
        ctl.background().len(),
        ctl.background().admitter().seen()
    );

    let mut frames = hostfile::HostFile::create(b"embex-frames.bin\0");
    if frames.is_none() {
        defmt::warn!("cannot open embex-frames.bin on the host: records are only logged");
    }
    let table = SentenceTable::new(&SENTENCES);
    let marks = Cell::new([0u32; 4]);
    let mut stats = Stats::default();
    let mut hook = |phase: Phase| {
        let mut m = marks.get();
        let now = SYST::get_current();
        let slot = match phase {
            Phase::Start => 0,
            Phase::Acted => 1,
            Phase::DeepShap => 2,
            Phase::Exact => 3,
        };
        if let Some(s) = m.get_mut(slot) {
            *s = now;
        }
        marks.set(m);
    };
    let mut sink = |r: &Report<F>| {
        let r = match r {
            Report::Explained(r) => r,
            Report::Fault(f) => {
                // A fault is logged, not framed: frames carry attributions, and there are none.
                stats.faults += 1;
                defmt::warn!("step {=u32}: fault {}, action {=usize} (held: {=bool})", f.step, f.fault, f.action, f.held);
                return;
            }
        };
        let mut sentence: heapless::String<160> = heapless::String::new();
        let _ = table.write_because(&r.deep.attributions, &r.state, &mut sentence);
        let m = marks.get();
        let step_insn = insn_since(m[0]);
        let act_deep = m[0].wrapping_sub(m[2]) & 0x00FF_FFFF;
        let deep = m[1].wrapping_sub(m[2]) & 0x00FF_FFFF;
        stats.steps += 1;
        stats.step_max = stats.step_max.max(step_insn);
        stats.step_sum += u64::from(step_insn);
        stats.act_deep_max = stats.act_deep_max.max(act_deep * INSN_PER_TICK);
        stats.deep_max = stats.deep_max.max(deep * INSN_PER_TICK);
        let action = ACTION_NAMES.get(usize::from(r.deep.action)).copied().unwrap_or("?");
        defmt::info!("step {=u32}: {=str} because {=str}", r.deep.step, action, sentence.as_str());
        // The tree model: will the pole pass 0.1 rad within 10 steps? TreeSHAP on the state.
        let tree = control::explain_tree(r.deep.step, &danger, tree_shap, &r.state);
        let tree = match tree {
            Ok(t) => t,
            Err(e) => {
                defmt::error!("tree explanation failed: {}", e);
                stats.dropped += 1;
                return;
            }
        };
        let mut p = [0f32; 1];
        let _ = danger.predict(&r.state, &mut p);
        sentence.clear();
        let _ = table.write_because(&tree.attributions, &r.state, &mut sentence);
        defmt::info!("  danger p={=f32} because {=str}", p[0], sentence.as_str());
        defmt::debug!("deep {} exact {} tree {}", r.deep, r.exact, tree);
        for rec in [&r.deep, &r.exact, &tree] {
            let mut buf = [0u8; frame::MAX_FRAME];
            let written = match (frame::encode(stats.records, rec, &mut buf), frames.as_mut()) {
                (Ok(bytes), Some(f)) => f.write_all(bytes),
                _ => false,
            };
            if !written {
                stats.dropped += 1;
            }
            stats.records += 1;
        }
    };
    rig.replace(CartPolePlant::new(u128::from(check.explain_seed)));
    let summary = match control::run_episode(&mut devices, &mut ctl, Mode::Explain, check.max_steps, &mut hook, &mut sink) {
        Ok(s) => s,
        Err(e) => {
            defmt::error!("explained episode failed: {}", e);
            return false;
        }
    };
    if cfg!(feature = "refs-sweep") {
        refs_sweep(&mut ctl);
    }
    let mean = stats.step_sum / u64::from(stats.steps.max(1));
    defmt::info!(
        "explained episode: return {=u32}, {=u32} records, {=u32} dropped, {=u32} faults",
        summary.steps,
        stats.records,
        stats.dropped,
        stats.faults
    );
    defmt::info!(
        "stats records={=u32} dropped={=u32} faults={=u32} stack={=u32} insn_per_step={=u64} insn_step_max={=u32} insn_act_deepshap_max={=u32} insn_deepshap_max={=u32} refs={=usize}",
        stats.records,
        stats.dropped,
        stats.faults,
        stack::high_water(),
        mean,
        stats.step_max,
        stats.act_deep_max,
        stats.deep_max,
        REFS
    );
    stats.dropped == 0
}

/// DeepSHAP alone over the first 8, 16, 32 and 64 references, mean instructions over a few
/// states, logged as `sweep refs=<n> insn_deepshap=<n>`.
fn refs_sweep(ctl: &mut Controller<'_, '_, F>) {
    const STATES: [[f32; F]; 4] =
        [[0.0, 0.0, 0.0, 0.0], [0.1, -0.2, 0.03, 0.1], [-0.5, 0.3, -0.05, -0.2], [1.0, 0.5, 0.1, 0.4]];
    let mut phi = [0f32; 2 * F];
    for n in [8usize, 16, 32, 64] {
        let start = SYST::get_current();
        for s in &STATES {
            if ctl.deep_shap_first(n, s, &mut phi).is_err() {
                defmt::error!("sweep over {=usize} references failed", n);
                return;
            }
        }
        let per = insn_since(start) / STATES.len() as u32;
        defmt::info!("sweep refs={=usize} insn_deepshap={=u32}", n.min(ctl.background().len()), per);
    }
}

/// Release builds: a panic handler that calls a function that does not exist, so the image
/// links only if the optimizer removed every panic path (the no-panic proof CI runs).
#[cfg(not(any(debug_assertions, feature = "panic-paths")))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    #[allow(unsafe_code)]
    unsafe extern "C" {
        /// Deliberately undefined: a link error names any panic path left in the image.
        fn embex_firmware_panic_path_left_in_release_image() -> !;
    }
    #[allow(unsafe_code)]
    // SAFETY: never linked; if a panic path survived, the link fails before this can run.
    unsafe {
        embex_firmware_panic_path_left_in_release_image()
    }
}

/// Debug builds (and `--features panic-paths`, to find a panic path the link check reported):
/// report failure to the host and stop.
#[cfg(any(debug_assertions, feature = "panic-paths"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    #[allow(clippy::empty_loop)]
    loop {}
}
