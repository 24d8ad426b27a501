"""shap-shaped explainers over embex's core.

The classes take the arguments shap 0.51's take and return what shap returns for the same
call: the same shape, dtype and output order, so that changing ``import shap`` to ``import
embex`` (and ``shap.DeepExplainer`` to ``embexplain.DeepExplainer``) is the whole change. The
numbers are computed by embex-core, the code the firmware runs, in float32."""

import numpy as np

from . import _embex
from ._network import to_network
from ._trees import to_trees


def _threads(n_threads):
    """0 means one thread per core (rayon's default); None is taken as 0."""
    if n_threads is None:
        return 0
    n = int(n_threads)
    if n < 0:
        raise ValueError(f"n_threads={n_threads}: expected 0 (every core) or a positive number")
    return n


def _rows(x, width, what, dtype, model=None):
    """A C-contiguous 2-D array of ``dtype`` from a numpy array, a torch tensor, a pandas
    DataFrame, a list of rows, or a single row; ``width`` columns if given, else the message
    ``embex explain-*`` gives for a table of the wrong width (``model`` its label)."""
    if isinstance(x, (list, tuple)) and len(x) == 1 and hasattr(x[0], "shape"):
        x = x[0]  # shap accepts a one-element list of tensors for single-input models
    if hasattr(x, "detach"):  # torch.Tensor
        x = x.detach().cpu().numpy()
    elif hasattr(x, "to_numpy"):  # pandas / polars
        x = x.to_numpy()
    a = np.asarray(x)
    if a.dtype == object:
        raise ValueError(f"{what}: expected numbers, got an array of Python objects")
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if a.ndim != 2:
        raise ValueError(f"{what}: expected a 2-D array (rows, features), got shape {a.shape}")
    if width is not None and a.shape[1] != width:
        named = f"the model ({model})" if model is not None else "the model"
        raise ValueError(f"{what}: {a.shape[1]} columns, but {named} takes {width} features")
    return np.ascontiguousarray(a, dtype=dtype)


def _feature_names(x):
    cols = getattr(x, "columns", None)
    return [str(c) for c in cols] if cols is not None else None


class _NetworkExplainer:
    """Shared by the network explainers: the network, its background and how to explain."""

    _method = None

    def __init__(self, model, background, n_threads=None, activation=None, obs_normalization=None):
        self.network = to_network(model, activation, obs_normalization)
        self.n_threads = _threads(n_threads)
        self.background = _rows(background, self.network.inputs, "background", np.float32, self.network.label)
        if self.background.shape[0] == 0:
            raise ValueError("background: no rows")
        self.feature_names = _feature_names(background)
        self._baseline = None
        self._steps = 50
        self.expected_value = np.asarray(self._explain(self.background[:1])[1][0], dtype=np.float32)

    def _explain(self, x, n_threads=None):
        """phi ``(rows, features, outputs)`` float32, base ``(rows, outputs)``, prediction."""
        n, f, o = x.shape[0], self.network.inputs, self.network.outputs
        threads = self.n_threads if n_threads is None else _threads(n_threads)
        phi, base, pred = self.network.explain(self._method, self.background, x, self._baseline, self._steps, threads)
        phi = phi.reshape(n, o, f).transpose(0, 2, 1)
        return phi, base.reshape(n, o), pred.reshape(n, o)

    def shap_values(self, X, n_threads=None):
        """Attributions of every row of ``X`` to every output: ``(rows, features, outputs)``
        float64, as shap's DeepExplainer returns them for a torch model."""
        x = _rows(X, self.network.inputs, "X", np.float32, self.network.label)
        return np.array(self._explain(x, n_threads)[0], dtype=np.float64)

    def explain(self, X, n_threads=None):
        """``(phi, base_values, predictions)``: phi ``(rows, features, outputs)`` float32 and
        the base value and raw prediction per row and output (``base + phi.sum(1) ==
        prediction`` for the additive methods)."""
        x = _rows(X, self.network.inputs, "X", np.float32, self.network.label)
        phi, base, pred = self._explain(x, n_threads)
        return np.ascontiguousarray(phi), base, pred

    def __getstate__(self):
        # The checked network's layers travel, not the user's model object (Dask, multiprocessing).
        state = dict(self.__dict__)
        net = state.pop("network")
        state["_network"] = (net.label, net.layout, net.params())
        return state

    def __setstate__(self, state):
        label, layout, params = state.pop("_network")
        self.__dict__.update(state)
        self.network = _embex.Network.from_layers(label, layout, params)

    def __repr__(self):
        return (
            f"embexplain.{type(self).__name__}({self.network.label}: {self.network.layout}, "
            f"{self.network.inputs} inputs, {self.network.outputs} outputs, background {self.background.shape[0]})"
        )


