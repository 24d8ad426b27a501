//! `embexplain._embex`: the native half of the Python package `embexplain`.
//!
//! Thin bindings over embex-io and embex-core: a network or a tree ensemble is loaded (from a
//! file, or from the tensors and model bytes the Python half takes out of live torch,
//! stable-baselines3, XGBoost, LightGBM, CatBoost and scikit-learn objects) into the same
//! checked types the `embex` CLI and the firmware use, and tables of rows are explained by the
//! same code (`embex_io::explain`). Nothing here computes an attribution itself. The GIL is
//! released while the core works; rows are spread over a rayon pool of `n_threads` threads.
//! Every error is a Python exception carrying the one-line message the CLI prints.

#![forbid(unsafe_code)]

use embex_core::mlp::Activation;
use embex_io::explain::{MlpJob, MlpMethod, TreeAlgorithm, TreeJob};
use embex_io::frames;
use embex_io::mlp::{self, DenseParams, MlpModel, ObsNormalization};
use embex_io::stream;
use embex_io::table::{AttributionRow, Table, width_error};
use embex_io::torch::{StateDict, Tensor};
use embex_io::trees::{self, TreeFormat, TreeModel};
use numpy::{
    IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// An embex-io error as `ValueError` with the CLI's one-line message.
fn value_error(e: embex_io::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// An error of reading `path`: `FileNotFoundError` when it does not exist, else `ValueError`;
/// the message is the CLI's in both cases.
fn file_error(path: &Path, e: embex_io::Error) -> PyErr {
    if !path.exists() { PyFileNotFoundError::new_err(e.to_string()) } else { value_error(e) }
}

/// A contiguous row-major view of a 2-D array.
fn slice2<'a, T: numpy::Element>(a: &'a PyReadonlyArray2<'_, T>, what: &str) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| PyValueError::new_err(format!("{what}: expected a C-contiguous array")))
}

fn names(n: usize) -> Vec<String> {
    (0..n).map(|i| format!("x{i}")).collect()
}

/// Most threads a pool may have: more is a mistake (a count meant for something else), and
/// would start that many threads before failing.
const MAX_THREADS: usize = 1024;

/// A thread pool of `n` threads, made once per size (`n = 0`: one thread per core).
fn pool(n: usize) -> PyResult<Arc<rayon::ThreadPool>> {
    if n > MAX_THREADS {
        return Err(PyValueError::new_err(format!("n_threads={n}: at most {MAX_THREADS}")));
    }
    static POOLS: OnceLock<Mutex<HashMap<usize, Arc<rayon::ThreadPool>>>> = OnceLock::new();
    let mut pools = POOLS.get_or_init(Default::default).lock().unwrap_or_else(|p| p.into_inner());
    if let Some(p) = pools.get(&n) {
        return Ok(p.clone());
    }
    let p = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .thread_name(|i| format!("embex-{i}"))
        .build()
        .map_err(|e| PyValueError::new_err(format!("n_threads={n}: cannot start the threads: {e}")))?;
    let p = Arc::new(p);
    pools.insert(n, p.clone());
    Ok(p)
}

/// Attribution rows as flat arrays: phi `(rows, outputs, features)`, base value and prediction
/// `(rows, outputs)`.
fn flatten(rows: &[AttributionRow], outputs: usize, features: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut phi = Vec::with_capacity(rows.len() * features);
    let mut base = Vec::with_capacity(rows.len());
    let mut pred = Vec::with_capacity(rows.len());
    for r in rows {
        phi.extend_from_slice(&r.phi);
        base.push(r.base_value);
        pred.push(r.prediction);
    }
    debug_assert_eq!(base.len() % outputs.max(1), 0);
    debug_assert_eq!(phi.len(), base.len() * features);
    (phi, base, pred)
}

/// A layer for pickling: weight, bias, activation name.
type LayerArrays<'py> = (Bound<'py, numpy::PyArray2<f32>>, Bound<'py, PyArray1<f32>>, String);
/// Tree attributions and the warnings of the input grid.
type TreeExplained<'py> =
    (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>, Vec<String>);

type Explained<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

fn to_numpy<'py>(py: Python<'py>, (phi, base, pred): (Vec<f32>, Vec<f32>, Vec<f32>)) -> Explained<'py> {
    (phi.into_pyarray(py), base.into_pyarray(py), pred.into_pyarray(py))
}

