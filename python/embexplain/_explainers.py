"""shap-shaped explainers over embex's core.

The classes take the arguments shap 0.51's take and return what shap returns for the same
call: the same shape, dtype and output order, so that changing ``import shap`` to ``import
embex`` (and ``shap.DeepExplainer`` to ``embexplain.DeepExplainer``) is the whole change. The
numbers are computed by embex-core, the code the firmware runs, in float32."""

import os

import numpy as np

from . import _embex
from ._explanation import explanation
from ._network import to_network
from ._trees import to_trees

# shap's tolerance for its additivity checks (TreeExplainer: np.allclose with atol = rtol =
# 1e-2; DeepExplainer: a largest difference below 1e-2).
_ADDITIVITY_TOLERANCE = 1e-2


class ExplainerError(ValueError):
    """An explanation that fails its check: base value plus attributions is not the model's
    own output (``check_additivity=True``), as shap's ``ExplainerError``."""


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


def _one_row(x):
    """Whether ``x`` is a single row (1-D: ``X.iloc[0]``, ``x[0]``), explained as shap does:
    the rows axis dropped from the result."""
    if isinstance(x, (list, tuple)) and len(x) == 1 and hasattr(x[0], "shape"):
        x = x[0]
    return len(getattr(x, "shape", np.shape(x))) == 1


def _data_of(x):
    """``Explanation.data``: the input as an array (a DataFrame's ``.values``, a tensor's
    numpy array), of the caller's dtype."""
    if isinstance(x, (list, tuple)) and len(x) == 1 and hasattr(x[0], "shape"):
        x = x[0]
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    if hasattr(x, "to_numpy"):
        return x.to_numpy()
    return np.asarray(x)


def _names_of(x, default):
    """Feature names for ``Explanation``: a DataFrame's columns (or a Series' index), as shap
    takes them, else the explainer's."""
    cols = getattr(x, "columns", None)
    if cols is None and hasattr(x, "index") and hasattr(x, "to_numpy") and np.ndim(x) == 1:
        cols = x.index
    return list(cols) if cols is not None else default


def _tiled(expected, rows):
    """``base_values``: the expected value once per row, as shap's TreeExplainer tiles it."""
    if hasattr(expected, "__len__") and len(expected) > 1:
        return np.tile(expected, (rows, 1))
    return np.tile(expected, rows)


def _check_additivity(base, phi, output, what, hint=""):
    """shap's check: ``base + phi.sum(features)`` against the model's own ``output`` (rows,
    outputs); raises ``ExplainerError`` with shap's message when they differ by more than
    its tolerance."""
    total = np.asarray(base, dtype=np.float64) + np.asarray(phi, dtype=np.float64).sum(1)
    output = np.asarray(output, dtype=np.float64).reshape(total.shape)
    if np.allclose(total, output, atol=_ADDITIVITY_TOLERANCE, rtol=_ADDITIVITY_TOLERANCE):
        return
    i = np.unravel_index(np.argmax(np.abs(total - output)), total.shape)
    raise ExplainerError(
        f"Additivity check failed in {what}! For one of the samples the sum of the SHAP values and the "
        f"base value was {total[i]:f}, while the model output was {output[i]:f}.{hint} If this difference "
        "is acceptable you can set check_additivity=False to disable this check."
    )


def _is_torch_sequential(model):
    names = [c.__name__ for c in type(model).__mro__]
    return "Sequential" in names and "Module" in names and (type(model).__module__ or "").startswith("torch")


class _Dispatch(type):
    """``embexplain.Explainer(model, data)`` builds the explainer for the model (as
    ``shap.Explainer`` turns itself into one); the explainers themselves construct as usual."""

    def __call__(cls, *args, **kwargs):
        if cls is Explainer:
            return _choose(*args, **kwargs)
        return super().__call__(*args, **kwargs)


_NETWORK_SUFFIXES = (".safetensors", ".zip", ".onnx")
_ALGORITHMS = ("auto", "tree", "deep", "exact")


