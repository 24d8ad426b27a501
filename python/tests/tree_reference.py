"""Tree ensembles read back from each library's own dump and routed with each library's own
split rule, in numpy: the reference side of test_differential.py.

Nothing here comes from embex. Each reader takes the model's own serialisation (LightGBM's
``model_to_string``, XGBoost's ``save_raw("json")``, CatBoost's JSON, scikit-learn's ``tree_``
arrays and HistGradientBoosting's predictor nodes) and each rule is the library's split test
as its predict code writes it:

- LightGBM (``tree.h`` ``NumericalDecision``, ``c_api.cpp`` dense rows): an input with
  ``|x| <= kZeroThreshold`` (the f32 ``1e-35f``, compared in f64) is dropped from the row and
  read as 0.0; then NaN becomes 0.0 unless the split's missing type is NaN; NaN (type NaN) or
  ``|x| <= kZeroThreshold`` (type Zero) take the default side; else ``x <= t`` in f64.
- XGBoost: the input is cast to f32; NaN takes the default side; else ``x < t`` in f32.
- scikit-learn trees: the input is cast to f32; NaN follows ``missing_go_to_left``; else
  ``f64(x32) <= t``.
- HistGradientBoosting: the input stays f64; NaN follows ``missing_go_to_left``; else
  ``x <= t``.
- CatBoost: the input and the border are f32; ``x > border`` goes right (sets the level's bit
  of the leaf index); NaN is below every border for ``nan_mode`` Min (``AsFalse``) and above
  for Max (``AsTrue``).

The routing is checked by the test against the libraries' own leaf indices and margins; on top
of it, :func:`interventional` computes interventional TreeSHAP exactly (see its doc).
"""

import json
import math
import os
import tempfile

import numpy as np

# LightGBM's kZeroThreshold, the f32 1e-35f as the f64 it is compared as.
LGB_ZERO = float(np.float32(1e-35))


class Tree:
    """One tree for one output group in the sklearn layout: node arrays, ``left == -1`` at
    leaves. ``rule(col, node)`` gives "goes left" for a column of f64 inputs at split
    ``node``; ``threshold`` is the split value as the file holds it; ``leaf_id[node]`` is the
    library's own number of a leaf (-1 for splits) in column ``source`` of the library's
    leaf-index output."""

    def __init__(self, group, left, right, feature, threshold, value, leaf_id, rule, source):
        self.group, self.source = int(group), int(source)
        self.left = np.asarray(left, dtype=np.int64)
        self.right = np.asarray(right, dtype=np.int64)
        self.feature = np.asarray(feature, dtype=np.int64)
        self.value = np.asarray(value, dtype=np.float64)
        self.leaf_id = np.asarray(leaf_id, dtype=np.int64)
        self.threshold = np.asarray(threshold, dtype=np.float64)
        self.rule = rule
        self.splits = np.flatnonzero(self.left >= 0)

    def goes_left(self, x):
        """``(rows, nodes)`` bool: the library's decision at every split (False at leaves)."""
        out = np.zeros((x.shape[0], len(self.left)), dtype=bool)
        for n in self.splits:
            out[:, n] = self.rule(x[:, self.feature[n]], n)
        return out

    def reach(self, d):
        """The node (leaf) each row reaches, from the decisions ``d``."""
        node = np.zeros(d.shape[0], dtype=np.int64)
        rows = np.arange(d.shape[0])
        for _ in range(len(self.left)):
            inner = self.left[node] >= 0
            if not inner.any():
                break
            nxt = np.where(d[rows, node], self.left[node], self.right[node])
            node = np.where(inner, nxt, node)
        return node

    def paths(self):
        """Every leaf with its path: ``(leaf, [(node, goes_left), ...])``."""
        out, stack = [], [(0, [])]
        while stack:
            n, path = stack.pop()
            if self.left[n] < 0:
                out.append((n, path))
            else:
                stack.append((self.right[n], path + [(n, False)]))
                stack.append((self.left[n], path + [(n, True)]))
        return out

    def thresholds(self):
        """``(feature, threshold)`` of every split."""
        return [(int(self.feature[n]), float(self.threshold[n])) for n in self.splits]


