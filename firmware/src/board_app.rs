//! The board examples' application (`boards/`), board-independent: warm-up episodes, then
//! explained episodes forever, over whatever embedded-hal 1.0 devices the board hands in.
//!
//! Both board crates call [`run`] (they depend on this library without its `qemu` feature);
//! only their `main.rs` (the board's peripherals) differs.
//!
//! The loop is the QEMU CartPole application's (`src/bin/cartpole.rs`) without the simulated
//! plant, the frames and the host files: `embex_tasks::control::run_episode` reads the state over I2C,
//! acts through the PWM channel and the direction pin, and every explained step's sentence is
//! logged with defmt (RTT on a board). Nothing panics on bad sensor data: a non-finite state is
//! a fault report (logged, the previous action held), a failed bus transfer ends the episode
//! with an `Err`, which is logged, and the next episode starts after [`RETRY_MS`].

use crate::generated::model;
use core::cell::{Cell, RefCell};
use core::convert::Infallible;
use cortex_m::peripheral::DWT;
use critical_section::Mutex;
use embedded_hal::delay::DelayNs;
use embedded_hal::digital::OutputPin;
use embedded_hal::i2c::I2c;
use embedded_hal::pwm::SetDutyCycle;
use embex_core::background::Admission;
use embex_core::explain::sentence::SentenceTable;
use embex_core::mlp::MlpError;
use embex_core::shap::ShapError;
use embex_core::shap::deep::{DeepBackground, ReferenceStore};
use embex_tasks::control::{
    self, CARTPOLE_CHECK, ControlError, Controller, Devices, FaultReport, Mode, Phase, Report, StepReport,
    Summary,
};
use embex_tasks::env::cartpole::{ACTION_NAMES, SENTENCES};

/// Warm-up episodes before the explained ones (the QEMU check run's figure).
const WARMUP_EPISODES: u32 = CARTPOLE_CHECK.warmup_episodes;
/// Steps per episode at most (CartPole-v1 truncates at 500).
const MAX_STEPS: u32 = CARTPOLE_CHECK.max_steps;
/// References in the reservoir (32, as in the QEMU image for the Cortex-M4F).
const REFS: usize = CARTPOLE_CHECK.refs;
/// Seed of the reservoir's choices.
const RESERVOIR_SEED: u64 = CARTPOLE_CHECK.reservoir_seed;
/// Wait after a failed episode, or while the plant still reports the last episode as over.
pub const RETRY_MS: u32 = 1000;

const F: usize = model::INPUTS;
const T: usize = model::TRACE_LEN;
const SCRATCH: usize = control::scratch_len(F, &model::LAYER_OUTPUTS);

/// The reservoir's storage: zeroed, so it lives in `.bss` and costs no flash.
static STORE: Mutex<RefCell<ReferenceStore<REFS, F, T>>> = Mutex::new(RefCell::new(ReferenceStore::new()));
static SCRATCH_BUF: Mutex<RefCell<[f32; SCRATCH]>> = Mutex::new(RefCell::new([0.0; SCRATCH]));

/// Why the controller could not be built (a mismatch between the compiled-in policy and the
/// buffers; retrying cannot fix it, but the board keeps logging it instead of halting).
#[derive(Debug, defmt::Format)]
enum SetupError {
    Policy(MlpError),
    Buffer(ShapError),
    Controller(ControlError),
}

/// Runs the application on `devices` forever. `core_hz` is the core clock, to turn the DWT
/// cycle counter (enabled by the caller) into microseconds.
pub fn run<I, P, D, L>(mut devices: Devices<I, P, D, L>, core_hz: u32) -> !
where
    I: I2c,
    P: SetDutyCycle,
    D: OutputPin,
    L: DelayNs,
{
    // One critical section for the whole run, as in the QEMU firmware: nothing else runs on
    // this core (no interrupts are used; defmt-rtt and the delays poll).
    critical_section::with(|cs| {
        match (STORE.borrow(cs).try_borrow_mut(), SCRATCH_BUF.borrow(cs).try_borrow_mut()) {
            (Ok(mut store), Ok(mut scratch)) => loop {
                let Err(e) = session(&mut devices, &mut store, &mut scratch[..], core_hz);
                defmt::error!("controller setup failed: {}; again in {=u32} ms", e, RETRY_MS);
                devices.delay.delay_ms(RETRY_MS);
            },
            _ => defmt::error!("the reference buffers are already borrowed"),
        }
    });
    loop {
        cortex_m::asm::wfi();
    }
}

