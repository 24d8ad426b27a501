//! The control loop: sense, act, explain, log, over embedded-hal 1.0 traits.
//!
//! Every control step reads the plant's state from a sensor on an I2C bus, runs the policy,
//! drives the actuator (a PWM duty cycle for the force and an output pin for its direction),
//! explains the decision, hands the records to a sink, and waits for the next period.
//!
//! The loop is generic over the traits, so the same code closes the loop on a board, on the
//! Cortex-M4F in QEMU against a simulated plant ([`sim`]), and on the host in the firmware
//! check, which is how the host reproduces the device's records bit for bit.
//!
//! The sensor protocol: at [`SENSOR_ADDRESS`], a write of register [`REG_STATE`] followed by a
//! read returns the observation as little-endian f32 values, then one status byte (bit 0:
//! episode terminated, bit 1: truncated).
//!
//! Numerical faults do not end the loop and never become NaN attributions: a state with a NaN
//! or infinite value, a policy output that is not finite, or an explanation that is not
//! finite is a [`Fault`]. The actuator then gets the safe action (the previous step's action,
//! [`Controller::safe_action`] before the first), the sink gets a [`Report::Fault`] naming the
//! fault, and the loop goes on with the next period. Sensor and actuator failures still end it.

mod check;
pub mod sim;

pub use check::{
    CALIBRATION_INSTRUCTIONS, CARTPOLE_CHECK, CARTPOLE_CHECK_SMALL, CheckError, CheckObserver, CheckRun,
    LAYERS_CHECK, LUNAR_CHECK,
};

use core::fmt;
use embedded_hal::delay::DelayNs;
use embedded_hal::digital::OutputPin;
use embedded_hal::i2c::I2c;
use embedded_hal::pwm::SetDutyCycle;
use embex_core::explain::{ExplainError, Method, Record};
use embex_core::mlp::{Mlp, MlpError};
use embex_core::shap::deep::{self, DeepBackground};
use embex_core::shap::{Attribution, ShapError, exact};

/// I2C address of the state sensor.
pub const SENSOR_ADDRESS: u8 = 0x2C;
/// Register holding the state, then the status byte.
pub const REG_STATE: u8 = 0x00;
/// The control period (50 Hz, CartPole's `tau = 0.02 s`).
pub const PERIOD_MS: u32 = 20;
/// Most state values the sensor protocol carries.
pub const MAX_STATE: usize = 16;

/// Why a control step failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ControlError {
    /// The sensor did not answer.
    Sensor,
    /// The actuator refused a command.
    Actuator,
    /// The policy or its explanation failed.
    Explain(ShapError),
    /// A record could not be built.
    Record(ExplainError),
    /// The state has more values than [`MAX_STATE`].
    StateTooLarge,
    /// A tree model's explanation failed.
    Tree(embex_core::trees::shap::TreeShapError),
}

impl From<ShapError> for ControlError {
    fn from(e: ShapError) -> Self {
        ControlError::Explain(e)
    }
}
impl From<MlpError> for ControlError {
    fn from(e: MlpError) -> Self {
        ControlError::Explain(ShapError::Model(e))
    }
}
impl From<ExplainError> for ControlError {
    fn from(e: ExplainError) -> Self {
        ControlError::Record(e)
    }
}

impl fmt::Display for ControlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ControlError::Sensor => f.write_str("sensor did not answer"),
            ControlError::Actuator => f.write_str("actuator refused the command"),
            ControlError::Explain(e) => write!(f, "explanation failed: {e}"),
            ControlError::Record(e) => write!(f, "record: {e}"),
            ControlError::StateTooLarge => write!(f, "state has more than {MAX_STATE} values"),
            ControlError::Tree(e) => write!(f, "tree explanation failed: {e}"),
        }
    }
}

impl core::error::Error for ControlError {}

/// The episode flags from the sensor's status byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status {
    /// The plant reached a terminal state.
    pub terminated: bool,
    /// The episode hit its time limit.
    pub truncated: bool,
}

