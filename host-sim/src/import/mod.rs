//! Model importers: files written by the training tools, read into validated models.

pub mod safetensors;