fn activation(name: Option<&str>) -> PyResult<Option<Activation>> {
    name.map(|s| {
        Activation::from_name(s)
            .ok_or_else(|| PyValueError::new_err(format!("'{s}' is not one of {}", Activation::SPELLINGS)))
    })
    .transpose()
}

/// A dense network, checked by embex-core (what the device runs).
#[pyclass(frozen, module = "embexplain._embex")]
struct Network {
    model: MlpModel,
}

#[pymethods]
impl Network {
    /// Reads a safetensors file, a stable-baselines3 `model.zip` or an ONNX graph, with an
    /// optional `VecNormalize` pickle folded in.
    #[staticmethod]
    #[pyo3(signature = (path, activation=None, obs_normalization=None))]
    fn load(
        py: Python<'_>,
        path: PathBuf,
        activation: Option<&str>,
        obs_normalization: Option<PathBuf>,
    ) -> PyResult<Network> {
        let act = self::activation(activation)?;
        let model = py.detach(|| mlp::load(&path, act)).map_err(|e| file_error(&path, e))?;
        let model = match obs_normalization {
            Some(p) => {
                let norm = mlp::normalize::load(&p).map_err(|e| file_error(&p, e))?;
                model.with_obs_normalization(&norm, &p).map_err(value_error)?
            }
            None => model,
        };
        Ok(Network { model })
    }

    /// A network from its layers, input first: `(weight [outputs, inputs], bias [outputs],
    /// activation)` each (a `torch.nn.Sequential` taken apart in Python).
    #[staticmethod]
    fn from_layers(
        label: &str,
        layout: &str,
        layers: Vec<(PyReadonlyArray2<'_, f32>, PyReadonlyArray1<'_, f32>, String)>,
    ) -> PyResult<Network> {
        let mut params = Vec::with_capacity(layers.len());
        for (i, (w, b, act)) in layers.iter().enumerate() {
            let [outputs, inputs] = [w.shape()[0], w.shape()[1]];
            let name = format!("layer {i} (Linear({inputs}, {outputs}))");
            params.push(DenseParams {
                name: name.clone(),
                inputs,
                outputs,
                weights: slice2(w, &name)?.to_vec(),
                bias: b
                    .as_slice()
                    .map_err(|_| PyValueError::new_err(format!("{name}: bias is not contiguous")))?
                    .to_vec(),
                activation: self::activation(Some(act))?.unwrap_or(Activation::Identity),
            });
        }
        let model = MlpModel::new(Path::new(label), layout, params).map_err(value_error)?;
        Ok(Network { model })
    }