impl Status {
    /// True when the episode is over either way.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Reads the state into `state` (F values) and returns the status.
pub fn read_state<I: I2c, const F: usize>(i2c: &mut I, state: &mut [f32; F]) -> Result<Status, ControlError> {
    if F > MAX_STATE {
        return Err(ControlError::StateTooLarge);
    }
    let mut buf = [0u8; 4 * MAX_STATE + 1];
    let buf = buf.get_mut(..4 * F + 1).ok_or(ControlError::StateTooLarge)?;
    i2c.write_read(SENSOR_ADDRESS, &[REG_STATE], buf).map_err(|_| ControlError::Sensor)?;
    let (values, status) = buf.split_at_checked(4 * F).ok_or(ControlError::StateTooLarge)?;
    for (s, b) in state.iter_mut().zip(values.chunks_exact(4)) {
        *s = f32::from_le_bytes([
            b.first().copied().unwrap_or(0),
            b.get(1).copied().unwrap_or(0),
            b.get(2).copied().unwrap_or(0),
            b.get(3).copied().unwrap_or(0),
        ]);
    }
    let flags = status.first().copied().unwrap_or(0);
    Ok(Status { terminated: flags & 1 != 0, truncated: flags & 2 != 0 })
}

/// Drives a two-action force actuator: action 1 pushes right (pin high), 0 pushes left (pin
/// low), at full duty.
pub fn actuate<P: SetDutyCycle, D: OutputPin>(
    pwm: &mut P,
    dir: &mut D,
    action: usize,
) -> Result<(), ControlError> {
    if action == 1 { dir.set_high() } else { dir.set_low() }.map_err(|_| ControlError::Actuator)?;
    pwm.set_duty_cycle_fully_on().map_err(|_| ControlError::Actuator)
}

/// Index of the largest value (the first on ties; NaN never wins).
pub fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    let mut best_v = f32::NEG_INFINITY;
    for (i, &v) in values.iter().enumerate() {
        if v > best_v {
            best = i;
            best_v = v;
        }
    }
    best
}

/// The devices the loop drives.
#[derive(Debug)]
pub struct Devices<I, P, D, L> {
    /// The state sensor.
    pub sensor: I,
    /// The force actuator's PWM channel.
    pub motor: P,
    /// The force direction pin.
    pub direction: D,
    /// Paces the loop.
    pub delay: L,
}

/// Points inside a step where an instrumentation hook is called (the firmware reads its
/// instruction counter there).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// After the state is read, before the policy runs.
    Start,
    /// The action is chosen and sent to the actuator.
    Acted,
    /// DeepSHAP is done.
    DeepShap,
    /// Exact Shapley is done.
    Exact,
    /// TreeSHAP of the tree model is done ([`check::CheckRun`]'s explained episode; after it
    /// the observer writes the step's sentences and frames).
    Tree,
}

/// What [`Controller::act_explain_deep`] did with one step.
#[derive(Debug, Clone, PartialEq)]
pub struct DeepStep {
    /// The action sent (the held one on a fault).
    pub action: usize,
    /// Why the step has no record, if it has none.
    pub fault: Option<Fault>,
    /// The DeepSHAP record of the action's output.
    pub record: Option<Record>,
}

/// What one explained step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport<const F: usize> {
    /// The state the policy saw.
    pub state: [f32; F],
    /// DeepSHAP against the reference buffer.
    pub deep: Record,
    /// Exact interventional Shapley against the same buffer.
    pub exact: Record,
}

/// A numerical fault in one step: what was not finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Fault {
    /// State value `feature` was NaN or infinite; the policy did not run.
    NonFiniteState {
        /// Index of the first such value.
        feature: usize,
    },
    /// The policy's output `output` was NaN or infinite (a finite but extreme state).
    NonFiniteOutput {
        /// Index of the first such output.
        output: usize,
    },
    /// The action was taken, but an attribution or base value came out NaN or infinite, so no
    /// record was made.
    NonFiniteAttribution,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::NonFiniteState { feature } => write!(f, "state value {feature} is not finite"),
            Fault::NonFiniteOutput { output } => write!(f, "policy output {output} is not finite"),
            Fault::NonFiniteAttribution => f.write_str("attribution is not finite"),
        }
    }
}

/// A step that hit a [`Fault`].
#[derive(Debug, Clone, PartialEq)]
pub struct FaultReport<const F: usize> {
    /// Step number within the episode.
    pub step: u32,
    /// The state as read (with the offending value).
    pub state: [f32; F],
    /// What was not finite.
    pub fault: Fault,
    /// The action sent to the actuator.
    pub action: usize,
    /// True when `action` is the safe action rather than the policy's choice.
    pub held: bool,
}

/// What the sink receives each step: an explanation, or a fault.
// Built once per step on the stack and handed to the sink by reference; no_std has no Box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Report<const F: usize> {
    /// An explained step ([`Mode::Explain`] only).
    Explained(StepReport<F>),
    /// A step with a numerical fault (either mode).
    Fault(FaultReport<F>),
}

fn first_non_finite(values: &[f32]) -> Option<usize> {
    values.iter().position(|v| !v.is_finite())
}

fn record_is_finite(r: &Record) -> bool {
    r.base_value.is_finite() && r.attributions.iter().all(|v| v.is_finite())
}

/// A policy of `F` inputs with its reference buffer (Algorithm 1) and working memory, both
/// borrowed (the firmware keeps them in `static`s, off the stack), and at least
/// [`Controller::scratch_needed`] scratch values.
#[derive(Debug)]
pub struct Controller<'m, 'b, const F: usize> {
    policy: Mlp<'m>,
    background: DeepBackground<'b>,
    scratch: &'b mut [f32],
    /// The action taken on a fault before any action was sent in the episode.
    safe: usize,
    /// The action held when a step faults: the last action sent, or `safe`.
    held: usize,
}

