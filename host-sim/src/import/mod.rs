//! Model importers: files written by the training tools, read into validated models.

pub mod forest;
pub mod grid;
pub mod lightgbm;
pub mod safetensors;
pub mod sklearn;
pub mod xgboost;