    /// A stable-baselines3 policy's network from its state dict (`name -> float32 array`, the
    /// names of non-float tensors in `skipped`), its algorithm (`PPO`, `A2C`, `DQN`, `SAC`,
    /// `TD3`), observation size and action space (`n` for `Discrete(n)`, or `(low, high)`),
    /// as embex-io builds it from a `model.zip`.
    #[staticmethod]
    #[pyo3(signature = (label, algorithm, observations, discrete, low, high, tensors, skipped, activation=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_sb3(
        label: &str,
        algorithm: &str,
        observations: usize,
        discrete: Option<usize>,
        low: Option<Vec<f32>>,
        high: Option<Vec<f32>>,
        tensors: HashMap<String, (Vec<usize>, PyReadonlyArray1<'_, f32>)>,
        skipped: Vec<String>,
        activation: Option<&str>,
    ) -> PyResult<Network> {
        use embex_io::mlp::sb3::{ActionSpace, Algorithm, Sb3Info};
        let algorithm = match algorithm {
            "PPO" => Algorithm::Ppo,
            "A2C" => Algorithm::A2c,
            "DQN" => Algorithm::Dqn,
            "SAC" => Algorithm::Sac,
            "TD3" => Algorithm::Td3,
            other => {
                return Err(PyValueError::new_err(format!(
                    "{label}: algorithm {other} is not supported (PPO, A2C, DQN, SAC, TD3)"
                )));
            }
        };
        let actions = match (discrete, low, high) {
            (Some(n), _, _) => ActionSpace::Discrete(n),
            (None, Some(low), Some(high)) => ActionSpace::Box { low, high },
            _ => return Err(PyValueError::new_err(format!("{label}: no action space"))),
        };
        let mut state = StateDict { tensors: Default::default(), skipped };
        for (name, (shape, data)) in &tensors {
            let data =
                data.as_slice().map_err(|_| PyValueError::new_err(format!("{name}: not contiguous")))?;
            if shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)) != Some(data.len()) {
                return Err(PyValueError::new_err(format!("{label}: tensor {name} has the wrong size")));
            }
            state.tensors.insert(name.clone(), Tensor { shape: shape.clone(), data: data.to_vec() });
        }
        let info = Sb3Info { algorithm, observations, actions, activation: None };
        let act = self::activation(activation)?;
        let path = Path::new(label);
        let model = mlp::sb3::from_state_dict(path, path, &info, &state, act).map_err(value_error)?;
        Ok(Network { model })
    }

    /// This network with stable-baselines3's `VecNormalize` observation stage in front
    /// (`clip((obs - mean) / sqrt(var + epsilon), -clip, clip)`).
    fn with_obs_normalization(
        &self,
        label: &str,
        mean: Vec<f64>,
        var: Vec<f64>,
        epsilon: f64,
        clip: f64,
    ) -> PyResult<Network> {
        let norm = ObsNormalization { mean, var, epsilon, clip };
        let model = self.model.with_obs_normalization(&norm, Path::new(label)).map_err(value_error)?;
        Ok(Network { model })
    }

    /// This network with the `VecNormalize` statistics pickled at `path` in front.
    fn with_obs_normalization_file(&self, path: PathBuf) -> PyResult<Network> {
        let norm = mlp::normalize::load(&path).map_err(|e| file_error(&path, e))?;
        let model = self.model.with_obs_normalization(&norm, &path).map_err(value_error)?;
        Ok(Network { model })
    }

    #[getter]
    fn inputs(&self) -> usize {
        self.model.inputs()
    }

    #[getter]
    fn outputs(&self) -> usize {
        self.model.outputs()
    }

    #[getter]
    fn layout(&self) -> String {
        self.model.layout.clone()
    }

    #[getter]
    fn label(&self) -> String {
        self.model.path.display().to_string()
    }

    /// The layers as `(name, inputs, outputs, activation)`.
    fn layers(&self) -> Vec<(String, usize, usize, String)> {
        self.model
            .layers
            .iter()
            .map(|l| (l.name.clone(), l.inputs, l.outputs, l.activation.to_string()))
            .collect()
    }

    /// The layers as `(weight [outputs, inputs], bias, activation)`, what
    /// [`Network::from_layers`] takes (for pickling).
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Vec<LayerArrays<'py>>> {
        self.model
            .layers
            .iter()
            .map(|l| {
                let w = l.weights.clone().into_pyarray(py).reshape([l.outputs, l.inputs])?;
                Ok((w, l.bias.clone().into_pyarray(py), l.activation.to_string()))
            })
            .collect()
    }

    /// Raw outputs of rows `x` (`rows * inputs` float32, row-major), flat.
    fn forward<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let model = &self.model;
        if x.shape()[1] != model.inputs() {
            let what = format!("the model ({})", model.path.display());
            return Err(value_error(width_error(Path::new("X"), x.shape()[1], model.inputs(), &what)));
        }
        let xs = slice2(&x, "X")?.to_vec();
        let out = py.detach(|| -> embex_io::Result<Vec<f32>> {
            let m = model.view()?;
            let (n, o) = (m.inputs(), m.outputs());
            let mut out = vec![0.0; xs.len() / n.max(1) * o];
            let mut scratch = vec![0.0; m.trace_len()];
            for (row, y) in xs.chunks_exact(n).zip(out.chunks_exact_mut(o)) {
                m.forward(row, y, &mut scratch).map_err(embex_io::Error::usage)?;
            }
            Ok(out)
        });
        Ok(out.map_err(value_error)?.into_pyarray(py))
    }

    /// Attributions of rows `x` against `background` by `method` (`deepshap`, `ig`, `grad`,
    /// `gradxinput`, `exact`), as `embex explain-mlp` computes them: flat phi `(rows, outputs,
    /// features)`, base values and predictions `(rows, outputs)`.
    #[pyo3(signature = (method, background, x, baseline=None, steps=50, n_threads=0))]
    #[allow(clippy::too_many_arguments)]
    fn explain<'py>(
        &self,
        py: Python<'py>,
        method: &str,
        background: PyReadonlyArray2<'py, f32>,
        x: PyReadonlyArray2<'py, f32>,
        baseline: Option<PyReadonlyArray1<'py, f32>>,
        steps: usize,
        n_threads: usize,
    ) -> PyResult<Explained<'py>> {
        let method: MlpMethod = method.parse().map_err(value_error)?;
        let f = self.model.inputs();
        // Widths first, before anything is copied (a background of 3 million columns is refused
        // for what it is, not converted).
        let widths = [("background", background.shape()[1]), ("X", x.shape()[1])];
        let baseline_width = baseline.as_ref().map(|b| ("baseline", b.len()));
        let what = format!("the model ({})", self.model.path.display());
        for (label, width) in widths.into_iter().chain(baseline_width) {
            if width != f {
                return Err(value_error(width_error(Path::new(label), width, f, &what)));
            }
        }
        let table = |label: &str, a: &[f32], width: usize| {
            Table::from_values(Path::new(label), names(width), a.iter().map(|&v| f64::from(v)).collect())
        };
        let bg = table("background", slice2(&background, "background")?, background.shape()[1])
            .map_err(value_error)?;
        let data = table("X", slice2(&x, "X")?, x.shape()[1]).map_err(value_error)?;
        let baseline = match &baseline {
            Some(b) => Some(
                table(
                    "baseline",
                    b.as_slice().map_err(|_| PyValueError::new_err("baseline: not contiguous"))?,
                    b.len(),
                )
                .map_err(value_error)?,
            ),
            None => None,
        };
        let job = MlpJob::new(self.model.clone(), bg, data, baseline, method, steps).map_err(value_error)?;
        let o = self.model.outputs();
        let pool = pool(n_threads)?;
        let rows = py.detach(|| -> embex_io::Result<Vec<AttributionRow>> {
            let mlp = job.model.view()?;
            let mut traces = vec![0.0; job.background.rows() * mlp.trace_len()];
            let refs = job.references(&mlp, &mut traces)?;
            let n = job.data.rows();
            if n_threads == 1 {
                return job.explain_rows(&mlp, &refs, 0..n);
            }
            pool.install(|| stream::explain_all(n, 1, |rows| job.explain_rows(&mlp, &refs, rows)))
        });
        Ok(to_numpy(py, flatten(&rows.map_err(value_error)?, o, f)))
    }
}

