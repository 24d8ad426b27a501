//! The CartPole application (Cortex-M4F, Cortex-M0, RISC-V): act, explain and log every
//! control step.
//!
//! Warm-up episodes fill a bounded reservoir of visited states (Algorithm 1 of the thesis, chapter 3, on the
//! controller); then every step of an explained episode is acted on by the compiled-in policy,
//! explained with DeepSHAP and exact Shapley values against that reservoir, put into one
//! sentence, logged with defmt for people and written as COBS/CRC-32 postcard frames for tools
//! (`embex decode`, `embex firmware check`). The plant is CartPole behind embedded-hal traits
//! (an I2C state sensor, a PWM force actuator with a direction pin, a delay); under QEMU they are
//! the simulated devices of `embex_tasks::control::sim`, on a board they would be real drivers.
//!
//! Nothing allocates; the release build links only if no panic path is left (see the
//! library's panic handler).
#![no_std]
#![no_main]
#![deny(unsafe_code)]

use core::cell::RefCell;
use critical_section::Mutex;
use embex_core::background::Admission;
use embex_core::explain::frame;
use embex_core::explain::sentence::SentenceTable;
use embex_core::shap::deep::{DeepBackground, ReferenceStore};
use embex_firmware::board::{self, insn_since};
use embex_firmware::generated::{danger, model};
use embex_firmware::{hostfile, rejected, stack};
use embex_tasks::control::sim::{CartPolePlant, Rig};
use embex_tasks::control::{
    self, CARTPOLE_CHECK, CARTPOLE_CHECK_SMALL, CheckObserver, CheckRun, Controller, FaultReport, Phase,
    StepReport,
};
use embex_tasks::env::cartpole::{ACTION_NAMES, SENTENCES};

/// The check run this image makes: 8 references on a 16 KiB part (the Cortex-M0 image), else 32.
const CHECK: CheckRun = if board::SMALL_RAM { CARTPOLE_CHECK_SMALL } else { CARTPOLE_CHECK };
/// References in the on-device buffer (64 in the `refs-sweep` build, which measures DeepSHAP's
/// cost per buffer size instead of being compared with the host).
const REFS: usize = if cfg!(feature = "refs-sweep") { 64 } else { CHECK.refs };
const F: usize = model::INPUTS;
const T: usize = model::TRACE_LEN;
const SCRATCH: usize = control::scratch_len(F, &model::LAYER_OUTPUTS);

/// The reference buffer's storage: zeroed, so it lives in `.bss` and costs no flash.
static STORE: Mutex<RefCell<ReferenceStore<REFS, F, T>>> = Mutex::new(RefCell::new(ReferenceStore::new()));
static SCRATCH_BUF: Mutex<RefCell<[f32; SCRATCH]>> = Mutex::new(RefCell::new([0.0; SCRATCH]));

#[cfg_attr(target_arch = "arm", cortex_m_rt::entry)]
#[cfg_attr(target_arch = "riscv32", riscv_rt::entry)]
fn main() -> ! {
    // On a board with interrupts, hand the buffers to the task that owns the loop.
    board::run_once(|cs| match (STORE.borrow(cs).try_borrow_mut(), SCRATCH_BUF.borrow(cs).try_borrow_mut()) {
        (Ok(mut store), Ok(mut scratch)) => run(&mut store, &mut scratch[..]),
        _ => false,
    })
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
    /// Instructions per part of the explained steps, summed: act, DeepSHAP, exact Shapley,
    /// TreeSHAP, then the sentences and frames ([`PARTS`]).
    part_sum: [u64; PARTS.len()],
}

/// The parts of an explained step, in the order they run, as the stats file names them.
const PARTS: [&[u8]; 5] =
    [b"insn_act", b"insn_deepshap", b"insn_exact", b"insn_treeshap", b"insn_sentence_frames"];

/// What the device does with each step of the check run: time it, put it into sentences, log
/// it with defmt and write its records as frames.
struct Device<'m> {
    danger: &'m embex_core::trees::Ensemble<'static>,
    table: SentenceTable<'static>,
    frames: Option<hostfile::HostFile>,
    /// SysTick at the start of the step, after acting, after DeepSHAP, after exact Shapley,
    /// after TreeSHAP.
    marks: [u32; 5],
    stats: Stats,
}