/// Builds the controller over the buffers, then runs episodes forever: warm-up episodes until
/// [`WARMUP_EPISODES`] have run (and the reservoir holds a state), explained ones after that.
fn session<I, P, D, L>(
    devices: &mut Devices<I, P, D, L>,
    store: &mut ReferenceStore<REFS, F, T>,
    scratch: &mut [f32],
    core_hz: u32,
) -> Result<Infallible, SetupError>
where
    I: I2c,
    P: SetDutyCycle,
    D: OutputPin,
    L: DelayNs,
{
    let policy = model::policy().map_err(SetupError::Policy)?;
    let (inputs, traces) = store.slices();
    let background = DeepBackground::new(&policy, inputs, traces, Admission::Reservoir, RESERVOIR_SEED)
        .map_err(SetupError::Buffer)?;
    let mut ctl: Controller<'_, '_, F> =
        Controller::new(policy, background, scratch).map_err(SetupError::Controller)?;
    let log = Log { table: SentenceTable::new(&SENTENCES), cycles_per_us: (core_hz / 1_000_000).max(1) };
    defmt::info!(
        "embex: {=u32} warm-up episodes into {=usize} references, then explained episodes",
        WARMUP_EPISODES,
        REFS
    );
    let (mut warmed, mut explained) = (0u32, 0u32);
    loop {
        let warm_up = warmed < WARMUP_EPISODES || ctl.background().is_empty();
        let (mode, episode, what) =
            if warm_up { (Mode::WarmUp, warmed, "warm-up") } else { (Mode::Explain, explained, "explained") };
        // DWT cycles at the start of the step and the most any explained step took (policy,
        // DeepSHAP, exact Shapley and the log line, not the period's wait).
        let (start, worst) = (Cell::new(0u32), Cell::new(0u32));
        let mut hook = |phase: Phase| {
            if phase == Phase::Start {
                start.set(DWT::cycle_count());
            }
        };
        let mut sink = |report: &Report<F>| {
            match report {
                Report::Explained(step) => log.explained(step),
                Report::Fault(fault) => log.fault(what, episode, fault),
            }
            worst.set(worst.get().max(DWT::cycle_count().wrapping_sub(start.get())));
        };
        let result = control::run_episode(devices, &mut ctl, mode, MAX_STEPS, &mut hook, &mut sink);
        stop(devices);
        match result {
            Ok(summary) if summary.steps == 0 => {
                defmt::info!("the plant reports the episode over; waiting {=u32} ms for a reset", RETRY_MS);
                devices.delay.delay_ms(RETRY_MS);
            }
            Ok(summary) => {
                if warm_up {
                    log.warmed_up(episode, &summary, ctl.background().len());
                    warmed += 1;
                } else {
                    log.explained_episode(episode, &summary, worst.get());
                    explained = explained.wrapping_add(1);
                }
            }
            Err(e) => {
                defmt::error!(
                    "{=str} episode {=u32} stopped: {}; again in {=u32} ms",
                    what,
                    episode,
                    e,
                    RETRY_MS
                );
                devices.delay.delay_ms(RETRY_MS);
            }
        }
    }
}

/// Takes the force off between episodes (the loop leaves the last action on).
fn stop<I, P: SetDutyCycle, D, L>(devices: &mut Devices<I, P, D, L>) {
    if devices.motor.set_duty_cycle_fully_off().is_err() {
        defmt::warn!("the actuator refused to stop");
    }
}

/// Writes the log lines.
struct Log {
    table: SentenceTable<'static>,
    cycles_per_us: u32,
}

impl Log {
    /// An explained step: the action and the sentence for its DeepSHAP attributions.
    fn explained(&self, r: &StepReport<F>) {
        let mut sentence: heapless::String<160> = heapless::String::new();
        // A sentence longer than the buffer is logged cut short.
        let _ = self.table.write_because(&r.deep.attributions, &r.state, &mut sentence);
        let action = ACTION_NAMES.get(usize::from(r.deep.action)).copied().unwrap_or("?");
        defmt::info!("step {=u32}: {=str} because {=str}", r.deep.step, action, sentence.as_str());
        defmt::debug!("deep {} exact {}", r.deep, r.exact);
    }

    /// A step with a numerical fault: no records, the action held or taken.
    fn fault(&self, what: &str, episode: u32, f: &FaultReport<F>) {
        defmt::warn!(
            "{=str} episode {=u32} step {=u32}: fault {}, action {=usize} (held: {=bool})",
            what,
            episode,
            f.step,
            f.fault,
            f.action,
            f.held
        );
    }

    /// The end of a warm-up episode.
    fn warmed_up(&self, episode: u32, s: &Summary, refs: usize) {
        defmt::info!(
            "warm-up episode {=u32}: return {=u32}, {=u32} faults, {}; {=usize} references",
            episode,
            s.steps,
            s.faults,
            s.status,
            refs
        );
    }

    /// The end of an explained episode, with the longest step's work (policy, both
    /// explanations, the log line; not the period's wait).
    fn explained_episode(&self, episode: u32, s: &Summary, worst_cycles: u32) {
        defmt::info!(
            "explained episode {=u32}: return {=u32}, {=u32} faults, {}; longest step {=u32} us of work, then {=u32} ms wait",
            episode,
            s.steps,
            s.faults,
            s.status,
            worst_cycles / self.cycles_per_us,
            control::PERIOD_MS
        );
    }
}