/// A tree ensemble, checked by embex-core (what the device runs).
#[pyclass(frozen, module = "embexplain._embex")]
struct Trees {
    model: TreeModel,
    format: TreeFormat,
}

fn tree_format(format: Option<&str>) -> PyResult<Option<TreeFormat>> {
    format.map(|f| f.parse::<TreeFormat>().map_err(value_error)).transpose()
}

#[pymethods]
impl Trees {
    /// Reads a model file (XGBoost JSON/UBJSON, LightGBM text, CatBoost JSON, embex's
    /// scikit-learn JSON, embex's blob); the format is detected unless given.
    #[staticmethod]
    #[pyo3(signature = (path, format=None))]
    fn load(py: Python<'_>, path: PathBuf, format: Option<&str>) -> PyResult<Trees> {
        let format = tree_format(format)?;
        py.detach(|| -> embex_io::Result<Trees> {
            let bytes = embex_io::limits::read_file(&path, embex_io::limits::MAX_FILE_BYTES)?;
            let format = match format {
                Some(f) => f,
                None => trees::detect(&path, &bytes)?,
            };
            Ok(Trees { model: trees::parse(&path, &bytes, Some(format))?, format })
        })
        .map_err(|e| file_error(&path, e))
    }

    /// A model from the bytes its library saves (`label` names it in messages).
    #[staticmethod]
    fn parse(py: Python<'_>, label: &str, data: &Bound<'_, PyBytes>, format: &str) -> PyResult<Trees> {
        let format = tree_format(Some(format))?.unwrap_or(TreeFormat::Xgboost);
        let bytes = data.as_bytes().to_vec();
        let path = PathBuf::from(label);
        let model = py.detach(|| trees::parse(&path, &bytes, Some(format))).map_err(value_error)?;
        Ok(Trees { model, format })
    }

