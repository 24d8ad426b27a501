//! embex-core: run small control policies and tree ensembles on a microcontroller and explain
//! every decision there.
//!
//! `#![no_std]`, no heap, no `unsafe`, no panicking paths: anything from outside is checked
//! once by a constructor that returns `Result`, after which inference and attribution cannot
//! fail except on caller-supplied buffers of the wrong size, which are `Err` values too.
//!
//! - [`mlp`]: dense networks over borrowed weights (flash or a validated runtime buffer).
//! - [`background`]: bounded reference buffers (ring, reservoir).
//! - [`shap`]: DeepSHAP, integrated gradients, gradients, exact Shapley values.
//! - [`trees`]: tree ensembles (XGBoost, LightGBM, scikit-learn) and TreeSHAP.
//! - [`explain`]: explanation records and sentence selection.
//! - [`math`], [`quadrature`]: the numeric backend.
//! - [`isa`]: which CPU level the hot kernels run on (the host chooses at run time).
//!
//! The thesis's tasks (CartPole, FourRooms, navigation, the control loop, the triage features)
//! are the `embex-tasks` crate over this one. The host (`embex-host-sim`) runs exactly this
//! code on models it loads at run time.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

#[cfg(test)]
extern crate std;

pub mod background;
pub mod explain;
pub mod isa;
pub mod math;
pub mod mlp;
pub mod quadrature;
pub mod shap;
mod slices;
pub mod trees;