class Explainer(metaclass=_Dispatch):
    """The explainer for ``model``, chosen as ``shap.Explainer`` chooses: a tree ensemble (or a
    saved one) -> ``TreeExplainer(model, data)``; a network (torch Sequential, stable-baselines3
    model or policy, or its file) -> ``DeepExplainer(model, data)``; ``algorithm="exact"`` ->
    ``ExactExplainer(model, data)`` for a network. ``Explainer(model, data=None,
    algorithm="auto", output_names=None, feature_names=None, *, n_threads=None, **kwargs)``;
    ``masker=`` is taken as ``data``, as shap's second argument. Unlike shap's maskers,
    every row of ``data`` is used (shap samples 100).

    The result is an instance of the explainer chosen; calling it returns an
    ``Explanation`` (``shap.Explanation`` when shap is installed)."""

    def __call__(self, X, *, n_threads=None):  # pragma: no cover - every explainer defines it
        raise NotImplementedError


def _kind(model):
    """'tree', 'network', or a TypeError naming what ``model`` is."""
    if isinstance(model, _embex.Trees):
        return "tree"
    if isinstance(model, _embex.Network):
        return "network"
    if isinstance(model, (str, os.PathLike)):
        return "network" if os.fspath(model).lower().endswith(_NETWORK_SUFFIXES) else "tree"
    mods = [c.__module__ or "" for c in type(model).__mro__]
    names = [c.__name__ for c in type(model).__mro__]
    if any(m.startswith(("xgboost", "lightgbm", "catboost")) for m in mods):
        return "tree"
    if any(m.startswith("sklearn") for m in mods):
        return "tree"
    if any(m.startswith(("torch", "stable_baselines3")) for m in mods) or "Module" in names:
        return "network"
    what = f"{type(model).__module__}.{type(model).__qualname__}"
    if callable(model):
        if hasattr(model, "__qualname__"):  # a function: its own name says more than "function"
            what = f"{model.__module__}.{model.__qualname__}"
        raise TypeError(
            f"model: a callable ({what}) cannot be explained by embex, which explains tree ensembles and "
            "dense networks it can read (use shap's model-agnostic explainers for a function)"
        )
    raise TypeError(
        f"model: {what} is not a model embex explains (a tree ensemble of XGBoost, LightGBM, CatBoost or "
        "scikit-learn, a torch.nn.Sequential, a stable-baselines3 model or policy, or a path)"
    )


def _choose(model, data=None, algorithm="auto", output_names=None, feature_names=None, *, masker=None, **kwargs):
    if masker is not None:
        if data is not None:
            raise TypeError("Explainer: pass the background as data or masker, not both")
        data = masker
    if algorithm not in _ALGORITHMS:
        raise ValueError(
            f"algorithm={algorithm!r}: embex has 'tree', 'deep' and 'exact' (or 'auto', which picks one)"
        )
    kind = _kind(model)
    if kind == "tree":
        if algorithm in ("deep", "exact"):
            raise ValueError(f"algorithm={algorithm!r}: not available for a tree ensemble; use 'tree' or 'auto'")
        e = TreeExplainer(model, data, feature_names=feature_names, **kwargs)
    else:
        if algorithm == "tree":
            raise ValueError("algorithm='tree': the model is a network; use 'deep', 'exact' or 'auto'")
        if data is None:
            raise ValueError(f"data: a network's explainer needs background rows (Explainer(model, data), algorithm {algorithm!r})")
        cls = ExactExplainer if algorithm == "exact" else DeepExplainer
        e = cls(model, data, **kwargs)
        if feature_names is not None:
            e.feature_names = list(feature_names)
    e.output_names = None if output_names is None else list(output_names)
    return e