    /// embex's blob of the checked model (`embex convert --blob`; for pickling and the device).
    fn to_blob<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        Ok(PyBytes::new(py, &self.model.to_blob().map_err(value_error)?))
    }

    #[getter]
    fn features(&self) -> usize {
        self.model.features
    }

    #[getter]
    fn outputs(&self) -> usize {
        self.model.groups
    }

    /// The file format's name (`xgboost`, `lightgbm`, `sklearn`, `catboost`, `embex`).
    #[getter]
    fn format(&self) -> &'static str {
        self.format.name()
    }

    #[getter]
    fn description(&self) -> String {
        self.model.description.clone()
    }

    #[getter]
    fn feature_names(&self) -> Option<Vec<String>> {
        self.model.feature_names.clone()
    }

    /// How the model's margins become its prediction: `identity`, `logistic`, `softmax` or
    /// `exp`.
    #[getter]
    fn link(&self) -> PyResult<String> {
        let link = self.model.view().map_err(value_error)?.parts().link;
        Ok(format!("{link:?}").to_lowercase())
    }

    #[getter]
    fn label(&self) -> String {
        self.model.path.display().to_string()
    }

    /// TreeSHAP of rows `x` (float64, NaN missing, on the model's input grid as `embex
    /// explain-trees` puts them): path-dependent, or interventional against `background`.
    /// Returns flat phi `(rows, outputs, features)`, base values and raw predictions `(rows,
    /// outputs)`, and one warning line per feature whose values no float32 routes as the
    /// training library does.
    /// Feature names (for the warnings) are `feature_names`, else the model's, else `x<i>`.
    /// `probability`: interventional values in probability space (one logistic output);
    /// `labels`: interventional values of each row's log loss against its label (one per row).
    #[pyo3(signature = (x, background=None, algorithm="fast", n_threads=0, feature_names=None, probability=false, labels=None))]
    #[allow(clippy::too_many_arguments)]
    fn explain<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        background: Option<PyReadonlyArray2<'py, f64>>,
        algorithm: &str,
        n_threads: usize,
        feature_names: Option<Vec<String>>,
        probability: bool,
        labels: Option<Vec<f64>>,
    ) -> PyResult<TreeExplained<'py>> {
        let algorithm: TreeAlgorithm = algorithm.parse().map_err(value_error)?;
        let f = self.model.features;
        let mut warnings = Vec::new();
        let known = feature_names.or_else(|| self.model.feature_names.clone()).filter(|n| n.len() == f);
        let mut table = |label: &str, a: &PyReadonlyArray2<'py, f64>| -> PyResult<Table> {
            let width = a.shape()[1];
            let cols = known.clone().filter(|n| n.len() == width).unwrap_or_else(|| names(width));
            let mut t = Table::from_values(Path::new(label), cols, slice2(a, label)?.to_vec())
                .map_err(value_error)?;
            for u in trees::prepare_data(&self.model, &mut t).map_err(value_error)? {
                warnings.push(u.message_for_rows(&t));
            }
            Ok(t)
        };
        let data = table("X", &x)?;
        let bg = background.as_ref().map(|b| table("data", b)).transpose()?;
        let job = TreeJob::new(self.model.clone(), data, bg, algorithm).map_err(value_error)?;
        let job = if probability { job.in_probability().map_err(value_error)? } else { job };
        let job = match labels {
            Some(y) => job.in_log_loss(y.into_iter().map(|v| v as f32).collect()).map_err(value_error)?,
            None => job,
        };
        let pool = pool(n_threads)?;
        let rows = py.detach(|| -> embex_io::Result<Vec<AttributionRow>> {
            if n_threads == 1 {
                return job.run();
            }
            let m = job.model.view()?;
            let n = job.data.rows();
            pool.install(|| stream::explain_all(n, TreeJob::BLOCK, |rows| job.explain_rows(&m, rows)))
        });
        let (phi, base, pred) = to_numpy(py, flatten(&rows.map_err(value_error)?, self.model.groups, f));
        Ok((phi, base, pred, warnings))
    }

    /// Path-dependent TreeSHAP interaction values of rows `x` (as [`Self::explain`] reads
    /// them): flat `(rows, outputs, features, features)` float32, each matrix symmetric with
    /// rows summing to the SHAP values, and the warning lines of [`Self::explain`].
    #[pyo3(signature = (x, n_threads=0, feature_names=None))]
    fn interactions<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        n_threads: usize,
        feature_names: Option<Vec<String>>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Vec<String>)> {
        let f = self.model.features;
        let known = feature_names.or_else(|| self.model.feature_names.clone()).filter(|n| n.len() == f);
        let width = x.shape()[1];
        let cols = known.filter(|n| n.len() == width).unwrap_or_else(|| names(width));
        let mut data =
            Table::from_values(Path::new("X"), cols, slice2(&x, "X")?.to_vec()).map_err(value_error)?;
        let warnings = trees::prepare_data(&self.model, &mut data)
            .map_err(value_error)?
            .iter()
            .map(|u| u.message_for_rows(&data))
            .collect();
        let job = TreeJob::new(self.model.clone(), data, None, TreeAlgorithm::Fast).map_err(value_error)?;
        let pool = pool(n_threads)?;
        let values = py.detach(|| -> embex_io::Result<Vec<f32>> {
            let m = job.model.view()?;
            let n = job.data.rows();
            let lines = if n_threads == 1 {
                job.interactions_in(&m, &job.data, 0..n)?
            } else {
                pool.install(|| job.interactions_par(&m))?
            };
            Ok(lines.into_iter().flat_map(|l| l.values).collect())
        });
        Ok((values.map_err(value_error)?.into_pyarray(py), warnings))
    }
}