impl<'m, 'b, const F: usize> Controller<'m, 'b, F> {
    /// Checks that the buffer and scratch fit `policy`.
    pub fn new(
        policy: Mlp<'m>,
        background: DeepBackground<'b>,
        scratch: &'b mut [f32],
    ) -> Result<Self, ControlError> {
        let needed = Self::scratch_needed(&policy);
        Self::with_scratch(policy, background, scratch, needed)
    }

    /// A controller that explains with DeepSHAP alone ([`Controller::act_explain_deep`]): the
    /// scratch needs only DeepSHAP's [`deep_scratch_len`] (exact Shapley's grows with `2^F`:
    /// 148 KiB for LunarLander's 8 inputs), and [`Controller::explain`] returns
    /// `Err(ScratchTooSmall)` when exact Shapley's does not fit.
    pub fn deep_only(
        policy: Mlp<'m>,
        background: DeepBackground<'b>,
        scratch: &'b mut [f32],
    ) -> Result<Self, ControlError> {
        let needed = deep::scratch_len(&policy);
        Self::with_scratch(policy, background, scratch, needed)
    }

    /// The controller, once `policy` has `F` inputs and `scratch` at least `needed` values.
    fn with_scratch(
        policy: Mlp<'m>,
        background: DeepBackground<'b>,
        scratch: &'b mut [f32],
        needed: usize,
    ) -> Result<Self, ControlError> {
        if policy.inputs() != F {
            return Err(ControlError::Explain(ShapError::StaleCache));
        }
        if scratch.len() < needed {
            return Err(ControlError::Explain(ShapError::ScratchTooSmall { needed, found: scratch.len() }));
        }
        Ok(Controller { policy, background, scratch, safe: 0, held: 0 })
    }

    /// Sets the action taken on a fault before any action was sent in an episode (default 0;
    /// afterwards a fault holds the previous action). Out-of-range values are clamped to the
    /// last output.
    pub fn with_safe_action(mut self, action: usize) -> Self {
        self.safe = action.min(self.policy.outputs().saturating_sub(1));
        self.held = self.safe;
        self
    }

    /// The action a faulting step takes now: the last action sent in this episode, or the
    /// initial safe action.
    pub fn safe_action(&self) -> usize {
        self.held
    }

    /// Starts a new episode: a fault before the first action takes the initial safe action.
    pub fn reset_hold(&mut self) {
        self.held = self.safe;
    }

    /// Scratch values the explanations need for this policy.
    pub fn scratch_needed(policy: &Mlp<'_>) -> usize {
        deep::scratch_len(policy).max(exact::scratch_len(policy))
    }

