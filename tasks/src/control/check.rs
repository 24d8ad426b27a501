//! The check run: the episode the firmware runs and `embex firmware check` runs again on the
//! host, written once so that the two are compared record for record.
//!
//! Warm-up episodes fill the controller's reservoir buffer (Algorithm 1 of the thesis "Towards
//! Explainable Embodied AI", chapter 3, on the device); then one episode is explained at every
//! step, and each explained state is also explained by a tree model with TreeSHAP. What the
//! caller does with each step (log it, frame it, collect it, time it) is a [`CheckObserver`].

use super::sim::{CartPolePlant, Rig};
use super::{
    ControlError, Controller, FaultReport, Mode, Phase, Report, StepReport, Summary, explain_tree,
    run_episode,
};
use core::fmt;
use embex_core::explain::Record;
use embex_core::trees::Ensemble;

/// Observed values of the CartPole plant.
const F: usize = 4;

/// Instructions of the firmware's calibration loop, run before the check episodes: the host
/// fails the check unless the device's counter reads this within 0.1%, so a wrong timer
/// frequency cannot pass unnoticed.
pub const CALIBRATION_INSTRUCTIONS: u32 = 2_000_000;

/// The parameters of a check run (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckRun {
    /// Warm-up episodes.
    pub warmup_episodes: u32,
    /// Gymnasium seed of warm-up episode `i` is `warmup_seed + i`.
    pub warmup_seed: u32,
    /// Seed of the explained episode.
    pub explain_seed: u32,
    /// Seed of the reservoir's choices.
    pub reservoir_seed: u64,
    /// Steps per episode at most (CartPole-v1 truncates at 500).
    pub max_steps: u32,
    /// Capacity of the reference buffer.
    pub refs: usize,
}

/// The CartPole check run.
pub const CARTPOLE_CHECK: CheckRun = CheckRun {
    warmup_episodes: 3,
    warmup_seed: 1000,
    explain_seed: 2000,
    reservoir_seed: 7,
    max_steps: 500,
    refs: 32,
};

/// The CartPole check run for parts with 16 KiB of RAM (the Cortex-M0 image on QEMU's
/// `microbit`, an nRF51): the same run with 8 references, whose buffer takes 4.3 KiB instead of
/// 17 KiB.
pub const CARTPOLE_CHECK_SMALL: CheckRun = CheckRun { refs: 8, ..CARTPOLE_CHECK };

/// The LunarLander check's parameters: the host plays the warm-up and explained episodes in
/// Box2D with the DQN and records their observations; the device fills its reservoir from the
/// warm-up states and explains every explained state with DeepSHAP
/// ([`super::Controller::act_explain_deep`]). LunarLander-v3 truncates at 1000 steps.
pub const LUNAR_CHECK: CheckRun = CheckRun { max_steps: 1000, ..CARTPOLE_CHECK };

/// The activations check's parameters (the `layers` application): the host's recorded
/// references fill a buffer of [`CARTPOLE_CHECK`]'s 32, then each recorded input is explained.
pub const LAYERS_CHECK: CheckRun = CARTPOLE_CHECK;

/// What a [`CheckRun`] tells its caller as it goes; every method but [`CheckObserver::explained`]
/// does nothing unless the caller wants it.
pub trait CheckObserver {
    /// A fault in warm-up episode `episode` (warm-up steps are acted on, not explained).
    fn warmup_fault(&mut self, _episode: u32, _fault: &FaultReport<F>) {}
    /// Warm-up episode `episode` ended.
    fn warmup_done(&mut self, _episode: u32, _summary: &Summary) {}
    /// A phase of an explained step began (for timing it).
    fn phase(&mut self, _phase: Phase) {}
    /// An explained step: the policy's records, and the tree model's record of the same state
    /// (or why it could not be made).
    fn explained(&mut self, report: &StepReport<F>, tree: Result<Record, ControlError>);
    /// A step of the explained episode with a numerical fault (no records).
    fn fault(&mut self, _fault: &FaultReport<F>) {}
}

/// Why a check run stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CheckError {
    /// A warm-up episode failed.
    WarmUp {
        /// Its index.
        episode: u32,
        /// What failed.
        error: ControlError,
    },
    /// The explained episode failed.
    Explained(ControlError),
}

impl fmt::Display for CheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckError::WarmUp { episode, error } => write!(f, "warm-up episode {episode}: {error}"),
            CheckError::Explained(e) => write!(f, "explained episode: {e}"),
        }
    }
}

impl core::error::Error for CheckError {}

impl CheckRun {
    /// Runs the check on `rig`'s CartPole plant with `controller` (whose buffer the warm-up
    /// fills) and the tree model `danger`; returns the explained episode's summary.
    pub fn run(
        &self,
        rig: &Rig<CartPolePlant>,
        controller: &mut Controller<'_, '_, F>,
        danger: &Ensemble<'_>,
        observer: &mut impl CheckObserver,
    ) -> Result<Summary, CheckError> {
        self.warm_up(rig, controller, observer)?;
        self.explained_episode(rig, controller, danger, observer)
    }

    /// Step 1: the warm-up episodes, seeds `warmup_seed + i`, filling the reference buffer.
    fn warm_up(
        &self,
        rig: &Rig<CartPolePlant>,
        controller: &mut Controller<'_, '_, F>,
        observer: &mut impl CheckObserver,
    ) -> Result<(), CheckError> {
        let mut devices = rig.devices::<F>();
        for episode in 0..self.warmup_episodes {
            rig.replace(CartPolePlant::new(u128::from(self.warmup_seed) + u128::from(episode)));
            let mut sink = |r: &Report<F>| {
                if let Report::Fault(fault) = r {
                    observer.warmup_fault(episode, fault);
                }
            };
            let summary =
                run_episode(&mut devices, controller, Mode::WarmUp, self.max_steps, &mut |_| {}, &mut sink)
                    .map_err(|error| CheckError::WarmUp { episode, error })?;
            observer.warmup_done(episode, &summary);
        }
        Ok(())
    }

    /// Step 2: the explained episode, seed `explain_seed`; every explained state also goes
    /// through the tree model.
    fn explained_episode(
        &self,
        rig: &Rig<CartPolePlant>,
        controller: &mut Controller<'_, '_, F>,
        danger: &Ensemble<'_>,
        observer: &mut impl CheckObserver,
    ) -> Result<Summary, CheckError> {
        let mut devices = rig.devices::<F>();
        rig.replace(CartPolePlant::new(u128::from(self.explain_seed)));
        // The phase hook and the sink both reach the observer; a cell lets both borrow it.
        let observer = core::cell::RefCell::new(observer);
        let mut hook = |phase: Phase| {
            if let Ok(mut o) = observer.try_borrow_mut() {
                o.phase(phase);
            }
        };
        let mut sink = |r: &Report<F>| {
            let Ok(mut o) = observer.try_borrow_mut() else { return };
            match r {
                Report::Explained(step) => {
                    let tree = explain_tree(step.deep.step, danger, &step.state);
                    o.phase(Phase::Tree);
                    o.explained(step, tree)
                }
                Report::Fault(fault) => o.fault(fault),
            }
        };
        run_episode(&mut devices, controller, Mode::Explain, self.max_steps, &mut hook, &mut sink)
            .map_err(CheckError::Explained)
    }
}