class DeepExplainer(_NetworkExplainer):
    """DeepSHAP (DeepLIFT's rescale rule averaged over a background, the thesis's Algorithm 1)
    of a dense network, as ``shap.DeepExplainer(model, background)``.

    ``model``: a path (safetensors, stable-baselines3 ``model.zip``, ONNX), a
    ``torch.nn.Sequential`` of Linear and ReLU/Tanh/Sigmoid/Identity layers, or a
    stable-baselines3 PPO/A2C/DQN/SAC/TD3 model or policy (the network explained is the one
    ``embex explain-mlp`` explains: action logits, Q-values, or the deterministic action).
    ``background``: reference rows (array, tensor or DataFrame). ``n_threads``: threads for
    many rows (0 or None: every core). ``obs_normalization``: a ``VecNormalize`` (or its
    pickle's path) folded in front, so attributions are in raw observation units.
    """

    _method = "deepshap"


class ExactExplainer(_NetworkExplainer):
    """Exact interventional Shapley values of a dense network against a background (every
    coalition of features; for few features, at most ``embexplain.MAX_EXACT_FEATURES``): the
    values shap's ``Exact`` explainer converges to with an independent masker."""

    _method = "exact"

    def __init__(self, model, background, n_threads=None, **kw):
        net = to_network(model, kw.get("activation"), kw.get("obs_normalization"))
        if net.inputs > _embex.MAX_EXACT_FEATURES:
            raise ValueError(
                f"{net.label}: exact Shapley values enumerate 2^features coalitions: the model has "
                f"{net.inputs} features, at most {_embex.MAX_EXACT_FEATURES} are supported"
            )
        super().__init__(net, background, n_threads)


class IntegratedGradients(_NetworkExplainer):
    """Integrated gradients of a dense network from ``baseline`` (default: zeros, as captum's)
    with ``steps`` Gauss-Legendre points (captum's default method with ``n_steps=steps``).

    ``attribute(X, target)`` returns captum's shape (rows, features) for one output;
    ``shap_values(X)`` every output as ``(rows, features, outputs)``.
    """

    _method = "ig"

    def __init__(self, model, baseline=None, steps=50, n_threads=None, **kw):
        net = to_network(model, kw.get("activation"), kw.get("obs_normalization"))
        if baseline is None:
            base = np.zeros((1, net.inputs), dtype=np.float32)
        else:
            base = _rows(baseline, net.inputs, "baseline", np.float32, net.label)
            if base.shape[0] != 1:
                raise ValueError(f"baseline: expected one row, got {base.shape[0]}")
        self._init_network(net, base, steps, n_threads)

    def _init_network(self, net, base, steps, n_threads):
        self.network = net
        self.n_threads = _threads(n_threads)
        self.background = base
        self.feature_names = None
        self._baseline = np.ascontiguousarray(base[0])
        self._steps = int(steps)
        self.expected_value = np.asarray(self._explain(base)[1][0], dtype=np.float32)

    def attribute(self, X, target=None, n_threads=None):
        """captum's ``IntegratedGradients(model).attribute(X, baselines, target)``:
        ``(rows, features)`` float32 for output ``target`` (an int, or one per row)."""
        x = _rows(X, self.network.inputs, "X", np.float32, self.network.label)
        phi = self._explain(x, n_threads)[0]
        o = self.network.outputs
        if target is None:
            if o != 1:
                raise ValueError(f"target: the model has {o} outputs; pass target=<output index>")
            return np.ascontiguousarray(phi[:, :, 0])
        t = np.asarray(target, dtype=np.int64).reshape(-1)
        if t.size == 1:
            t = np.full(x.shape[0], t[0])
        if t.size != x.shape[0] or np.any((t < 0) | (t >= o)):
            raise ValueError(f"target: expected an output index in 0..{o - 1}, or one per row")
        return np.ascontiguousarray(phi[np.arange(x.shape[0]), :, t])