impl Device<'_> {
    /// Step timing from the phase marks (counter readings), in instructions: the whole step
    /// (act, DeepSHAP, exact Shapley, TreeSHAP, sentences, frames), act + DeepSHAP, DeepSHAP.
    fn time_step(&mut self) {
        let m = self.marks;
        let end = board::now();
        let step = board::between(m[0], end);
        let act_deep = board::between(m[0], m[2]);
        let deep = board::between(m[1], m[2]);
        let s = &mut self.stats;
        let bounds = [m[0], m[1], m[2], m[3], m[4], end];
        for (sum, pair) in s.part_sum.iter_mut().zip(bounds.windows(2)) {
            if let [from, to] = pair {
                *sum += u64::from(board::between(*from, *to));
            }
        }
        s.steps += 1;
        s.step_max = s.step_max.max(step);
        s.step_sum += u64::from(step);
        s.act_deep_max = s.act_deep_max.max(act_deep);
        s.deep_max = s.deep_max.max(deep);
    }

    /// Writes one record as a frame numbered by the record count; counts what could not be written.
    fn write_frame(&mut self, rec: &embex_core::explain::Record) {
        let mut buf = [0u8; frame::MAX_FRAME];
        let written = match (frame::encode(self.stats.records, rec, &mut buf), self.frames.as_mut()) {
            (Ok(bytes), Some(f)) => f.write_all(bytes),
            _ => false,
        };
        if !written {
            self.stats.dropped += 1;
        }
        self.stats.records += 1;
    }
}

impl CheckObserver for Device<'_> {
    fn warmup_fault(&mut self, _episode: u32, f: &FaultReport<F>) {
        defmt::warn!("warm-up step {=u32}: fault {}, action {=usize}", f.step, f.fault, f.action);
    }

    fn warmup_done(&mut self, episode: u32, s: &control::Summary) {
        defmt::info!("warm-up episode {=u32}: return {=u32}, {=u32} faults", episode, s.steps, s.faults);
    }

    fn phase(&mut self, phase: Phase) {
        let slot = match phase {
            Phase::Start => 0,
            Phase::Acted => 1,
            Phase::DeepShap => 2,
            Phase::Exact => 3,
            Phase::Tree => 4,
        };
        if let Some(s) = self.marks.get_mut(slot) {
            *s = board::now();
        }
    }

    fn explained(
        &mut self,
        r: &StepReport<F>,
        tree: Result<embex_core::explain::Record, control::ControlError>,
    ) {
        self.log_and_frame(r, tree);
        // After the sentences, TreeSHAP and the frames: the figure is the whole step.
        self.time_step();
    }

    fn fault(&mut self, f: &FaultReport<F>) {
        // A fault is logged, not framed: frames carry attributions, and there are none.
        self.stats.faults += 1;
        defmt::warn!(
            "step {=u32}: fault {}, action {=usize} (held: {=bool})",
            f.step,
            f.fault,
            f.action,
            f.held
        );
    }
}

impl Device<'_> {
    /// The step's sentences (policy and tree model) logged with defmt, its three records framed.
    fn log_and_frame(
        &mut self,
        r: &StepReport<F>,
        tree: Result<embex_core::explain::Record, control::ControlError>,
    ) {
        let mut sentence: heapless::String<160> = heapless::String::new();
        let _ = self.table.write_because(&r.deep.attributions, &r.state, &mut sentence);
        let action = ACTION_NAMES.get(usize::from(r.deep.action)).copied().unwrap_or("?");
        defmt::info!("step {=u32}: {=str} because {=str}", r.deep.step, action, sentence.as_str());
        // The tree model: will the pole pass 0.1 rad within 10 steps? TreeSHAP on the state.
        let tree = match tree {
            Ok(t) => t,
            Err(e) => {
                defmt::error!("tree explanation failed: {}", e);
                self.stats.dropped += 1;
                return;
            }
        };
        let mut p = [0f32; 1];
        let _ = self.danger.predict(&r.state, &mut p);
        sentence.clear();
        let _ = self.table.write_because(&tree.attributions, &r.state, &mut sentence);
        defmt::info!("  danger p={=f32} because {=str}", p[0], sentence.as_str());
        defmt::debug!("deep {} exact {} tree {}", r.deep, r.exact, tree);
        for rec in [&r.deep, &r.exact, &tree] {
            self.write_frame(rec);
        }
    }
}