    /// The policy.
    pub fn policy(&self) -> &Mlp<'m> {
        &self.policy
    }

    /// The reference buffer.
    pub fn background(&self) -> &DeepBackground<'b> {
        &self.background
    }

    /// The policy's outputs and greedy action for `state`.
    pub fn act(&mut self, state: &[f32; F], outputs: &mut [f32]) -> Result<usize, ControlError> {
        self.policy.forward(state, outputs, self.scratch)?;
        Ok(argmax(outputs))
    }

    /// The action for `state`, or the safe action and the fault when the state or the outputs
    /// are not finite. Records the result as the action to hold on a later fault.
    pub fn decide(
        &mut self,
        state: &[f32; F],
        outputs: &mut [f32],
    ) -> Result<(usize, Option<Fault>), ControlError> {
        let decided = if let Some(feature) = first_non_finite(state) {
            (self.held, Some(Fault::NonFiniteState { feature }))
        } else {
            let action = self.act(state, outputs)?;
            match first_non_finite(outputs) {
                Some(output) => (self.held, Some(Fault::NonFiniteOutput { output })),
                None => (action, None),
            }
        };
        self.held = decided.0;
        Ok(decided)
    }

    /// Offers a visited state to the reference buffer.
    pub fn observe(&mut self, state: [f32; F]) -> Result<Option<usize>, ControlError> {
        Ok(self.background.observe(&self.policy, &state)?)
    }

    /// DeepSHAP alone at `state` against the first `refs` references, of output `output` as a
    /// step explains its action ([`deep::deep_shap_output`]; `phi` is outputs x features, the
    /// other outputs' rows NaN): the cost the firmware reports per buffer size.
    pub fn deep_shap_first(
        &mut self,
        refs: usize,
        state: &[f32; F],
        output: usize,
        phi: &mut [f32],
    ) -> Result<(), ControlError> {
        const MAX_O: usize = embex_core::explain::MAX_OUTPUTS;
        let o = self.policy.outputs();
        let (mut base, mut pred) = ([0f32; MAX_O], [0f32; MAX_O]);
        let (base, pred) = (
            base.get_mut(..o).ok_or(ExplainError::TooManyOutputs { found: o })?,
            pred.get_mut(..o).ok_or(ExplainError::TooManyOutputs { found: o })?,
        );
        let refs = self.background.references()?.first(refs);
        let mut out = Attribution::new(o, F, phi, base, pred)?;
        deep::deep_shap_output(&self.policy, &refs, state, output, &mut out, self.scratch)?;
        Ok(())
    }

    /// One step explained with DeepSHAP alone (a recorded episode replayed on the device, such
    /// as LunarLander's, whose 8 inputs make exact Shapley's 256 coalitions too dear per step):
    /// the action for `state` (the held one on a fault, see [`Controller::decide`]), and the
    /// DeepSHAP record of the action's output unless the state, an output or an attribution was
    /// not finite. `hook` sees [`Phase::Acted`] and [`Phase::DeepShap`].
    pub fn act_explain_deep(
        &mut self,
        step: u32,
        state: &[f32; F],
        outputs: &mut [f32],
        hook: &mut impl FnMut(Phase),
    ) -> Result<DeepStep, ControlError> {
        let (action, fault) = self.decide(state, outputs)?;
        hook(Phase::Acted);
        if fault.is_some() {
            return Ok(DeepStep { action, fault, record: None });
        }
        const MAX_O: usize = embex_core::explain::MAX_OUTPUTS;
        let o = self.policy.outputs();
        let mut phi = [0f32; embex_core::explain::MAX_FEATURES * MAX_O];
        let (mut base, mut pred) = ([0f32; MAX_O], [0f32; MAX_O]);
        let (phi, base, pred) = (
            phi.get_mut(..o * F).ok_or(ExplainError::TooManyFeatures { found: F })?,
            base.get_mut(..o).ok_or(ExplainError::TooManyOutputs { found: o })?,
            pred.get_mut(..o).ok_or(ExplainError::TooManyOutputs { found: o })?,
        );
        let refs = self.background.references()?;
        let mut out = Attribution::new(o, F, phi, base, pred)?;
        let record = deep_record(&self.policy, self.scratch, step, &refs, state, action, outputs, &mut out)?;
        hook(Phase::DeepShap);
        Ok(if record_is_finite(&record) {
            DeepStep { action, fault: None, record: Some(record) }
        } else {
            DeepStep { action, fault: Some(Fault::NonFiniteAttribution), record: None }
        })
    }

    /// Explains `action` at `state` with DeepSHAP and exact Shapley; `hook` sees the phases.
    pub fn explain(
        &mut self,
        step: u32,
        state: &[f32; F],
        action: usize,
        outputs: &[f32],
        hook: &mut impl FnMut(Phase),
    ) -> Result<(Record, Record), ControlError> {
        const MAX_O: usize = embex_core::explain::MAX_OUTPUTS;
        let o = self.policy.outputs();
        let mut phi = [0f32; embex_core::explain::MAX_FEATURES * MAX_O];
        let mut base = [0f32; MAX_O];
        let mut pred = [0f32; MAX_O];
        let (phi, base, pred) = (
            phi.get_mut(..o * F).ok_or(ExplainError::TooManyFeatures { found: F })?,
            base.get_mut(..o).ok_or(ExplainError::TooManyOutputs { found: o })?,
            pred.get_mut(..o).ok_or(ExplainError::TooManyOutputs { found: o })?,
        );
        let refs = self.background.references()?;
        let action16 = u16::try_from(action).unwrap_or(u16::MAX);

        let mut out = Attribution::new(o, F, phi, base, pred)?;
        let deep_rec =
            deep_record(&self.policy, self.scratch, step, &refs, state, action, outputs, &mut out)?;
        hook(Phase::DeepShap);

        exact::exact_shapley_refs(&self.policy, &refs, state, &mut out, self.scratch)?;
        let exact_rec = Record::new(
            step,
            Method::ExactShapley,
            action16,
            outputs,
            out.base().get(action).copied().unwrap_or(f32::NAN),
            out.phi(action),
        )?;
        hook(Phase::Exact);
        Ok((deep_rec, exact_rec))
    }
}

/// DeepSHAP of `policy`'s output `action` at `state` against `refs` into `out`, as the
/// record of `action`.
#[allow(clippy::too_many_arguments)]
fn deep_record<const F: usize>(
    policy: &Mlp<'_>,
    scratch: &mut [f32],
    step: u32,
    refs: &deep::References<'_>,
    state: &[f32; F],
    action: usize,
    outputs: &[f32],
    out: &mut Attribution<'_>,
) -> Result<Record, ControlError> {
    // The action's output alone: the record holds nothing else.
    deep::deep_shap_output(policy, refs, state, action, out, scratch)?;
    Ok(Record::new(
        step,
        Method::DeepShap,
        u16::try_from(action).unwrap_or(u16::MAX),
        outputs,
        out.base().get(action).copied().unwrap_or(f32::NAN),
        out.phi(action),
    )?)
}