class TreeExplainer:
    """TreeSHAP of a tree ensemble, as ``shap.TreeExplainer(model, data)`` with
    ``model_output="raw"``: path-dependent without ``data``, interventional against it.

    ``model``: an XGBoost Booster or sklearn-API model, a LightGBM Booster or model, a
    CatBoost model, a scikit-learn tree, forest, GradientBoosting or HistGradientBoosting
    model, or a path to a saved model (``format`` as ``embex explain-trees --format``). Values
    are in the raw output space (margins; class probabilities for scikit-learn classifier
    forests); missing values (NaN) follow each library's rule, and inputs are compared with
    thresholds as the training library compares them.
    """

    def __init__(self, model, data=None, feature_perturbation="auto", n_threads=None, format=None):
        self.model = model
        self.trees, self.library = to_trees(model, format)
        self.n_threads = _threads(n_threads)
        if feature_perturbation not in ("auto", "interventional", "tree_path_dependent"):
            raise ValueError(
                f"feature_perturbation={feature_perturbation!r}: expected 'auto', 'interventional' or 'tree_path_dependent'"
            )
        if feature_perturbation == "interventional" and data is None:
            raise ValueError("feature_perturbation='interventional' needs data (a background)")
        if feature_perturbation == "tree_path_dependent":
            data = None
        self.feature_perturbation = "interventional" if data is not None else "tree_path_dependent"
        self.data = None if data is None else _rows(data, self.trees.features, "data", np.float64, self.trees.label)
        if self.data is not None and self.data.shape[0] == 0:
            raise ValueError("data: no rows")
        self.warnings = []
        probe = self.data[:1] if self.data is not None else np.zeros((1, self.trees.features))
        base = self._explain(probe)[1][0]
        self.expected_value = self._expected(base)

    def _explain(self, x, n_threads=None, names=None):
        n, f, o = x.shape[0], self.trees.features, self.trees.outputs
        threads = self.n_threads if n_threads is None else _threads(n_threads)
        phi, base, pred, warnings = self.trees.explain(x, self.data, "fast", threads, names)
        self.warnings = warnings
        for w in warnings:
            import warnings as _w

            _w.warn(w, stacklevel=3)
        return phi.reshape(n, o, f).transpose(0, 2, 1), base.reshape(n, o), pred.reshape(n, o)

    def _dtype(self):
        # shap gives XGBoost's own path-dependent values as float32, everything else float64.
        if self.library == "xgboost" and self.data is None:
            return np.float32
        return np.float64

    def _expected(self, base):
        """The expected value in the form shap gives it for this library and mode."""
        dt = self._dtype()
        o = self.trees.outputs
        if self.data is None and self.library == "sklearn":
            return np.asarray(base, dtype=np.float64)
        if o == 1:
            return dt(base[0])
        if self.data is None:
            return [dt(b) for b in base]
        return np.asarray(base, dtype=np.float64)

    def shap_values(self, X, n_threads=None):
        """``(rows, features)`` for a single-output model, ``(rows, features, outputs)``
        otherwise, float32 for XGBoost's path-dependent values and float64 else (as shap)."""
        x = _rows(X, self.trees.features, "X", np.float64, self.trees.label)
        phi = self._explain(x, n_threads, _feature_names(X))[0]
        if self.trees.outputs == 1:
            phi = phi[:, :, 0]
        return np.array(phi, dtype=self._dtype())

    def explain(self, X, n_threads=None):
        """``(phi, base_values, predictions)``: phi ``(rows, features, outputs)`` float32,
        base value and raw prediction per row and output, as ``embex explain-trees`` writes."""
        x = _rows(X, self.trees.features, "X", np.float64, self.trees.label)
        phi, base, pred = self._explain(x, n_threads, _feature_names(X))
        return np.ascontiguousarray(phi), base, pred

    def __getstate__(self):
        # The checked model travels as embex's blob (what the device flashes), not the
        # library's object: a Dask or Spark worker needs only embex installed.
        state = dict(self.__dict__)
        trees = state.pop("trees")
        state["model"] = None
        state["_blob"] = (trees.label, trees.to_blob())
        return state

    def __setstate__(self, state):
        label, blob = state.pop("_blob")
        self.__dict__.update(state)
        self.trees = _embex.Trees.parse(label, blob, "embex")

    def __repr__(self):
        return (
            f"embexplain.TreeExplainer({self.trees.label}: {self.trees.description}, {self.feature_perturbation})"
        )