class _NetworkExplainer(Explainer):
    """Shared by the network explainers: the network, its background and how to explain."""

    _method = None
    output_names = None

    def __init__(self, model, data, *, n_threads=None, activation=None, obs_normalization=None):
        background = data
        # A torch model's own forward pass is what check_additivity compares with.
        self._torch = model if obs_normalization is None and _is_torch_sequential(model) else None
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

    def shap_values(self, X, *, n_threads=None):
        """Attributions of every row of ``X`` to every output: ``(rows, features, outputs)``
        float64, as shap's DeepExplainer returns them for a torch model; ``(features,
        outputs)`` for a single row (1-D ``X``)."""
        x = _rows(X, self.network.inputs, "X", np.float32, self.network.label)
        phi = np.array(self._explain(x, n_threads)[0], dtype=np.float64)
        return phi[0] if _one_row(X) else phi

    def __call__(self, X, *, n_threads=None):
        """An ``Explanation`` of ``X``: ``values`` ``(rows, features, outputs)`` float64,
        ``base_values`` ``(rows, outputs)`` (filled in, where shap's DeepExplainer leaves them
        out), ``data`` the input as an array; no rows axis for a single row."""
        x = _rows(X, self.network.inputs, "X", np.float32, self.network.label)
        phi, base, _ = self._explain(x, n_threads)
        values = np.array(phi, dtype=np.float64)
        bases = _tiled(self.expected_value, x.shape[0]).reshape(x.shape[0], -1)
        one = _one_row(X)
        return explanation(
            values[0] if one else values,
            bases[0] if one else bases,
            _data_of(X),
            _names_of(X, self.feature_names),
            self.output_names,
            one_row=one,
        )

    def _model_output(self, x, pred):
        """The model's own output for ``x``: the torch model's forward pass if there is one,
        else the core's (a file or a stable-baselines3 object is explained as the core reads it)."""
        if self._torch is None:
            return pred
        import torch

        with torch.no_grad():
            p = next(self._torch.parameters(), None)
            t = torch.as_tensor(x, dtype=p.dtype if p is not None else torch.float32)
            if p is not None:
                t = t.to(p.device)
            return self._torch(t).detach().cpu().numpy().reshape(pred.shape)

    def explain(self, X, *, n_threads=None):
        """``(phi, base_values, predictions)``: phi ``(rows, features, outputs)`` float32 and
        the base value and raw prediction per row and output (``base + phi.sum(1) ==
        prediction`` for the additive methods)."""
        x = _rows(X, self.network.inputs, "X", np.float32, self.network.label)
        phi, base, pred = self._explain(x, n_threads)
        return np.ascontiguousarray(phi), base, pred

    def __getstate__(self):
        # The checked network's layers travel, not the user's model object (Dask, multiprocessing).
        state = dict(self.__dict__)
        state["_torch"] = None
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

    def shap_values(self, X, ranked_outputs=None, output_rank_order="max", check_additivity=True, *, n_threads=None):
        """shap's ``DeepExplainer.shap_values``: ``(rows, features, outputs)`` float64
        (``(features, outputs)`` for a single row). With ``ranked_outputs=k``, the ``k`` top
        outputs of each row (``output_rank_order`` "max", "min" or "max_abs" of the model's
        output) as shap's pair ``(values (rows, features, k), indexes (rows, k))``.
        ``check_additivity``: base value plus attributions must be the model's output (within
        shap's 1e-2), else ``ExplainerError``."""
        x = _rows(X, self.network.inputs, "X", np.float32, self.network.label)
        phi, base, pred = self._explain(x, n_threads)
        n, o = x.shape[0], self.network.outputs
        if ranked_outputs is not None:
            if isinstance(ranked_outputs, bool) or not isinstance(ranked_outputs, (int, np.integer)) or ranked_outputs < 1:
                raise ValueError(f"ranked_outputs={ranked_outputs!r}: expected a positive number of outputs")
            score = {"max": lambda p: -p, "min": lambda p: p, "max_abs": lambda p: -np.abs(p)}.get(output_rank_order)
            if score is None:
                raise ValueError(f"output_rank_order={output_rank_order!r}: expected 'max', 'min' or 'max_abs'")
            ranks = np.argsort(score(pred.astype(np.float64)), axis=1, kind="stable")[:, :ranked_outputs]
        else:
            ranks = np.broadcast_to(np.arange(o), (n, o))
        rows = np.arange(n)[:, None]
        phi = phi[rows, :, ranks].transpose(0, 2, 1)  # (rows, features, ranked)
        if check_additivity:
            output = self._model_output(x, pred)
            _check_additivity(base[rows, ranks], phi, output[rows, ranks], "DeepExplainer")
        values = np.array(phi, dtype=np.float64)
        if _one_row(X):
            values, ranks = values[0], ranks[0]
        if ranked_outputs is not None:
            return values, np.array(ranks, dtype=np.int64)
        return values


