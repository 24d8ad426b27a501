//! embex-io: every format between embex and the outside world, over embex-core.
//!
//! Models come in through checked constructors and leave as the core's validated types; tables
//! of inputs come in and tables of attributions go out; the firmware's record frames are
//! decoded; models become Rust source for the firmware. Every error names the file and the
//! problem in one line ([`Error`]). The `embex` command line, the tests, the fuzz targets and
//! the Python package reach the formats only through this crate.
//!
//! | module | what |
//! |---|---|
//! | [`mlp`] | dense networks: safetensors (`nn.Sequential`, stable-baselines3 PPO/DQN), stable-baselines3 `model.zip` (PPO, A2C, DQN, SAC, TD3) |
//! | [`torch`] | `torch.save` zip checkpoints of state dicts (no code run) |
//! | [`pickle`] | a safe reader of Python pickles (data only, nothing is called): state dicts, numpy arrays |
//! | [`trees`] | XGBoost JSON and UBJSON, LightGBM text, CatBoost JSON (oblivious trees), scikit-learn (`tools/export_sklearn.py`), embex's blob; the input grid |
//! | [`table`] | CSV tables in, attribution tables out (atomic writes) |
//! | [`explain`] | a model and a table to attribution rows (DeepSHAP, IG, gradients, exact Shapley, TreeSHAP) |
//! | [`stream`] | long tables: chunks read, explained in parallel and written in order to CSV or Parquet |
//! | [`frames`] | the firmware's record frames, with missing sequence numbers reported |
//! | [`codegen`] | Rust source of a model for the firmware's flash |
//! | [`limits`] | what each reader may take: file sizes, caps checked before allocating (`docs/limits.md`) |
//!
//! ```
//! use embex_io::{explain::{TreeAlgorithm, TreeJob}, table::{self, Table}, trees};
//! # let dir = std::env::temp_dir().join(format!("embex-io-lib-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! # let (model_path, data_path) = (dir.join("m.txt"), dir.join("x.csv"));
//! # std::fs::write(&model_path, "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\n\
//! #     max_feature_idx=0\nobjective=regression\nfeature_names=x\n\nTree=0\nnum_leaves=2\nnum_cat=0\n\
//! #     split_feature=0\nthreshold=0.5\ndecision_type=2\nleft_child=-1\nright_child=-2\n\
//! #     leaf_value=-1 1\nleaf_count=3 3\ninternal_count=6\n\nend of trees\n").unwrap();
//! # std::fs::write(&data_path, "x\n0.25\n0.75\n").unwrap();
//! let model = trees::load(&model_path, None)?;
//! let (data, warnings) = trees::load_data(&model, &data_path)?;
//! assert!(warnings.is_empty());
//! let job = TreeJob::new(model, data, None, TreeAlgorithm::Fast)?;
//! let rows = job.run()?;
//! // Path-dependent TreeSHAP of a stump: base value 0 (3 and 3 samples), phi = -1 and +1.
//! assert_eq!((rows[0].base_value, rows[0].phi[0], rows[1].phi[0]), (0.0, -1.0, 1.0));
//! let csv = table::render_attributions(&job.data.names, &rows);
//! assert!(csv.starts_with("row,output,base_value,prediction,x\n"));
//! # Ok::<(), embex_io::Error>(())
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod codegen;
mod dtype;
pub mod error;
pub mod explain;
pub mod frames;
pub mod interactions;
pub mod limits;
pub mod mlp;
#[cfg(feature = "parquet")]
pub mod parquet;
pub mod pickle;
pub mod stream;
pub mod table;
pub mod torch;
pub mod trees;

pub use error::{Error, Result};