/// The check run (`embex_tasks::control::CARTPOLE_CHECK`, the run the host repeats), then the
/// stats line the host reads. `true` when every record was written.
fn run(store: &mut ReferenceStore<REFS, F, T>, scratch: &mut [f32]) -> bool {
    if !board::start_clock() {
        return false;
    }
    let check = CHECK;
    let policy = match model::policy() {
        Ok(p) => p,
        Err(e) => return rejected("policy rejected", e),
    };
    let danger = match danger::model() {
        Ok(m) => m,
        Err(e) => return rejected("danger model rejected", e),
    };
    let (inputs, traces) = store.slices();
    let background =
        match DeepBackground::new(&policy, inputs, traces, Admission::Reservoir, check.reservoir_seed) {
            Ok(b) => b,
            Err(e) => return rejected("reference buffer", e),
        };
    let mut ctl: Controller<'_, '_, F> = match Controller::new(policy, background, scratch) {
        Ok(c) => c,
        Err(e) => return rejected("controller", e),
    };
    let frames = hostfile::HostFile::create(b"embex-frames.bin\0");
    if frames.is_none() {
        defmt::warn!("cannot open embex-frames.bin on the host: records are only logged");
    }
    let mut device = Device {
        danger: &danger,
        table: SentenceTable::new(&SENTENCES),
        frames,
        marks: [0; 5],
        stats: Stats::default(),
    };
    let rig: Rig<CartPolePlant> = Rig::new(CartPolePlant::new(u128::from(check.warmup_seed)));
    let summary = match check.run(&rig, &mut ctl, &danger, &mut device) {
        Ok(s) => s,
        Err(e) => return rejected("check run failed", e),
    };
    if cfg!(feature = "refs-sweep") {
        refs_sweep(&mut ctl);
    }
    report(&device.stats, &summary);
    device.stats.dropped == 0
}

/// The closing lines: the explained episode, then `stats ...`, also written for
/// `embex firmware check` to the host file `embex-stats.txt` (so the check needs no defmt
/// decoder).
fn report(stats: &Stats, summary: &control::Summary) {
    let mean = stats.step_sum / u64::from(stats.steps.max(1));
    let written = hostfile::HostFile::create(b"embex-stats.txt\0").is_some_and(|mut f| {
        f.write_fields(
            b"stats",
            &[
                (b"records", u64::from(stats.records)),
                (b"dropped", u64::from(stats.dropped)),
                (b"faults", u64::from(stats.faults)),
                (b"stack", u64::from(stack::high_water())),
                (b"insn_per_step", mean),
                (b"insn_step_max", u64::from(stats.step_max)),
                (b"insn_act_deepshap_max", u64::from(stats.act_deep_max)),
                (b"insn_deepshap_max", u64::from(stats.deep_max)),
                (b"refs", REFS as u64),
                (b"calibration", u64::from(board::calibrate())),
            ],
        ) && {
            let steps = u64::from(stats.steps.max(1));
            let mut parts = [(&b""[..], 0u64); PARTS.len()];
            for ((slot, name), sum) in parts.iter_mut().zip(PARTS).zip(stats.part_sum) {
                *slot = (name, sum / steps);
            }
            f.write_fields(b"parts", &parts)
        }
    });
    if !written {
        defmt::warn!("cannot write embex-stats.txt on the host");
    }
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
}

/// DeepSHAP alone (of output 0, as a step explains its action) over the first 8, 16, 32 and 64
/// references, mean instructions over a few states, logged as `sweep refs=<n> insn_deepshap=<n>` and written so to the host file
/// `embex-sweep.txt`.
fn refs_sweep(ctl: &mut Controller<'_, '_, F>) {
    let mut file = hostfile::HostFile::create(b"embex-sweep.txt\0");
    const STATES: [[f32; F]; 4] =
        [[0.0, 0.0, 0.0, 0.0], [0.1, -0.2, 0.03, 0.1], [-0.5, 0.3, -0.05, -0.2], [1.0, 0.5, 0.1, 0.4]];
    let mut phi = [0f32; 2 * F];
    for n in [8usize, 16, 32, 64] {
        let start = board::now();
        for s in &STATES {
            if ctl.deep_shap_first(n, s, 0, &mut phi).is_err() {
                defmt::error!("sweep over {=usize} references failed", n);
                return;
            }
        }
        let per = insn_since(start) / STATES.len() as u32;
        let refs = n.min(ctl.background().len());
        defmt::info!("sweep refs={=usize} insn_deepshap={=u32}", refs, per);
        if let Some(f) = file.as_mut() {
            f.write_fields(b"sweep", &[(b"refs", refs as u64), (b"insn_deepshap", u64::from(per))]);
        }
    }
}