/// TreeSHAP of a tree model at `state` as a record: for one output group (binary or
/// regression) the margin itself (`action` 0); for several, the group with the largest margin.
/// Values are margins; `step` numbers the record. The attributions are
/// [`embex_core::trees::shap::explain_leaves`]' (f32, no f64 arithmetic: what a single-precision FPU
/// runs fast), so the model's trees must be at most
/// [`embex_core::trees::shap::LEAVES_MAX_DEPTH`] deep (deeper is `Err`).
pub fn explain_tree(
    step: u32,
    model: &embex_core::trees::Ensemble<'_>,
    state: &[f32],
) -> Result<Record, ControlError> {
    const MAX_O: usize = embex_core::explain::MAX_OUTPUTS;
    const MAX_F: usize = embex_core::explain::MAX_FEATURES;
    let (g, f) = (model.groups(), model.features());
    let mut phi = [0f32; MAX_F * MAX_O];
    let (mut base, mut margin) = ([0f32; MAX_O], [0f32; MAX_O]);
    let phi = phi.get_mut(..g * f).ok_or(ExplainError::TooManyFeatures { found: f })?;
    let base = base.get_mut(..g).ok_or(ExplainError::TooManyOutputs { found: g })?;
    let margin = margin.get_mut(..g).ok_or(ExplainError::TooManyOutputs { found: g })?;
    let mut out = Attribution::new(g, f, phi, base, margin)?;
    embex_core::trees::shap::explain_leaves(model, state, &mut out).map_err(ControlError::Tree)?;
    let group = argmax(out.prediction());
    let action = u16::try_from(group).unwrap_or(u16::MAX);
    let base_value = out.base().get(group).copied().unwrap_or(f32::NAN);
    Ok(Record::new(step, Method::TreeShap, action, out.prediction(), base_value, out.phi(group))?)
}

/// Whether an episode fills the reference buffer or is explained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Mode {
    /// Act and offer every state to the buffer (Algorithm 1's rollouts).
    WarmUp,
    /// Act and explain every step against the (fixed) buffer.
    Explain,
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Summary {
    /// Steps taken (the episode's return for CartPole).
    pub steps: u32,
    /// Steps that hit a [`Fault`] (each was reported to the sink).
    pub faults: u32,
    /// The final status.
    pub status: Status,
}

/// Runs one episode of at most `max_steps` steps. In [`Mode::Explain`] every step's report goes
/// to `sink`; in either mode every faulting step's [`Report::Fault`] does (see the module doc).
/// `hook` sees the phases of each step.
pub fn run_episode<I, P, D, L, const F: usize>(
    devices: &mut Devices<I, P, D, L>,
    controller: &mut Controller<'_, '_, F>,
    mode: Mode,
    max_steps: u32,
    hook: &mut impl FnMut(Phase),
    sink: &mut impl FnMut(&Report<F>),
) -> Result<Summary, ControlError>
where
    I: I2c,
    P: SetDutyCycle,
    D: OutputPin,
    L: DelayNs,
{
    let mut state = [0f32; F];
    let mut outputs = [0f32; embex_core::explain::MAX_OUTPUTS];
    let o = controller.policy().outputs();
    let outputs = outputs.get_mut(..o).ok_or(ExplainError::TooManyOutputs { found: o })?;
    let (mut steps, mut faults) = (0, 0);
    controller.reset_hold();
    let mut status = read_state(&mut devices.sensor, &mut state)?;
    while !status.done() && steps < max_steps {
        hook(Phase::Start);
        let (action, fault) = controller.decide(&state, outputs)?;
        actuate(&mut devices.motor, &mut devices.direction, action)?;
        hook(Phase::Acted);
        let report = match (fault, mode) {
            (Some(fault), _) => {
                Some(Report::Fault(FaultReport { step: steps, state, fault, action, held: true }))
            }
            (None, Mode::WarmUp) => {
                controller.observe(state)?;
                None
            }
            (None, Mode::Explain) => {
                let (deep, exact) = controller.explain(steps, &state, action, outputs, hook)?;
                Some(if record_is_finite(&deep) && record_is_finite(&exact) {
                    Report::Explained(StepReport { state, deep, exact })
                } else {
                    Report::Fault(FaultReport {
                        step: steps,
                        state,
                        fault: Fault::NonFiniteAttribution,
                        action,
                        held: false,
                    })
                })
            }
        };
        if let Some(report) = report {
            if matches!(report, Report::Fault(_)) {
                faults += 1;
            }
            sink(&report);
        }
        devices.delay.delay_ms(PERIOD_MS);
        steps += 1;
        status = read_state(&mut devices.sensor, &mut state)?;
    }
    Ok(Summary { steps, faults, status })
}

/// [`Controller::scratch_needed`] as a `const fn` of the network's shape, to size a `static`.
pub const fn scratch_len(inputs: usize, layer_outputs: &[usize]) -> usize {
    let deep = deep::scratch_len_for(inputs, layer_outputs);
    let exact = exact::scratch_len_for(inputs, layer_outputs);
    if deep > exact { deep } else { exact }
}