class ExactExplainer(_NetworkExplainer):
    """Exact interventional Shapley values of a dense network against a background (every
    coalition of features; for few features, at most ``embexplain.MAX_EXACT_FEATURES``): the
    values shap's ``Exact`` explainer converges to with an independent masker."""

    _method = "exact"

    def __init__(self, model, data, *, n_threads=None, **kw):
        net = to_network(model, kw.get("activation"), kw.get("obs_normalization"))
        if net.inputs > _embex.MAX_EXACT_FEATURES:
            raise ValueError(
                f"{net.label}: exact Shapley values enumerate 2^features coalitions: the model has "
                f"{net.inputs} features, at most {_embex.MAX_EXACT_FEATURES} are supported"
            )
        super().__init__(net, data, n_threads=n_threads)


class IntegratedGradients(_NetworkExplainer):
    """Integrated gradients of a dense network from ``baseline`` (default: zeros, as captum's)
    with ``steps`` Gauss-Legendre points (captum's default method with ``n_steps=steps``).

    ``attribute(X, target)`` returns captum's shape (rows, features) for one output;
    ``shap_values(X)`` every output as ``(rows, features, outputs)``.
    """

    _method = "ig"

    def __init__(self, model, baseline=None, steps=50, *, n_threads=None, **kw):
        net = to_network(model, kw.get("activation"), kw.get("obs_normalization"))
        if baseline is None:
            base = np.zeros((1, net.inputs), dtype=np.float32)
        else:
            base = _rows(baseline, net.inputs, "baseline", np.float32, net.label)
            if base.shape[0] != 1:
                raise ValueError(f"baseline: expected one row, got {base.shape[0]}")
        self._init_network(net, base, steps, n_threads)

    def _init_network(self, net, base, steps, n_threads):
        self._torch = None
        self.network = net
        self.n_threads = _threads(n_threads)
        self.background = base
        self.feature_names = None
        self._baseline = np.ascontiguousarray(base[0])
        self._steps = int(steps)
        self.expected_value = np.asarray(self._explain(base)[1][0], dtype=np.float32)

    def attribute(self, X, target=None, *, n_threads=None):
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


def _probability_leaves(model):
    """Whether ``model`` is a scikit-learn classifier whose leaves hold class probabilities
    (trees and forests; not GradientBoosting, whose leaves are log-odds)."""
    name = type(model).__name__
    return name in ("RandomForestClassifier", "ExtraTreesClassifier", "DecisionTreeClassifier", "ExtraTreeClassifier")