/// A record column for Python: name, arrow type name, values, null mask.
type RecordColumn<'py> = (String, &'static str, Bound<'py, PyAny>, Option<Bound<'py, PyAny>>);

/// Decodes a file of record frames into embex-io's flat record columns
/// ([`frames::RecordColumns`], what `embex decode --out x.parquet` writes): a list of
/// `(name, kind, values, mask)` in column order, `mask` true where a value is null (or `None`
/// for a column without nulls), and the stream's report (`missing`, `duplicates`, `damaged`,
/// `trailing`).
#[pyfunction]
#[pyo3(signature = (path, feature_names=None))]
fn decode_records<'py>(
    py: Python<'py>,
    path: PathBuf,
    feature_names: Option<Vec<String>>,
) -> PyResult<(Vec<RecordColumn<'py>>, Bound<'py, PyDict>)> {
    use frames::ColumnValues as V;
    let bytes = embex_io::limits::read_file(&path, embex_io::limits::MAX_FILE_BYTES)
        .map_err(|e| file_error(&path, e))?;
    let d = py.detach(|| frames::decode_stream(&bytes));
    let report = PyDict::new(py);
    report.set_item("missing", d.missing.clone())?;
    report.set_item("missing_total", d.missing_total)?;
    report.set_item("duplicates", d.duplicates.clone())?;
    report.set_item(
        "damaged",
        d.damaged.iter().map(|f| (f.offset, f.len, f.error.to_string())).collect::<Vec<_>>(),
    )?;
    report.set_item("trailing", d.trailing)?;
    let c = frames::RecordColumns::new(&d, feature_names.as_deref())
        .map_err(|e| PyValueError::new_err(format!("{}: {}", path.display(), e.message)))?;
    fn nullable<'py, T: Copy + Default + numpy::Element>(
        py: Python<'py>,
        v: &[Option<T>],
    ) -> (Bound<'py, PyAny>, Option<Bound<'py, PyAny>>) {
        let values: Vec<T> = v.iter().map(|x| x.unwrap_or_default()).collect();
        let mask: Vec<bool> = v.iter().map(Option::is_none).collect();
        (values.into_pyarray(py).into_any(), Some(mask.into_pyarray(py).into_any()))
    }
    let mut out = Vec::new();
    for col in c.columns() {
        let (kind, values, mask) = match col.values {
            V::I64(v) => ("int64", v.to_vec().into_pyarray(py).into_any(), None),
            V::U32(v) => ("uint32", v.to_vec().into_pyarray(py).into_any(), None),
            V::U16(v) => ("uint16", v.to_vec().into_pyarray(py).into_any(), None),
            V::OptU8(v) => {
                let (a, m) = nullable(py, v);
                ("uint8", a, m)
            }
            V::F32(v) => ("float32", v.to_vec().into_pyarray(py).into_any(), None),
            V::OptF32(v) => {
                let (a, m) = nullable(py, v);
                ("float32", a, m)
            }
            V::Str(v) => ("string", v.to_vec().into_pyobject(py)?.into_any(), None),
            V::Bool(v) => ("bool", v.to_vec().into_pyarray(py).into_any(), None),
        };
        out.push((col.name, kind, values, mask));
    }
    Ok((out, report))
}

/// The CPU level the kernels run on (`EMBEX_LEVEL`, or the best this CPU has): `baseline`,
/// `v3` (AVX2) or `v4` (AVX-512); a bad `EMBEX_LEVEL` raises `ValueError` with the CLI's line.
#[pyfunction]
fn cpu_level() -> PyResult<&'static str> {
    embex_levels::choice().map(|c| c.level().name()).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Every CPU level this CPU runs, lowest first.
#[pyfunction]
fn cpu_levels() -> Vec<&'static str> {
    embex_levels::available().into_iter().map(embex_levels::Level::name).collect()
}

#[pymodule]
fn _embex(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Network>()?;
    m.add_class::<Trees>()?;
    m.add_function(wrap_pyfunction!(decode_records, m)?)?;
    m.add_function(wrap_pyfunction!(cpu_level, m)?)?;
    m.add_function(wrap_pyfunction!(cpu_levels, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_EXACT_FEATURES", embex_core::shap::exact::MAX_FEATURES)?;
    Ok(())
}