class Ensemble:
    """Trees, output groups, and the margin offset the library adds (``base``, per group; None
    when it is taken from the library's predictions)."""

    def __init__(self, library, trees, groups, features, base=None):
        self.library, self.trees, self.groups, self.features = library, trees, groups, features
        self.base = None if base is None else np.asarray(base, dtype=np.float64)

    def thresholds(self):
        """Per feature, the sorted distinct split thresholds (f64, as in the file)."""
        per = [set() for _ in range(self.features)]
        for t in self.trees:
            for f, th in t.thresholds():
                per[f].add(float(th))
        return [np.array(sorted(s), dtype=np.float64) for s in per]

    def leaves(self, x):
        """``(rows, trees)`` leaf node reached, and ``(rows, trees)`` the library's leaf ids."""
        nodes = np.stack([t.reach(t.goes_left(x)) for t in self.trees], axis=1)
        ids = np.stack([t.leaf_id[nodes[:, i]] for i, t in enumerate(self.trees)], axis=1)
        return nodes, ids

    def leaf_sum(self, x):
        """``(rows, groups)`` sum of the leaves reached, in f64 (without the base)."""
        nodes, _ = self.leaves(x)
        out = np.zeros((x.shape[0], self.groups))
        for i, t in enumerate(self.trees):
            out[:, t.group] += t.value[nodes[:, i]]
        return out

    def flip_gaps(self, x):
        """``(rows, groups)``: the smallest change of the margin that flipping one split on
        the row's path would make (the row then follows its own decisions below the flipped
        split), among the flips to a leaf of another float32 value: a routing error shows in
        a float32 margin as at least this much (inf where no flip does). A flip between leaves
        equal in float32 leaves every float32 prediction as it is; the attributions test
        those paths."""
        gap = np.full((x.shape[0], self.groups), np.inf)
        for t in self.trees:
            d = t.goes_left(x)
            # value[:, n]: the leaf value the row reaches from node n following its decisions.
            value = np.zeros((x.shape[0], len(t.left)))
            for n in _postorder(t):
                if t.left[n] < 0:
                    value[:, n] = t.value[n]
                else:
                    value[:, n] = np.where(d[:, n], value[:, t.left[n]], value[:, t.right[n]])
            node = np.zeros(x.shape[0], dtype=np.int64)
            rows = np.arange(x.shape[0])
            while True:
                inner = t.left[node] >= 0
                if not inner.any():
                    break
                r, n = rows[inner], node[inner]
                went = np.where(d[r, n], t.left[n], t.right[n])
                other = np.where(d[r, n], t.right[n], t.left[n])
                a, b = value[r, other], value[r, went]
                delta = np.abs(a - b)
                delta = np.where(a.astype(np.float32) != b.astype(np.float32), delta, np.inf)
                gap[r, t.group] = np.minimum(gap[r, t.group], delta)
                node[inner] = went
        return gap


def _postorder(t):
    out, stack = [], [(0, False)]
    while stack:
        n, done = stack.pop()
        if done or t.left[n] < 0:
            out.append(n)
        else:
            stack.append((n, True))
            stack.append((t.right[n], False))
            stack.append((t.left[n], False))
    return out


# --- readers -------------------------------------------------------------------------------


def lightgbm(booster, zero_band=True):
    """LightGBM's text model (``model_to_string``: thresholds printed to round-trip).
    ``zero_band=False`` leaves out the dense-row filter (to show that rows need it)."""
    text = booster.model_to_string()
    head, _, rest = text.partition("Tree=")
    info = dict(line.split("=", 1) for line in head.splitlines() if "=" in line)
    k = int(info["num_tree_per_iteration"])
    trees = []
    for i, block in enumerate(("Tree=" + rest).split("end of trees")[0].split("Tree=")[1:]):
        kv = dict(line.split("=", 1) for line in block.splitlines() if "=" in line)
        trees.append(_lgb_tree(kv, i % k, i, zero_band))
    return Ensemble("lightgbm", trees, k, int(info["max_feature_idx"]) + 1)


