"""What ``explainer(X)`` returns: a ``shap.Explanation`` when shap is installed (so its plots
and slicing work unchanged), else ``embexplain.Explanation``, which holds the same attributes
and slices the same way, for code that runs without shap (a Dask worker, the device's tools)."""

import numpy as np


def explanation(values, base_values, data, feature_names=None, output_names=None, one_row=False, interactions=False):
    """A ``shap.Explanation`` if shap imports, else an ``embexplain.Explanation``. shap is
    imported here, on the first call, never when embexplain is imported. ``one_row``: the
    values have no rows axis; ``interactions``: a second features axis (named
    ``interactions``) follows the first."""
    try:
        from shap import Explanation as cls
    except ImportError:
        names = ("rows", "features", "interactions", "outputs") if interactions else ("rows", "features", "outputs")
        axes = names[int(one_row) : int(one_row) + np.ndim(values)]
        return Explanation(values, base_values, data, feature_names, output_names, _axes=axes)
    return cls(values, base_values=base_values, data=data, feature_names=feature_names, output_names=output_names)


class Explanation:
    """Attributions with their base values and inputs, as ``shap.Explanation`` holds them.

    ``values``: ``(rows, features)`` or ``(rows, features, outputs)`` (no ``rows`` axis for one
    row); ``base_values``: ``(rows,)`` or ``(rows, outputs)``; ``data``: ``(rows, features)``;
    ``feature_names`` and ``output_names``: lists or None (``Output <j>`` for several outputs,
    as shap names them). Indexing (``e[0]``, ``e[:, :, 1]``, ``e[:10]``) slices every attribute
    along the same axes, as shap's does."""

    def __init__(self, values, base_values=None, data=None, feature_names=None, output_names=None, _axes=None):
        self.values = np.asarray(values)
        self.base_values = base_values
        self.data = data
        self._axes = _axes or ("rows", "features", "outputs")[: self.values.ndim]
        if output_names is None and "outputs" in self._axes:
            output_names = [f"Output {j}" for j in range(self.values.shape[self._axes.index("outputs")])]
        self.feature_names = None if feature_names is None else list(feature_names)
        self.output_names = output_names
        self.display_data = None
        self.instance_names = None
        self.output_indexes = None
        self.lower_bounds = None
        self.upper_bounds = None
        self.error_std = None
        self.main_effects = None
        self.hierarchical_values = None
        self.clustering = None
        self.compute_time = None

    @property
    def shape(self):
        return self.values.shape

    def __len__(self):
        return len(self.values)

    def __getitem__(self, item):
        item = item if isinstance(item, tuple) else (item,)
        if len(item) > len(self._axes):
            raise IndexError(f"too many indices: the explanation has {len(self._axes)} axes {self._axes}")
        item = item + (slice(None),) * (len(self._axes) - len(item))
        by_axis = dict(zip(self._axes, item))

        def pick(a, axes):
            if a is None:
                return None
            a = np.asarray(a)
            if a.ndim == 0:
                return a
            return a[tuple(by_axis.get(ax, slice(None)) for ax in axes)]

        def names(n, axis):
            if n is None or axis not in by_axis:
                return n
            sel = np.asarray(n, dtype=object)[by_axis[axis]]
            return sel.tolist() if isinstance(sel, np.ndarray) else sel

        kept = tuple(ax for ax in self._axes if np.ndim(by_axis[ax]) != 0 or isinstance(by_axis[ax], slice))
        base_axes = tuple(ax for ax in self._axes if ax not in ("features", "interactions"))
        data_axes = tuple(ax for ax in self._axes if ax not in ("outputs", "interactions"))
        out = Explanation(
            self.values[item],
            base_values=pick(self.base_values, base_axes),
            data=pick(self.data, data_axes),
            feature_names=None,
            output_names=names(self.output_names, "outputs"),
            _axes=kept,
        )
        out.feature_names = names(self.feature_names, "features")
        return out

    def __repr__(self):
        return f".values =\n{self.values!r}\n\n.base_values =\n{self.base_values!r}\n\n.data =\n{self.data!r}"
