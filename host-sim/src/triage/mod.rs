//! The thesis's search-and-rescue triage ("Towards Explainable Embodied AI", chapter 4) ("Towards Explainable Embodied AI", chapter 4), simulated: seeded missions in an office
//! building ([`building`], [`sim`]), one feature row per mission second with its two labels
//! ([`features`]), and the demo that predicts both labels with the shipped XGBoost models,
//! explains every prediction with TreeSHAP and says why in one to three sentences ([`demo`]).
//!
//! ```
//! use embex_host_sim::triage::{building::MapType, features, sim::{Condition, Mission}};
//! let m = Mission::simulate(7, Condition::TriageSignal, MapType::Medium);
//! let rows = features::rows(0, &m);
//! assert_eq!(rows.len(), 600);
//! assert_eq!(rows[0].knowledge, Condition::TriageSignal.index());
//! ```

pub mod building;
pub mod demo;
pub mod features;
pub mod sim;