def _lgb_tree(kv, group, source, zero_band):
    # LightGBM numbers splits 0..L-2 and leaves ~child; here splits keep their numbers and
    # leaf j becomes node L-1+j (a tree of one leaf is that leaf).
    leaf_value = [float(v) for v in kv["leaf_value"].split()]
    nums = lambda key, f: [f(v) for v in kv[key].split()] if len(leaf_value) > 1 else []  # noqa: E731
    feature, th, dec = nums("split_feature", int), nums("threshold", float), nums("decision_type", int)
    lc, rc = nums("left_child", int), nums("right_child", int)
    s, n = len(feature), len(feature) + len(leaf_value)
    node = lambda c: c if c >= 0 else s + ~c  # noqa: E731
    if any(d & 1 for d in dec):
        raise ValueError("categorical LightGBM splits are not covered by this reference")
    dec = np.asarray(dec + [0] * len(leaf_value), dtype=np.int64)
    th = np.asarray(th + [0.0] * len(leaf_value))

    def rule(col, i):
        missing = (dec[i] >> 2) & 3  # 0 None, 1 Zero, 2 NaN
        v = np.where(np.abs(col) <= LGB_ZERO, 0.0, col) if zero_band else col  # the dense-row filter
        if missing != 2:
            v = np.where(np.isnan(v), 0.0, v)
        is_missing = np.abs(v) <= LGB_ZERO if missing == 1 else np.isnan(v) if missing == 2 else False
        with np.errstate(invalid="ignore"):
            return np.where(is_missing, bool(dec[i] & 2), v <= th[i])

    return Tree(group, [node(c) for c in lc] + [-1] * len(leaf_value), [node(c) for c in rc] + [-1] * len(leaf_value),
                feature + [-2] * len(leaf_value), th, [0.0] * s + leaf_value, [-1] * s + list(range(len(leaf_value))),
                rule, source)


def xgboost(booster):
    """XGBoost's JSON (``save_raw("json")``): f32 split conditions (the leaf value at a
    leaf), ``x < t`` on the input cast to f32."""
    doc = json.loads(bytes(booster.save_raw("json")))
    learner = doc["learner"]
    k = max(1, int(learner["learner_model_param"]["num_class"]))
    model = learner["gradient_booster"]["model"]
    trees = []
    for i, (tr, group) in enumerate(zip(model["trees"], model["tree_info"])):
        if any(int(s) != 0 for s in tr.get("split_type", [])):
            raise ValueError("categorical XGBoost splits are not covered by this reference")
        left = np.asarray(tr["left_children"])
        cond = np.asarray(tr["split_conditions"], dtype=np.float32)
        dl = np.asarray(tr["default_left"], dtype=bool)
        leaf = left < 0

        def rule(col, n, cond=cond, dl=dl):
            v = col.astype(np.float32)
            return np.where(np.isnan(v), dl[n], v < cond[n])

        trees.append(Tree(group, np.where(leaf, -1, left), np.where(leaf, -1, tr["right_children"]),
                          np.where(leaf, -2, tr["split_indices"]), cond, np.where(leaf, cond, 0.0),
                          np.where(leaf, np.arange(len(left)), -1), rule, i))
    return Ensemble("xgboost", trees, k, int(learner["learner_model_param"]["num_feature"]))


def sklearn_trees(model):
    """scikit-learn trees, forests and GradientBoosting from their ``tree_`` arrays, in the
    output space shap's TreeExplainer explains (class fractions for classifiers of trees and
    forests, ``learning_rate * value`` for gradient boosting); ``base`` from
    ``_raw_predict_init``. Leaf ids are node ids, as ``apply`` gives them."""
    from sklearn import tree

    if isinstance(model, tree.BaseDecisionTree) or isinstance(model.estimators_, list):  # trees, forests
        members = [model] if isinstance(model, tree.BaseDecisionTree) else list(model.estimators_)
        k = len(model.classes_) if hasattr(model, "classes_") else 1
        trees = []
        for i, m in enumerate(members):
            v = m.tree_.value[:, 0, :]
            if k > 1:
                v = v / v.sum(axis=1, keepdims=True)
            trees += [_sk_tree(m.tree_, g, v[:, g] / len(members), i) for g in range(k)]
        return Ensemble("sklearn", trees, k, model.n_features_in_, np.zeros(k))
    k = model.estimators_.shape[1]  # GradientBoosting: (stages, K)
    trees = [_sk_tree(m.tree_, g, m.tree_.value[:, 0, 0] * model.learning_rate, i * k + g)
             for i, stage in enumerate(model.estimators_) for g, m in enumerate(stage)]
    base = model._raw_predict_init(np.zeros((1, model.n_features_in_)))[0]
    return Ensemble("sklearn", trees, k, model.n_features_in_, base)


