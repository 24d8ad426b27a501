//! The thesis's demos ("Towards Explainable Embodied AI"), each with its run and its figures,
//! over the [`crate::plot`] kit, the [`crate::sim`] simulators and embex-tasks.
//!
//! | demo | thesis | `embex` |
//! |---|---|---|
//! | [`control`] | chapter 3, Algorithm 1: DeepSHAP of a policy against a buffer of its rollout states (CartPole-v1 PPO, LunarLander-v3 DQN) | `demo cartpole`, `demo lunarlander` |
//! | [`triage`] | chapter 4: the rescuer's strategy predicted by trees over count features, TreeSHAP and sentences | `triage demo`, `demo triage` |
//! | [`objectnav`] | chapter 5, Algorithm 2: embedding-guided object search | `demo objectnav` |
//! | [`goal`] | chapter 6: the goal rule with frontiers | `demo goal` |
//! | [`fourrooms`] | chapter 7: frontier exploration in FourRooms with clutter | `demo fourrooms` |
//!
//! CartPole and LunarLander share one module: Algorithm 1 is one protocol, and the two demos
//! differ only in their shipped policy and how often exact Shapley values are computed.

pub mod control;
pub mod fourrooms;
pub mod goal;
pub mod objectnav;
pub mod triage;
