//! The compiled-in models, each written by `embex convert --rust` and compared byte for byte
//! with a fresh conversion by `embex firmware check`: never edited by hand.
//!
//! | module | model | application |
//! |---|---|---|
//! | [`model`] | the CartPole PPO policy (`fixtures/mlp/cartpole_ppo_small`) | `cartpole`, the board examples |
//! | [`danger`] | the CartPole XGBoost danger model (`fixtures/trees/cartpole_xgb`) | `cartpole` |
//! | [`next_victim`] | the triage XGBoost model of `models/triage/next_victim` | `triage` |
//! | [`knowledge`] | the triage XGBoost model of `models/triage/knowledge` | `triage` |
//! | [`lunar`] | the LunarLander DQN (`fixtures/mlp/lunarlander_dqn_trained`) | `lunarlander` |
//! | [`layers_a`] | LeakyReLU, SiLU, GELU, Hardtanh (`fixtures/onnx/mixed_leaky_silu_gelu_hardtanh`) | `layers` |
//! | [`layers_b`] | ELU, SELU, GELU tanh, Softplus (`fixtures/onnx/mixed_elu_selu_gelu_tanh_softplus`) | `layers` |

#[rustfmt::skip]
pub mod danger;
#[rustfmt::skip]
pub mod knowledge;
// The activations application's networks need the core's `more-activations`.
#[cfg(feature = "more-activations")]
#[rustfmt::skip]
pub mod layers_a;
#[cfg(feature = "more-activations")]
#[rustfmt::skip]
pub mod layers_b;
#[rustfmt::skip]
pub mod lunar;
#[rustfmt::skip]
pub mod model;
#[rustfmt::skip]
pub mod next_victim;