def _sk_tree(tr, group, value, source):
    leaf = tr.children_left < 0
    th = tr.threshold.astype(np.float64)
    mgl = getattr(tr, "missing_go_to_left", np.zeros(tr.node_count, dtype=np.uint8)).astype(bool)

    def rule(col, n):
        v = col.astype(np.float32).astype(np.float64)
        return np.where(np.isnan(v), mgl[n], v <= th[n])

    return Tree(group, np.where(leaf, -1, tr.children_left), np.where(leaf, -1, tr.children_right),
                np.where(leaf, -2, tr.feature), th, np.where(leaf, value, 0.0),
                np.where(leaf, np.arange(tr.node_count), -1), rule, source)


def hist_gradient_boosting(model):
    """HistGradientBoosting's predictor nodes (``_predictors``): f64 input, ``x <= t``.
    scikit-learn gives no leaf indices for these; leaf ids are node ids."""
    trees = []
    k = int(model.n_trees_per_iteration_)
    for i, iteration in enumerate(model._predictors):
        for g, p in enumerate(iteration):
            nd = p.nodes
            if np.any(nd["is_categorical"]):
                raise ValueError("categorical HistGradientBoosting splits are not covered by this reference")
            leaf = nd["is_leaf"].astype(bool)
            th = nd["num_threshold"].astype(np.float64)
            mgl = nd["missing_go_to_left"].astype(bool)

            def rule(col, n, th=th, mgl=mgl):
                with np.errstate(invalid="ignore"):
                    return np.where(np.isnan(col), mgl[n], col <= th[n])

            node = lambda key: nd[key].astype(np.int64)  # noqa: E731 (unsigned in the array)
            trees.append(Tree(g, np.where(leaf, -1, node("left")), np.where(leaf, -1, node("right")),
                              np.where(leaf, -2, node("feature_idx")), th, np.where(leaf, nd["value"], 0.0),
                              np.where(leaf, np.arange(len(nd)), -1), rule, i * k + g))
    base = np.asarray(model._baseline_prediction, dtype=np.float64).reshape(-1)
    return Ensemble("hgb", trees, k, model.n_features_in_, base)


def catboost(model):
    """CatBoost's JSON (``save_model(format="json")``), each oblivious tree expanded into one
    binary tree per output whose leaf ids are CatBoost's leaf indexes (bit ``i`` set when
    split ``i`` is true), as ``calc_leaf_indexes`` gives them."""
    with tempfile.TemporaryDirectory(prefix="difftest-cb-") as d:
        path = os.path.join(d, "m.json")
        model.save_model(path, format="json")
        with open(path) as f:
            doc = json.load(f)
    if doc["features_info"].get("categorical_features"):
        raise ValueError("categorical CatBoost features are not covered by this reference")
    ff = {f["feature_index"]: f for f in doc["features_info"]["float_features"]}
    scale, bias = doc.get("scale_and_bias", [1.0, [0.0]])
    bias = np.asarray(bias, dtype=np.float64).reshape(-1)
    k = len(bias)
    trees = []
    for i, tr in enumerate(doc["oblivious_trees"]):
        levels = []
        for s in tr["splits"]:
            f = ff[s["float_feature_index"]]
            levels.append((f["flat_feature_index"], float(s["border"]), f.get("nan_value_treatment") == "AsTrue"))
        vals = np.asarray(tr["leaf_values"], dtype=np.float64).reshape(-1, k) * scale
        trees += [_cb_tree(levels, vals[:, g], g, i) for g in range(k)]
    return Ensemble("catboost", trees, k, max(f["flat_feature_index"] for f in ff.values()) + 1, bias)


