//! Discrete-action control tasks for training and the demo: an environment, its names, and
//! greedy rollouts of a dense policy in it.
//!
//! Every task runs a core [`Environment`] (the code the firmware runs), with the C library's
//! trigonometry on the host ([`crate::sim::env`]). The policy is greedy: the action is the index of
//! the largest output (logit or Q-value), as `embex_tasks::control::argmax` picks it on the device.
//!
//! Rollouts are generic over any environment whose observation is a slice of f32 and whose action
//! converts from an index, so a new environment needs one arm in [`Task::episode`] and its names.
//!
//! Environments that are not `Send` (LunarLander's Box2D world) are fine: every episode builds
//! its own environment on the thread that runs it.

use crate::sim::env::{EnvId, GymCartPole};
#[cfg(feature = "lunarlander")]
use crate::sim::lunarlander::LunarLander;
use embex_core::mlp::Mlp;
use embex_io::error::{Error, Result};
use embex_tasks::control::argmax;
use embex_tasks::env::Environment;
use embex_tasks::env::cartpole;

/// LunarLander-v3's observation names, in Gymnasium's order, and action names, by index.
pub use embex_tasks::env::lunarlander::{
    ACTION_NAMES as LUNAR_ACTION_NAMES, OBSERVATION_NAMES as LUNAR_OBSERVATION_NAMES,
};

/// The error for an environment this build of the CLI leaves out.
#[cfg(not(feature = "lunarlander"))]
pub fn not_built(env: EnvId) -> Error {
    Error::usage(format!(
        "{env}: this embex was built without LunarLander (Box2D); rebuild with `--features lunarlander` (needs a C++ compiler)"
    ))
}

/// A control task the host can train on and explain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    /// The environment.
    pub env: EnvId,
}

impl Task {
    /// The task for `env`; an error naming what is missing when the environment is not built in.
    pub fn new(env: EnvId) -> Result<Task> {
        match env {
            EnvId::CartPoleV1 => Ok(Task { env }),
            #[cfg(feature = "lunarlander")]
            EnvId::LunarLanderV3 => Ok(Task { env }),
            #[cfg(not(feature = "lunarlander"))]
            EnvId::LunarLanderV3 => Err(not_built(env)),
        }
    }

    /// Observation names, in input order.
    pub fn observation_names(&self) -> &'static [&'static str] {
        match self.env {
            EnvId::CartPoleV1 => &cartpole::OBSERVATION_NAMES,
            EnvId::LunarLanderV3 => &LUNAR_OBSERVATION_NAMES,
        }
    }

    /// Action names, by index.
    pub fn action_names(&self) -> &'static [&'static str] {
        match self.env {
            EnvId::CartPoleV1 => &cartpole::ACTION_NAMES,
            EnvId::LunarLanderV3 => &LUNAR_ACTION_NAMES,
        }
    }

    /// The mean return over 100 episodes that counts as solved (Gymnasium's `reward_threshold`).
    pub fn target_return(&self) -> f64 {
        match self.env {
            EnvId::CartPoleV1 => 475.0,
            EnvId::LunarLanderV3 => 200.0,
        }
    }

    /// The validation mean return at which training stops: the target plus a margin, so that
    /// the separate test episodes clear the target too.
    pub fn stop_return(&self) -> f64 {
        match self.env {
            EnvId::CartPoleV1 => 495.0,
            EnvId::LunarLanderV3 => 220.0,
        }
    }

    /// Checks that `policy` maps this task's observations to its actions.
    pub fn check_policy(&self, policy: &Mlp<'_>, path: &std::path::Path) -> Result<()> {
        let (f, a) = (self.observation_names().len(), self.action_names().len());
        if policy.inputs() != f || policy.outputs() != a {
            return Err(Error::file(
                path,
                format!(
                    "the policy has {} inputs and {} outputs; {} needs {f} inputs and {a} outputs",
                    policy.inputs(),
                    policy.outputs(),
                    self.env
                ),
            ));
        }
        Ok(())
    }

    /// Runs one greedy episode from `reset(seed)`; `visit(observation, outputs, action)` is called
    /// before every step. Returns the undiscounted return.
    pub fn episode(
        &self,
        policy: &Mlp<'_>,
        seed: u64,
        visit: impl FnMut(&[f32], &[f32], usize),
    ) -> Result<Episode> {
        match self.env {
            EnvId::CartPoleV1 => {
                let mut env = GymCartPole::new(u128::from(seed));
                greedy_episode(&mut env, policy, visit)
            }
            #[cfg(feature = "lunarlander")]
            EnvId::LunarLanderV3 => {
                let mut env = LunarLander::new(u128::from(seed));
                greedy_episode(&mut env, policy, visit)
            }
            #[cfg(not(feature = "lunarlander"))]
            EnvId::LunarLanderV3 => Err(not_built(self.env)),
        }
    }

    /// Most steps an episode can take (Gymnasium's `TimeLimit`).
    pub fn max_episode_steps(&self) -> usize {
        match self.env {
            EnvId::CartPoleV1 => cartpole::MAX_EPISODE_STEPS as usize,
            EnvId::LunarLanderV3 => embex_tasks::env::lunarlander::MAX_EPISODE_STEPS as usize,
        }
    }
}

/// What an episode gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// Sum of rewards.
    pub ret: f64,
    /// Steps taken.
    pub steps: usize,
}

/// Most steps an episode may take before the rollout gives up (every built-in environment
/// truncates well before).
pub const MAX_STEPS: usize = 100_000;

/// A greedy episode of `policy` in `env` as it was reset.
pub fn greedy_episode<E>(
    env: &mut E,
    policy: &Mlp<'_>,
    mut visit: impl FnMut(&[f32], &[f32], usize),
) -> Result<Episode>
where
    E: Environment,
    E::Observation: AsRef<[f32]>,
    E::Action: TryFrom<i64>,
{
    let mut out = vec![0.0; policy.outputs()];
    let mut scratch = vec![0.0; policy.trace_len()];
    let mut obs = env.observation();
    let mut ret = 0.0;
    for steps in 0..MAX_STEPS {
        policy.forward(obs.as_ref(), &mut out, &mut scratch).map_err(Error::usage)?;
        let action = argmax(&out);
        visit(obs.as_ref(), &out, action);
        let a = E::Action::try_from(action as i64)
            .map_err(|_| Error::usage(format!("action {action} out of range")))?;
        let step = env.step(a);
        ret += step.reward;
        obs = step.observation;
        if step.done() {
            return Ok(Episode { ret, steps: steps + 1 });
        }
    }
    Ok(Episode { ret, steps: MAX_STEPS })
}