/// Scratch values of a [`Controller::deep_only`] for a policy of `inputs` inputs and these
/// layer widths, as a constant.
pub const fn deep_scratch_len(inputs: usize, layer_outputs: &[usize]) -> usize {
    deep::scratch_len_for(inputs, layer_outputs)
}

#[cfg(test)]
mod tests {
    use super::sim::{CartPolePlant, Plant, Rig};
    use super::*;
    use crate::env::Environment;
    use crate::env::cartpole::{CartPole, Push};
    use embex_core::background::Admission;
    use embex_core::mlp::{Activation, Layer};
    use embex_core::shap::deep::ReferenceStore;
    use std::vec;
    use std::vec::Vec;

    /// A fixed 4-8-2 tanh policy with a clear preference (push towards the pole's lean).
    fn weights() -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let w1: Vec<f32> = (0..32).map(|i| ((i * 7 % 11) as f32 - 5.0) / 10.0).collect();
        let b1 = vec![0.0; 8];
        let mut w2: Vec<f32> = (0..16).map(|i| ((i * 5 % 7) as f32 - 3.0) / 10.0).collect();
        // Make the pole angle dominate through unit 0.
        w2[8] = 2.0;
        (w1, b1, w2, vec![0.0, 0.0])
    }

    /// The `const fn` sizes are the runtime sizes (one formula per method): equal for ReLU
    /// networks, at least as large for any other activation.
    #[test]
    fn const_scratch_sizes_cover_the_runtime_ones() {
        let shapes: [&[usize]; 5] = [&[2], &[8, 2], &[64, 64, 2], &[128, 64, 32, 4], &[300, 5]];
        for inputs in [1usize, 4, 8, 13] {
            for outputs in shapes {
                let mut layers = Vec::new();
                let mut params = Vec::new();
                let mut width = inputs;
                for &n in outputs {
                    params.push((vec![0.0f32; width * n], vec![0.0f32; n], width, n));
                    width = n;
                }
                for activation in [Activation::Relu, Activation::Tanh] {
                    layers.clear();
                    for (i, (w, b, fan_in, n)) in params.iter().enumerate() {
                        let act = if i + 1 == params.len() { Activation::Identity } else { activation };
                        layers.push(Layer::new(*fan_in, *n, w, b, act).unwrap());
                    }
                    let mlp = Mlp::new(&layers).unwrap();
                    let (runtime_deep, const_deep) =
                        (deep::scratch_len(&mlp), deep::scratch_len_for(inputs, outputs));
                    assert!(const_deep >= runtime_deep, "{inputs} {outputs:?}");
                    if activation == Activation::Relu || !cfg!(feature = "shared-pattern") {
                        assert_eq!(const_deep, runtime_deep, "{inputs} {outputs:?} {activation:?}");
                    }
                    assert_eq!(exact::scratch_len(&mlp), exact::scratch_len_for(inputs, outputs));
                    assert!(scratch_len(inputs, outputs) >= Controller::<4>::scratch_needed(&mlp));
                }
            }
        }
    }

    #[test]
    fn the_simulated_devices_reproduce_the_environment() {
        let (w1, b1, w2, b2) = weights();
        let layers = [
            Layer::new(4, 8, &w1, &b1, Activation::Tanh).unwrap(),
            Layer::new(8, 2, &w2, &b2, Activation::Identity).unwrap(),
        ];
        let mlp = Mlp::new(&layers).unwrap();
        const T: usize = embex_core::mlp::trace_len(&[8, 2]);
        let mut store: ReferenceStore<8, 4, T> = ReferenceStore::new();
        let (inputs, traces) = store.slices();
        let background = DeepBackground::new(&mlp, inputs, traces, Admission::Reservoir, 1).unwrap();
        let mut scratch = vec![0.0; scratch_len(4, &[8, 2])];
        assert_eq!(scratch.len(), Controller::<4>::scratch_needed(&mlp));
        let mut ctl = Controller::new(mlp, background, &mut scratch).unwrap();

        let rig: Rig<CartPolePlant> = Rig::new(CartPolePlant::new(5));
        let mut dev = rig.devices::<4>();
        let warm = run_episode(&mut dev, &mut ctl, Mode::WarmUp, 500, &mut |_| {}, &mut |_| {}).unwrap();
        assert!(warm.steps > 0);
        assert_eq!(ctl.background().admitter().seen(), u64::from(warm.steps));

        rig.replace(CartPolePlant::new(6));
        let mut reports = Vec::new();
        let mut phases = Vec::new();
        let run =
            run_episode(&mut dev, &mut ctl, Mode::Explain, 500, &mut |p| phases.push(p), &mut |r| match r {
                Report::Explained(r) => reports.push(r.clone()),
                Report::Fault(f) => panic!("unexpected fault {f:?}"),
            })
            .unwrap();
        assert_eq!(run.faults, 0);
        assert_eq!(reports.len() as u32, run.steps);
        assert_eq!(phases.len() as u32, 4 * run.steps);

        // Driving the environment directly with the logged actions gives the logged states.
        let mut env: CartPole = CartPole::new(6);
        for r in &reports {
            assert_eq!(env.observation(), r.state);
            let push = if r.deep.action == 1 { Push::Right } else { Push::Left };
            env.step(push);
        }
        assert_eq!(rig.with_plant(|p| p.observation()).unwrap(), env.observation());

        // Every record is additive: base + sum(phi) == the chosen output.
        for r in &reports {
            for rec in [&r.deep, &r.exact] {
                let sum: f32 = rec.attributions.iter().sum();
                assert!((rec.base_value + sum - rec.prediction()).abs() < 1e-4, "{rec:?}");
            }
        }
    }

    /// A DeepSHAP-only controller gives the very DeepSHAP record `explain` gives, with a
    /// scratch too small for exact Shapley (whose `explain` is then an `Err`, not a panic), and
    /// no record for a non-finite state. An 8-input tanh policy: exact Shapley's 256 coalitions
    /// need far more scratch than DeepSHAP.
    #[test]
    fn deep_only_steps_match_the_full_controller() {
        let w1: Vec<f32> = (0..64).map(|i| ((i * 7 % 13) as f32 - 6.0) / 8.0).collect();
        let b1: Vec<f32> = (0..8).map(|i| (i as f32 - 4.0) / 20.0).collect();
        let w2: Vec<f32> = (0..16).map(|i| ((i * 5 % 9) as f32 - 4.0) / 5.0).collect();
        let b2 = [0.1f32, -0.1];
        let layers = [
            Layer::new(8, 8, &w1, &b1, Activation::Tanh).unwrap(),
            Layer::new(8, 2, &w2, &b2, Activation::Identity).unwrap(),
        ];
        let mlp = Mlp::new(&layers).unwrap();
        let state = |k: u32| -> [f32; 8] {
            core::array::from_fn(|f| (((k * 31 + f as u32 * 17) % 23) as f32 - 11.0) / 7.0)
        };
        const T: usize = embex_core::mlp::trace_len(&[8, 2]);
        // Under Miri (about 1000 times slower) two references, fewer states and one step.
        const N: usize = if cfg!(miri) { 2 } else { 8 };
        let (mut full_store, mut deep_store): (ReferenceStore<N, 8, T>, ReferenceStore<N, 8, T>) =
            (ReferenceStore::new(), ReferenceStore::new());
        let mut full_scratch = vec![0.0; scratch_len(8, &[8, 2])];
        let mut deep_scratch = vec![0.0; deep_scratch_len(8, &[8, 2])];
        assert!(deep_scratch.len() < full_scratch.len());
        let (i, t) = full_store.slices();
        let bg = DeepBackground::new(&mlp, i, t, Admission::Reservoir, 3).unwrap();
        let mut full = Controller::new(mlp, bg, &mut full_scratch).unwrap();
        let (i, t) = deep_store.slices();
        let bg = DeepBackground::new(&mlp, i, t, Admission::Reservoir, 3).unwrap();
        assert!(matches!(
            Controller::<8>::new(mlp, bg, &mut deep_scratch),
            Err(ControlError::Explain(ShapError::ScratchTooSmall { .. }))
        ));
        let (i, t) = deep_store.slices();
        let bg = DeepBackground::new(&mlp, i, t, Admission::Reservoir, 3).unwrap();
        let mut deep_only = Controller::deep_only(mlp, bg, &mut deep_scratch).unwrap();
        let (warm, steps) = if cfg!(miri) { (4, 1) } else { (40, 20) };
        for k in 0..warm {
            full.observe(state(k)).unwrap();
            deep_only.observe(state(k)).unwrap();
        }
        let (mut out_a, mut out_b) = ([0f32; 2], [0f32; 2]);
        let mut actions = [0usize; 2];
        for step in 0..steps {
            let s = state(100 + step);
            let mut phases = Vec::new();
            let done = deep_only.act_explain_deep(step, &s, &mut out_b, &mut |p| phases.push(p)).unwrap();
            assert_eq!(phases, [Phase::Acted, Phase::DeepShap]);
            let action = full.act(&s, &mut out_a).unwrap();
            let (deep, _) = full.explain(step, &s, action, &out_a, &mut |_| {}).unwrap();
            assert_eq!((done.action, done.fault), (action, None));
            assert_eq!(done.record.as_ref(), Some(&deep));
            actions[action] += 1;
        }
        if !cfg!(miri) {
            assert!(actions[0] > 0 && actions[1] > 0, "both actions explained: {actions:?}");
        }
        let s = state(7);
        assert!(matches!(
            deep_only.explain(0, &s, 0, &out_b, &mut |_| {}),
            Err(ControlError::Explain(ShapError::ScratchTooSmall { .. }))
        ));
        let mut bad = s;
        bad[2] = f32::NAN;
        let held = deep_only.safe_action();
        let done = deep_only.act_explain_deep(20, &bad, &mut out_b, &mut |_| {}).unwrap();
        assert_eq!(done.fault, Some(Fault::NonFiniteState { feature: 2 }));
        assert_eq!((done.action, done.record), (held, None));
    }

    /// CartPole whose sensor reads `value` in state slot `slot` at the listed steps.
    struct Glitchy {
        inner: CartPolePlant,
        steps: u32,
        at: Vec<u32>,
        slot: usize,
        value: f32,
    }

    impl Plant<4> for Glitchy {
        fn observation(&self) -> [f32; 4] {
            let mut o = self.inner.observation();
            if self.at.contains(&self.steps) {
                o[self.slot] = self.value;
            }
            o
        }
        fn status(&self) -> Status {
            self.inner.status()
        }
        fn step(&mut self, action: usize) {
            self.steps += 1;
            self.inner.step(action);
        }
    }

    fn faulting_run(mode: Mode, value: f32, at: Vec<u32>) -> (Summary, Vec<Report<4>>) {
        let (w1, b1, w2, b2) = weights();
        let layers = [
            Layer::new(4, 8, &w1, &b1, Activation::Tanh).unwrap(),
            Layer::new(8, 2, &w2, &b2, Activation::Identity).unwrap(),
        ];
        let mlp = Mlp::new(&layers).unwrap();
        const T: usize = embex_core::mlp::trace_len(&[8, 2]);
        let mut store: ReferenceStore<8, 4, T> = ReferenceStore::new();
        let (inputs, traces) = store.slices();
        let background = DeepBackground::new(&mlp, inputs, traces, Admission::Ring, 1).unwrap();
        let mut scratch = vec![0.0; scratch_len(4, &[8, 2])];
        let mut ctl = Controller::new(mlp, background, &mut scratch).unwrap().with_safe_action(1);
        // Fill the buffer with clean states first.
        let rig = Rig::new(Glitchy { inner: CartPolePlant::new(3), steps: 0, at: vec![], slot: 2, value });
        let mut dev = rig.devices::<4>();
        run_episode(&mut dev, &mut ctl, Mode::WarmUp, 20, &mut |_| {}, &mut |_| {}).unwrap();
        rig.replace(Glitchy { inner: CartPolePlant::new(4), steps: 0, at, slot: 2, value });
        let mut reports = Vec::new();
        let summary =
            run_episode(&mut dev, &mut ctl, mode, 40, &mut |_| {}, &mut |r| reports.push(r.clone())).unwrap();
        (summary, reports)
    }

    #[test]
    fn non_finite_state_holds_the_previous_action_and_reports_a_fault() {
        for value in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let (summary, reports) = faulting_run(Mode::Explain, value, vec![0, 5, 6, 9]);
            assert!(summary.steps > 9, "a fault does not end the episode ({summary:?})");
            assert_eq!(summary.faults, 4);
            assert_eq!(reports.len() as u32, summary.steps, "the sink sees every step");
            let mut previous: Option<usize> = None;
            for (i, r) in reports.iter().enumerate() {
                match r {
                    Report::Fault(f) => {
                        assert!([0, 5, 6, 9].contains(&(i as u32)), "fault at {i}");
                        assert_eq!(f.step, i as u32);
                        assert_eq!(f.fault, Fault::NonFiniteState { feature: 2 });
                        assert!(f.held);
                        // The first step holds the configured safe action, later ones the last.
                        assert_eq!(f.action, previous.unwrap_or(1));
                        assert!(f.state[2].to_bits() == value.to_bits());
                        previous = Some(f.action);
                    }
                    Report::Explained(e) => {
                        assert!(e.state.iter().all(|v| v.is_finite()));
                        for rec in [&e.deep, &e.exact] {
                            assert!(rec.attributions.iter().all(|v| v.is_finite()), "{rec:?}");
                            assert!(rec.base_value.is_finite());
                        }
                        previous = Some(usize::from(e.deep.action));
                    }
                }
            }
        }
    }

    #[test]
    fn non_finite_state_during_warm_up_is_reported_and_not_stored() {
        let (summary, reports) = faulting_run(Mode::WarmUp, f32::NAN, vec![1, 2]);
        assert_eq!(summary.faults, 2);
        assert_eq!(reports.len(), 2, "warm-up reports faults only");
        assert!(reports.iter().all(|r| matches!(r, Report::Fault(f) if f.held)));
    }

    #[test]
    fn extreme_finite_state_that_overflows_the_policy_is_a_fault() {
        let (summary, reports) = faulting_run(Mode::Explain, f32::MAX, vec![3]);
        // tanh saturates, so f32::MAX in one input may still give finite outputs; either way no
        // record may carry a non-finite value.
        for r in &reports {
            if let Report::Explained(e) = r {
                for rec in [&e.deep, &e.exact] {
                    assert!(rec.attributions.iter().chain([&rec.base_value]).all(|v| v.is_finite()));
                }
            }
        }
        assert!(summary.steps > 3);
    }
}