def _cb_tree(levels, leaf_values, group, source):
    left, right, feature, threshold, value, leaf_id, level_of = [], [], [], [], [], [], []

    def build(level, index):
        n = len(left)
        for a, v in ((left, -1), (right, -1), (feature, -2), (threshold, 0.0), (value, 0.0), (leaf_id, -1),
                     (level_of, -1)):
            a.append(v)
        if level < 0:
            value[n], leaf_id[n] = leaf_values[index], index
            return n
        feature[n], threshold[n], level_of[n] = levels[level][0], levels[level][1], level
        left[n] = build(level - 1, index)
        right[n] = build(level - 1, index | (1 << level))
        return n

    build(len(levels) - 1, 0)

    def rule(col, n):
        _, border, nan_true = levels[level_of[n]]
        v = col.astype(np.float32)
        with np.errstate(invalid="ignore"):
            return ~np.where(np.isnan(v), nan_true, v > np.float32(border))

    return Tree(group, left, right, feature, threshold, value, leaf_id, rule, source)


# --- interventional TreeSHAP ---------------------------------------------------------------


def _weights(depth):
    """``wa[a, b] = (a-1)! b! / (a+b)!`` and ``wb[a, b] = a! (b-1)! / (a+b)!``."""
    n = depth + 1
    wa, wb = np.zeros((n, n)), np.zeros((n, n))
    for a in range(n):
        for b in range(n):
            if a + b == 0:
                continue
            if a:
                wa[a, b] = math.factorial(a - 1) * math.factorial(b) / math.factorial(a + b)
            if b:
                wb[a, b] = math.factorial(a) * math.factorial(b - 1) / math.factorial(a + b)
    return wa, wb


def interventional(ens, x, z):
    """Interventional TreeSHAP of rows ``x`` against references ``z``, exactly:
    ``(rows, features, groups)`` averaged over the references.

    For one pair ``(x, z)`` the game is ``v(S) = f(x_S, z_rest)``. A leaf is reached by the
    hybrid exactly when every feature ``f`` on its path is either in ``S`` with x going the
    path's way at every split on ``f``, or out of ``S`` with z doing so. So each leaf reads
    the features where only x goes its way (set A, must be in S) and where only z does (set B,
    must be out); a feature where neither does makes the leaf unreachable. The leaf's game is
    ``value * [A in S, B disjoint from S]``, whose Shapley values are
    ``value * (|A|-1)! |B|! / (|A|+|B|)!`` for a feature of A and
    ``-value * |A|! (|B|-1)! / (|A|+|B|)!`` for one of B (the terms of Lundberg's
    interventional recursion, in closed form). The decisions of x and z at every split are
    the library's rule (checked against the library's leaves by the test)."""
    nx, nz, F = x.shape[0], z.shape[0], ens.features
    phi = np.zeros((nx, F, ens.groups))
    for t in ens.trees:
        dx, dz = t.goes_left(x), t.goes_left(z)
        paths = t.paths()
        wa, wb = _weights(max(len(p) for _, p in paths))
        for leaf, path in paths:
            v = t.value[leaf]
            if v == 0.0 or not path:
                continue
            by_feature = {}
            for n, left in path:
                by_feature.setdefault(int(t.feature[n]), []).append((n, left))
            xok, zok = {}, {}
            for f, nodes in by_feature.items():
                xok[f] = np.logical_and.reduce([dx[:, n] == left for n, left in nodes])
                zok[f] = np.logical_and.reduce([dz[:, n] == left for n, left in nodes])
            alive = np.ones((nx, nz), dtype=bool)
            na = np.zeros((nx, nz), dtype=np.int64)
            nb = np.zeros((nx, nz), dtype=np.int64)
            only_x, only_z = {}, {}
            for f in by_feature:
                xo, zo = xok[f][:, None], zok[f][None, :]
                alive &= xo | zo
                only_x[f] = xo & ~zo
                only_z[f] = ~xo & zo
                na += only_x[f]
                nb += only_z[f]
            if not alive.any():
                continue
            ga, gb = wa[na, nb] * alive, wb[na, nb] * alive
            for f in by_feature:
                contrib = v * (only_x[f] * ga - only_z[f] * gb)
                phi[:, f, t.group] += contrib.sum(axis=1)
    return phi / nz