class TreeExplainer(Explainer):
    """TreeSHAP of a tree ensemble, as ``shap.TreeExplainer(model, data=None,
    model_output="raw", feature_perturbation="auto", feature_names=None)``: path-dependent
    without ``data``, interventional against it (every row of it; shap samples 100).

    ``model``: an XGBoost Booster or sklearn-API model, a LightGBM Booster or model, a
    CatBoost model, a scikit-learn tree, forest, GradientBoosting or HistGradientBoosting
    model, or a path to a saved model (``format`` as ``embex explain-trees --format``). Values
    are in the raw output space (margins; class probabilities for scikit-learn classifier
    forests); missing values (NaN) follow each library's rule, and inputs are compared with
    thresholds as the training library compares them. ``model_output="log_loss"`` (with
    ``data``; labels ``y`` to ``shap_values(X, y)``) explains each row's binary cross-entropy
    ``ln(1 + e^m) - y m`` the same way, its ``expected_value(y)`` the mean loss over ``data``, as
    in shap; ``explainer(X, y)``'s base values are each row's. ``model_output="probability"`` (with
    ``data``) explains the probability of a model with one logistic output as shap does: per
    background row, the margin attributions scaled by ``(sigmoid(m_x) - sigmoid(m_z)) / (m_x -
    m_z)``, so they sum to the probability; scikit-learn classifier trees and forests are
    probabilities already. Other ``model_output`` values, and probabilities of multiclass
    models (shap refuses them too), raise ``ValueError``. ``feature_names``: the names ``explainer(X)`` gives a numpy ``X`` (a DataFrame's
    columns otherwise, as shap). Keyword-only: ``n_threads`` (0 or None: every core),
    ``format``.
    """

    output_names = None

    def __init__(self, model, data=None, model_output="raw", feature_perturbation="auto", feature_names=None, *, n_threads=None, format=None):
        if model_output not in ("raw", "probability", "log_loss"):
            raise ValueError(f"model_output={model_output!r}: embex explains model_output='raw', 'probability' or 'log_loss'")
        self.model = model
        self.trees, self.library = to_trees(model, format)
        self.n_threads = _threads(n_threads)
        self.model_output = model_output
        if feature_perturbation not in ("auto", "interventional", "tree_path_dependent"):
            raise ValueError(
                f"feature_perturbation={feature_perturbation!r}: expected 'auto', 'interventional' or 'tree_path_dependent'"
            )
        if feature_perturbation == "interventional" and data is None:
            raise ValueError("feature_perturbation='interventional' needs data (a background)")
        if feature_names is not None:
            feature_names = list(feature_names)
            if len(feature_names) != self.trees.features:
                raise ValueError(f"feature_names: {len(feature_names)} names, but the model takes {self.trees.features} features")
        elif data is not None and getattr(data, "columns", None) is not None:
            feature_names = list(data.columns)
        self.feature_names = feature_names
        if feature_perturbation == "tree_path_dependent":
            data = None
        # Probability space: the rescaled interventional values of a logistic output; a model
        # whose leaves are probabilities already (scikit-learn classifier trees and forests)
        # is explained as it is, as shap does.
        self._probability = False
        if model_output == "probability":
            if data is None:
                raise ValueError(
                    "model_output='probability' needs data (a background): it is interventional only, as in shap"
                )
            if self.trees.link == "identity" and not _probability_leaves(model):
                raise ValueError(
                    "model_output='probability': this model's raw output is neither log-odds nor a probability"
                )
            self._probability = self.trees.link != "identity"
        self._log_loss = model_output == "log_loss"
        if self._log_loss:
            if data is None:
                raise ValueError("model_output='log_loss' needs data (a background): it is interventional only, as in shap")
            if self.trees.link != "logistic" or self.trees.outputs != 1:
                raise ValueError(
                    "model_output='log_loss': embex explains the log loss of one logistic output (binary cross-entropy); "
                    f"this model has {self.trees.outputs} output(s) with link {self.trees.link}"
                )
        self.feature_perturbation = "interventional" if data is not None else "tree_path_dependent"
        self.data = None if data is None else _rows(data, self.trees.features, "data", np.float64, self.trees.label)
        if self.data is not None and self.data.shape[0] == 0:
            raise ValueError("data: no rows")
        self.warnings = []
        probe = self.data[:1] if self.data is not None else np.zeros((1, self.trees.features))
        if self._log_loss:
            # As shap's: a function of the labels, each row's mean loss over the background.
            self.expected_value = self._expected_loss
        else:
            base = self._explain(probe)[1][0]
            self.expected_value = self._expected(base)

    def _expected_loss(self, y):
        """The mean log loss over ``data`` with label ``y`` (a number, or one per row: then an
        array), as shap's ``expected_value(y)`` for ``model_output="log_loss"``."""
        y = np.asarray(y, dtype=np.float64)
        labels, inverse = np.unique(y.reshape(-1), return_inverse=True)
        probe = np.repeat(self.data[:1], len(labels), axis=0)
        base = self._explain(probe, labels=labels)[1][:, 0]
        out = base[inverse]
        return out.reshape(y.shape) if y.ndim else float(out[0])

    def _explain(self, x, n_threads=None, names=None, labels=None):
        n, f, o = x.shape[0], self.trees.features, self.trees.outputs
        threads = self.n_threads if n_threads is None else _threads(n_threads)
        if getattr(self, "_log_loss", False) and labels is None:
            raise ExplainerError(
                'Both samples and labels must be provided when model_output = "log_loss" (i.e. `explainer.shap_values(X, y)`)!'
            )
        if labels is not None:
            labels = [float(v) for v in np.asarray(labels, dtype=np.float64).reshape(-1)]
            if len(labels) != n:
                raise ValueError(f"The number of labels ({len(labels)}) does not match the number of samples to explain ({n})!")
        phi, base, pred, warnings = self.trees.explain(
            x, self.data, "fast", threads, names, getattr(self, "_probability", False), labels
        )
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

    def _model_output(self, x, pred, y=None):
        if getattr(self, "_probability", False):
            return self._probability_output(x, pred)
        if getattr(self, "_log_loss", False):
            # The loss of the library's own margin, ln(1 + e^m) - y m; the core's if it refuses.
            m = self._raw_output(x, np.full(pred.shape, np.nan))
            if np.isnan(m).all():
                return pred
            y = np.asarray(y, dtype=np.float64).reshape(pred.shape)
            return np.logaddexp(0.0, m) - y * m
        return self._raw_output(x, pred)

    def _probability_output(self, x, pred):
        """The library's own probability of the positive class for ``x`` (what shap's
        additivity check compares probability-space values with); the core's otherwise."""
        m = self.model
        if m is None or isinstance(m, (str, os.PathLike, _embex.Trees)):
            return pred
        try:
            if self.library == "xgboost":
                import xgboost

                booster = m.get_booster() if hasattr(m, "get_booster") else m
                out = booster.predict(xgboost.DMatrix(x), validate_features=False)
            elif self.library == "lightgbm":
                booster = m.booster_ if hasattr(m, "booster_") else m
                out = booster.predict(x)
            elif self.library == "catboost":
                out = np.asarray(m.predict(x, prediction_type="Probability"))[:, -1]
            else:
                out = np.asarray(m.predict_proba(x))[:, -1]
        except Exception:  # the library refuses what embex reads
            return pred
        return np.asarray(out, dtype=np.float64).reshape(pred.shape)

    def _raw_output(self, x, pred):
        """The training library's own raw output for ``x`` (margins; probabilities for
        scikit-learn classifier forests), what shap's additivity check compares with. A file,
        a pickled explainer or an input the library refuses: the core's prediction."""
        m = self.model
        if m is None or isinstance(m, (str, os.PathLike, _embex.Trees)):
            return pred
        try:
            if self.library == "xgboost":
                import xgboost

                booster = m.get_booster() if hasattr(m, "get_booster") else m
                out = booster.predict(xgboost.DMatrix(x), output_margin=True, validate_features=False)
            elif self.library == "lightgbm":
                booster = m.booster_ if hasattr(m, "booster_") else m
                out = booster.predict(x, raw_score=True)
            elif self.library == "catboost":
                out = m.predict(x, prediction_type="RawFormulaVal")
            elif hasattr(m, "decision_function"):  # (Hist)GradientBoostingClassifier: the margin
                out = m.decision_function(x)
            elif hasattr(m, "predict_proba"):  # classifier trees and forests: probabilities
                out = m.predict_proba(x)
            elif getattr(m, "loss", None) in ("poisson", "gamma"):  # HistGradientBoosting's log link
                out = np.log(m.predict(x))
            else:
                out = m.predict(x)
        except Exception:  # the library refuses what embex reads (e.g. NaN for some scikit-learn models)
            return pred
        return np.asarray(out, dtype=np.float64).reshape(pred.shape)

    def _checked(self, X, tree_limit, approximate, check_additivity, n_threads, y=None):
        """``(x, phi, base)``: phi ``(rows, features, outputs)`` and base values of ``X``
        (with labels ``y`` for the log loss), after refusing what embex does not compute and
        checking additivity as shap does."""
        if approximate:
            raise ValueError("approximate=True: embex computes exact TreeSHAP only (Saabas values are not available)")
        if tree_limit is not None and tree_limit != -1:
            raise ValueError(f"tree_limit={tree_limit!r}: embex explains every tree of the model (tree_limit=None)")
        x = _rows(X, self.trees.features, "X", np.float64, self.trees.label)
        if y is not None:
            y = np.asarray(y, dtype=np.float64).reshape(-1)
        phi, base, pred = self._explain(x, n_threads, _feature_names(X), y if getattr(self, "_log_loss", False) else None)
        if check_additivity:
            hint = "" if self.data is not None else " Consider retrying with the feature_perturbation='interventional' option."
            _check_additivity(base, phi, self._model_output(x, pred, y), "TreeExplainer", hint)
        return x, phi, base

    def shap_values(self, X, y=None, tree_limit=None, approximate=False, check_additivity=True, *, n_threads=None):
        """shap's ``TreeExplainer.shap_values``: ``(rows, features)`` for a single-output
        model, ``(rows, features, outputs)`` otherwise, float32 for XGBoost's path-dependent
        values and float64 else (as shap); no rows axis for a single row (1-D ``X``). ``y``:
        the labels for ``model_output="log_loss"`` (required there, as in shap), else unused. ``tree_limit`` other than None, or
        ``approximate=True``, raises ``ValueError``. ``check_additivity``: base value plus
        attributions must be the library's own output (within shap's 1e-2), else
        ``ExplainerError``."""
        _, phi, _ = self._checked(X, tree_limit, approximate, check_additivity, n_threads, y)
        if self.trees.outputs == 1:
            phi = phi[:, :, 0]
        phi = np.array(phi, dtype=self._dtype())
        return phi[0] if _one_row(X) else phi

    def shap_interaction_values(self, X, y=None, tree_limit=None, *, n_threads=None):
        """shap's ``TreeExplainer.shap_interaction_values``: path-dependent SHAP interaction
        values, ``(rows, features, features)`` for a single-output model and ``(rows,
        features, features, outputs)`` otherwise (float32 for XGBoost, float64 else, as shap);
        ``(features, features)`` for a single row (1-D ``X``). Each matrix is symmetric, its
        off-diagonal entries split each pair's interaction in halves and each row sums to the
        feature's SHAP value. Refused (``ValueError``) for an explainer with ``data``, as shap
        refuses interventional interactions, and for ``tree_limit`` other than None."""
        if self.data is not None:
            raise ValueError(
                "shap_interaction_values: interaction values are path-dependent; "
                "this explainer has data (interventional), make one without data"
            )
        if tree_limit is not None and tree_limit != -1:
            raise ValueError(f"tree_limit={tree_limit!r}: embex explains every tree of the model (tree_limit=None)")
        x = _rows(X, self.trees.features, "X", np.float64, self.trees.label)
        n, f, o = x.shape[0], self.trees.features, self.trees.outputs
        threads = self.n_threads if n_threads is None else _threads(n_threads)
        flat, warnings = self.trees.interactions(x, threads, _feature_names(X))
        self.warnings = warnings
        for w in warnings:
            import warnings as _w

            _w.warn(w, stacklevel=2)
        v = flat.reshape(n, o, f, f)
        v = v[:, 0] if o == 1 else v.transpose(0, 2, 3, 1)
        v = np.array(v, dtype=self._dtype())
        return v[0] if _one_row(X) else v

    def __call__(self, X, y=None, interactions=False, check_additivity=True, approximate=False, *, n_threads=None):
        """An ``Explanation`` of ``X`` as shap's ``TreeExplainer(model)(X)``: ``values`` as
        ``shap_values``, ``base_values`` the expected value per row, ``data`` the input
        (a DataFrame's ``.values``), ``feature_names`` a DataFrame's columns. A single row gives
        the explanation of that row (shap's is of a 1-row table, its base values repeated per
        feature)."""
        if interactions:
            values = self.shap_interaction_values(X, n_threads=n_threads)
            one = _one_row(X)
            x = _rows(X, self.trees.features, "X", np.float64, self.trees.label)
            bases = _tiled(self.expected_value, x.shape[0])
            return explanation(
                values,
                bases[0] if one else bases,
                _data_of(X),
                _names_of(X, self.feature_names),
                self.output_names,
                one_row=one,
                interactions=True,
            )
        x, phi, base = self._checked(X, None, approximate, check_additivity, n_threads, y)
        if self.trees.outputs == 1:
            phi = phi[:, :, 0]
        values = np.array(phi, dtype=self._dtype())
        # The log loss's base value depends on each row's label: the core's per row (shap tiles
        # its expected_value function instead, which leaves no number there).
        bases = base[:, 0].astype(np.float64) if getattr(self, "_log_loss", False) else _tiled(self.expected_value, x.shape[0])
        one = _one_row(X)
        return explanation(
            values[0] if one else values,
            bases[0] if one else bases,
            _data_of(X),
            _names_of(X, self.feature_names),
            self.output_names,
            one_row=one,
        )

    def explain(self, X, *, n_threads=None):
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
        if state.get("_log_loss"):
            state.pop("expected_value", None)  # the bound method, made again on unpickling
        state["model"] = None
        state["_blob"] = (trees.label, trees.to_blob())
        return state

    def __setstate__(self, state):
        label, blob = state.pop("_blob")
        self.__dict__.update(state)
        self.trees = _embex.Trees.parse(label, blob, "embex")
        if state.get("_log_loss"):
            self.expected_value = self._expected_loss

    def __repr__(self):
        return (
            f"embexplain.TreeExplainer({self.trees.label}: {self.trees.description}, {self.feature_perturbation})"
        )
