//! The thesis's search-and-rescue triage ("Towards Explainable Embodied AI", chapter 4),
//! simulated: seeded missions in an office building ([`building`], [`mission`]) and one feature
//! row per mission second with its two labels ([`features`]). The demo that predicts both labels
//! with the shipped XGBoost models, explains them and says why is [`crate::demos::triage`].
//!
//! ```
//! use embex_host_sim::sim::triage::{building::MapType, features, mission::{Condition, Mission}};
//! let m = Mission::simulate(7, Condition::TriageSignal, MapType::Medium);
//! let rows = features::rows(0, &m);
//! assert_eq!(rows.len(), 600);
//! assert_eq!(rows[0].knowledge, Condition::TriageSignal.index());
//! ```

pub mod building;
pub mod features;
pub mod mission;
