"""Fixtures that put inputs at every split threshold: fixtures/trees/boundary_<case>/.

Run: /opt/refvenv/bin/python tools/boundary_fixtures.py [fixtures/trees]

Models are trained the way users train them: on float64 data as scikit-learn ships it (no
rounding to float32 first), with repeated values (rounded measurements, integer counts), NaN
where the library handles it, and categorical columns. The rows to explain are training rows
plus, for every split node, a training row that reaches the node with the split feature set to
each boundary input of that split:

    numeric split, threshold t:  t; nextafter(t, -inf); nextafter(t, +inf); the largest
                                 training value <= t and the smallest > t; the float32 values
                                 next to t (rounded down and up)
    categorical split:           every category in the set and one not in it, c + 0.5,
                                 -0.5, -1, a category beyond every set, NaN

The expected values are the libraries' own, for the float64 rows as written (data.csv holds
repr() of each float64, so it reads back to the same number):

    leaves.csv        row, then the leaf each tree sends the row to, one column per tree in the
                      order embex numbers trees (file order; scikit-learn classifier forests
                      repeat a tree once per class), in the library's node numbering
                      (LightGBM pred_leaf: leaf index; XGBoost pred_leaf: node id; scikit-learn
                      apply: node id)
    expected.csv      TreeSHAP attributions (pred_contrib / pred_contribs / shap.TreeExplainer)
    predictions.csv   the library's margin and probability
    meta.json         library versions, parameters, what was fitted on what

The `boundary_lgb_timestamps` case holds a feature whose values (seconds around 1.7e9) differ
below float32 resolution; LightGBM compares them in float64, a float32 device cannot, and embex
must say so (tests/tests/trees_boundaries.rs).
"""

import json
import os
import sys

import lightgbm as lgb
import numpy as np
import shap
import sklearn
import xgboost as xgb
from sklearn import datasets, ensemble

sys.path.insert(0, os.path.dirname(__file__))
import export_sklearn  # noqa: E402
import tree_fixtures as tf  # noqa: E402

ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "fixtures", "trees")
tf.ROOT = ROOT
RNG = np.random.default_rng(11)


# ---------------------------------------------------------------- splits of each library
# Each returns, per tree, a list of splits (node id, feature, threshold or None, categories or
# None) and a parent map, so that rows reaching a node can be found from the library's leaves.

def lgb_trees(bst):
    trees = []
    for block in bst.model_to_string().split("\nTree=")[1:]:
        block = block.split("end of trees")[0]
        kv = dict(line.split("=", 1) for line in block.splitlines()[1:] if "=" in line)
        leaves = int(kv["num_leaves"])
        if leaves == 1:
            trees.append(([], {}))
            continue
        feat = [int(x) for x in kv["split_feature"].split()]
        thr = [float(x) for x in kv["threshold"].split()]
        dec = [int(x) for x in kv["decision_type"].split()]
        left = [int(x) for x in kv["left_child"].split()]
        right = [int(x) for x in kv["right_child"].split()]
        cat_b = [int(x) for x in kv.get("cat_boundaries", "").split()]
        cat_t = [int(x) for x in kv.get("cat_threshold", "").split()]
        parent = {}  # ("s", i) split node or ("l", i) leaf -> parent split index
        splits = []
        for i in range(leaves - 1):
            for c in (left[i], right[i]):
                parent[("s", c) if c >= 0 else ("l", ~c)] = i
            if dec[i] & 1:
                k = int(thr[i])
                words = cat_t[cat_b[k]:cat_b[k + 1]]
                cats = [w * 32 + b for w, word in enumerate(words) for b in range(32) if word >> b & 1]
                splits.append((i, feat[i], None, cats))
            else:
                splits.append((i, feat[i], thr[i], None))
        trees.append((splits, parent))
    return trees


def lgb_reaches(tree, leaf, node):
    _, parent = tree
    key = ("l", leaf)
    while key in parent:
        p = parent[key]
        if p == node:
            return True
        key = ("s", p)
    return False


def xgb_trees(bst):
    model = json.loads(bst.save_raw("json"))
    trees = []
    for t in model["learner"]["gradient_booster"]["model"]["trees"]:
        left, right = t["left_children"], t["right_children"]
        parent = {c: i for i in range(len(left)) for c in (left[i], right[i]) if c != -1}
        cat_nodes = dict(zip(t.get("categories_nodes", []), range(len(t.get("categories_nodes", [])))))
        seg, sizes, cats_all = t.get("categories_segments", []), t.get("categories_sizes", []), t.get("categories", [])
        splits = []
        for i in range(len(left)):
            if left[i] == -1:
                continue
            f = t["split_indices"][i]
            if t["split_type"][i] == 1:
                k = cat_nodes[i]
                splits.append((i, f, None, cats_all[seg[k]:seg[k] + sizes[k]]))
            else:
                splits.append((i, f, float(np.float32(t["split_conditions"][i])), None))
        trees.append((splits, parent))
    return trees


def node_reaches(tree, leaf, node):
    _, parent = tree
    while leaf in parent:
        leaf = parent[leaf]
        if leaf == node:
            return True
    return False


def sk_trees(members):
    trees = []
    for m in members:
        tr = m.tree_
        parent = {c: i for i in range(tr.node_count) for c in (tr.children_left[i], tr.children_right[i]) if c != -1}
        splits = [(i, int(tr.feature[i]), float(tr.threshold[i]), None)
                  for i in range(tr.node_count) if tr.children_left[i] != -1]
        trees.append((splits, parent))
    return trees


# ---------------------------------------------------------------- boundary rows

def boundary_values(X, j, threshold, cats, lib):
    if cats is not None:
        col = X[:, j][~np.isnan(X[:, j])]
        top = int(np.nanmax(col)) if col.size else 0
        out = []
        for c in cats:
            out += [float(c), c + 0.5]
        missing = [c for c in range(top + 2) if c not in cats]
        out += [float(missing[0]), -0.5, -1.0, float(top + 100), np.nan]
        return out
    t = threshold
    col = np.unique(X[:, j][~np.isnan(X[:, j])])
    below, above = col[col <= t], col[col > t]
    out = [t, np.nextafter(t, -np.inf), np.nextafter(t, np.inf)]
    if below.size:
        out.append(float(below[-1]))
    if above.size:
        out.append(float(above[0]))
    t32 = np.float32(t)
    for v in (t32, np.nextafter(t32, np.float32(-np.inf)), np.nextafter(t32, np.float32(np.inf))):
        out.append(float(v))
    out += ZERO_BAND
    seen, uniq = set(), []
    for v in out:
        key = repr(float(v))  # keeps -0.0 apart from 0.0
        if key not in seen:
            seen.add(key)
            uniq.append(v)
    return uniq


# Inputs at and around zero, at every numeric split: LightGBM reads |x| <= kZeroThreshold (the
# float32 1e-35, 1.0000000180025095e-35 as float64) as 0.0 before any split and writes
# +-kZeroThreshold as the thresholds of its zero bin; subnormals and -0.0 test the other
# libraries' casts and comparisons.
_KZERO = float(np.float32(1e-35))
ZERO_BAND = [0.0, -0.0, 1e-35, -1e-35, _KZERO, -_KZERO, float(np.nextafter(_KZERO, np.inf)),
             float(np.nextafter(-_KZERO, -np.inf)), 5e-324, -5e-324, 1e-40, -1e-40]


def boundary_rows(X, trees, leaves, reaches, lib, per_tree_limit=None, plain=40):
    """Training rows, then one row per (split, boundary value)."""
    rows = [X[i] for i in RNG.choice(len(X), size=min(plain, len(X)), replace=False)]
    for k, tree in enumerate(trees):
        splits = tree[0] if per_tree_limit is None else tree[0][:per_tree_limit]
        for node, j, t, cats in splits:
            reach = [i for i in range(len(X)) if reaches(tree, leaves[i, k], node)]
            base = X[reach[RNG.integers(len(reach))]] if reach else X[RNG.integers(len(X))]
            for v in boundary_values(X, j, t, cats, lib):
                r = base.copy()
                r[j] = v
                rows.append(r)
    return np.array(rows)


def write_leaves(name, leaves):
    with open(os.path.join(ROOT, name, "leaves.csv"), "w") as f:
        f.write("row," + ",".join(f"tree{k}" for k in range(leaves.shape[1])) + "\n")
        for i, row in enumerate(leaves):
            f.write(f"{i}," + ",".join(str(int(v)) for v in row) + "\n")


# ---------------------------------------------------------------- cases

def lgb_boundary(name, X, y, names, params, rounds, categorical=(), note=""):
    params = dict(params, num_threads=1, seed=0, verbose=-1, deterministic=True)
    ds = lgb.Dataset(X, label=y, feature_name=names, categorical_feature=list(categorical) or "auto",
                     free_raw_data=False)
    bst = lgb.train(params, ds, num_boost_round=rounds)
    trees = lgb_trees(bst)
    train_leaves = bst.predict(X, pred_leaf=True)
    Xe = boundary_rows(X, trees, train_leaves, lgb_reaches, "lightgbm")
    n, f = Xe.shape
    margin = np.asarray(bst.predict(Xe, raw_score=True), dtype=np.float64)
    prob = np.asarray(bst.predict(Xe), dtype=np.float64)
    if margin.ndim == 1:
        margin, prob = margin[:, None], prob[:, None]
    k = margin.shape[1]
    c = np.asarray(bst.predict(Xe, pred_contrib=True), dtype=np.float64).reshape(n, k, f + 1)

    def save(d):
        bst.save_model(os.path.join(d, "model.txt"))
        return "model.txt"

    tf.write_case(name, save, names, Xe, c[:, :, :-1], c[:, :, -1], margin, prob,
                  {"library": "lightgbm", "format": "lightgbm", "params": params, "rounds": rounds,
                   "explainer": "lightgbm pred_contrib (path-dependent TreeSHAP)", "trained_on": "float64",
                   "leaves": "pred_leaf (leaf index)", "note": note})
    write_leaves(name, np.asarray(bst.predict(Xe, pred_leaf=True)))


def xgb_boundary(name, X, y, names, params, rounds, feature_types=None, note=""):
    cat = feature_types is not None
    dtrain = xgb.DMatrix(X, label=y, feature_names=names, feature_types=feature_types, enable_categorical=cat)
    params = dict(params, nthread=1, seed=0)
    bst = xgb.train(params, dtrain, num_boost_round=rounds)
    trees = xgb_trees(bst)
    train_leaves = bst.predict(dtrain, pred_leaf=True).reshape(len(X), -1)
    Xe = boundary_rows(X, trees, train_leaves, node_reaches, "xgboost")
    de = xgb.DMatrix(Xe, feature_names=names, feature_types=feature_types, enable_categorical=cat)
    margin = bst.predict(de, output_margin=True).astype(np.float64)
    prob = bst.predict(de).astype(np.float64)
    if margin.ndim == 1:
        margin, prob = margin[:, None], prob[:, None]
    c = bst.predict(de, pred_contribs=True).astype(np.float64)
    if c.ndim == 2:
        c = c[:, None, :]

    def save(d):
        bst.save_model(os.path.join(d, "model.json"))
        return "model.json"

    tf.write_case(name, save, names, Xe, c[:, :, :-1], c[:, :, -1], margin, prob,
                  {"library": "xgboost", "format": "xgboost", "params": params, "rounds": rounds,
                   "explainer": "xgboost pred_contribs (path-dependent TreeSHAP)", "trained_on": "float64",
                   "leaves": "pred_leaf (node id)", "note": note})
    write_leaves(name, bst.predict(de, pred_leaf=True).reshape(len(Xe), -1))


def sk_boundary(name, model, X, y, names, note=""):
    model.fit(X, y)
    if isinstance(model, ensemble.GradientBoostingClassifier):
        members = [m for stage in model.estimators_ for m in stage]
        repeat = 1
    else:
        members = list(model.estimators_)
        repeat = len(model.classes_) if hasattr(model, "classes_") else 1
    trees = sk_trees(members)
    train_leaves = model.apply(X).reshape(len(X), -1)
    Xe = boundary_rows(X, trees, train_leaves, node_reaches, "sklearn", per_tree_limit=12)
    ex = shap.TreeExplainer(model)
    sv = np.asarray(ex.shap_values(Xe, check_additivity=True), dtype=np.float64)
    sv = sv[:, None, :] if sv.ndim == 2 else np.transpose(sv, (0, 2, 1))
    k = sv.shape[1]
    base = np.broadcast_to(np.atleast_1d(np.asarray(ex.expected_value, dtype=np.float64)), (len(Xe), k)).copy()
    if isinstance(model, ensemble.GradientBoostingClassifier):
        m = model.decision_function(Xe).astype(np.float64)
        margin = m[:, None] if m.ndim == 1 else m
        p = model.predict_proba(Xe).astype(np.float64)
        prob = p[:, 1:] if k == 1 else p
    else:
        margin = model.predict_proba(Xe).astype(np.float64)
        prob = margin

    def save(d):
        export_sklearn.save(model, os.path.join(d, "model.json"))
        return "model.json"

    tf.write_case(name, save, names, Xe, sv, base, margin, prob,
                  {"library": "scikit-learn", "format": "sklearn", "estimator": type(model).__name__,
                   "explainer": "shap.TreeExplainer (path-dependent), model_output=raw", "trained_on": "float64",
                   "leaves": "apply (node id)", "note": note})
    write_leaves(name, np.repeat(model.apply(Xe).reshape(len(Xe), -1), repeat, axis=1))


def main():
    bc = datasets.load_breast_cancer()
    bc_names = [f"f{i}_" + n.replace(" ", "_") for i, n in enumerate(bc.feature_names)]
    # Ten columns of the cancer data as shipped (float64, 2-4 decimals: many repeated values).
    cols = [0, 1, 2, 4, 6, 10, 12, 20, 21, 27]
    Xbc = bc.data[:, cols].copy()
    names = [bc_names[c] for c in cols]
    Xbc_nan = Xbc.copy()
    Xbc_nan[RNG.random(Xbc.shape) < 0.05] = np.nan
    dia = datasets.load_diabetes()
    Xd, d_names = dia.data.copy(), list(dia.feature_names)
    wine = datasets.load_wine()
    Xw = wine.data.copy()
    w_names = [n.replace("/", "_") for n in wine.feature_names]
    # Integer counts and a categorical column (as a user's count features and a room id).
    n = 600
    room = RNG.integers(0, 6, n).astype(np.float64)
    seen = RNG.poisson(4.0, n).astype(np.float64)
    saved = np.minimum(seen, RNG.poisson(2.0, n)).astype(np.float64)
    minutes = np.round(RNG.uniform(0, 10, n), 1)
    Xcnt = np.column_stack([room, seen, saved, minutes])
    ycnt = ((np.isin(room, [1, 4]) * 1.5 + 0.4 * saved - 0.2 * seen + 0.1 * minutes
             + RNG.normal(scale=0.3, size=n)) > 0.8).astype(np.float64)
    cnt_names = ["room", "victims_seen", "victims_saved", "minutes"]
    # Seconds since the epoch: neighbours 1 s apart, far below float32's 128 s spacing there.
    ts = 1.7e9 + RNG.integers(0, 4000, n).astype(np.float64)
    Xts = np.column_stack([ts, minutes])
    yts = (ts - 1.7e9) / 1000.0 + RNG.normal(scale=0.2, size=n)

    lgb_boundary("boundary_lgb_cancer", Xbc_nan, bc.target, names,
                 {"objective": "binary", "num_leaves": 8, "learning_rate": 0.1, "min_data_in_leaf": 5}, 25,
                 note="float64 measurements with 5% NaN")
    lgb_boundary("boundary_lgb_diabetes", Xd, dia.target, d_names,
                 {"objective": "regression", "num_leaves": 8, "learning_rate": 0.1, "min_data_in_leaf": 5}, 25,
                 note="float64 standardized features as scikit-learn ships them")
    lgb_boundary("boundary_lgb_wine", Xw, wine.target, w_names,
                 {"objective": "multiclass", "num_class": 3, "num_leaves": 6, "learning_rate": 0.2,
                  "min_data_in_leaf": 5}, 8, note="multi-class")
    lgb_boundary("boundary_lgb_counts", Xcnt, ycnt, cnt_names,
                 {"objective": "binary", "num_leaves": 8, "learning_rate": 0.1, "min_data_in_leaf": 5,
                  "min_data_per_group": 5, "cat_smooth": 1.0}, 25, categorical=[0],
                 note="integer counts, a rounded column and a categorical column")
    Xz = np.round(Xd, 2)
    lgb_boundary("boundary_lgb_zero", Xz, dia.target, d_names,
                 {"objective": "regression", "num_leaves": 8, "learning_rate": 0.1, "min_data_in_leaf": 5,
                  "zero_as_missing": True}, 20, note="rounded to 2 decimals (many zeros), missing type Zero")
    lgb_boundary("boundary_lgb_timestamps", Xts, yts, ["timestamp", "minutes"],
                 {"objective": "regression", "num_leaves": 8, "learning_rate": 0.2, "min_data_in_leaf": 5}, 10,
                 note="a feature that float32 cannot resolve: embex warns")

    xgb_boundary("boundary_xgb_cancer", Xbc_nan, bc.target, names,
                 {"objective": "binary:logistic", "max_depth": 3, "eta": 0.3}, 20,
                 note="float64 measurements with 5% NaN; XGBoost reads them as float32")
    xgb_boundary("boundary_xgb_counts", Xcnt, ycnt, cnt_names,
                 {"objective": "binary:logistic", "max_depth": 3, "eta": 0.3, "tree_method": "hist",
                  "max_cat_to_onehot": 1}, 20, feature_types=["c", "q", "q", "q"],
                 note="integer counts, a rounded column and a categorical column")
    xgb_boundary("boundary_xgb_wine", Xw, wine.target, w_names,
                 {"objective": "multi:softprob", "num_class": 3, "max_depth": 3, "eta": 0.3}, 6,
                 note="multi-class")

    sk_boundary("boundary_sk_rf_cancer",
                ensemble.RandomForestClassifier(n_estimators=12, max_depth=5, random_state=0),
                Xbc, bc.target, names, note="float64 measurements; scikit-learn reads them as float32")
    sk_boundary("boundary_sk_gbc_counts",
                ensemble.GradientBoostingClassifier(n_estimators=15, max_depth=3, random_state=0),
                Xcnt, ycnt, cnt_names, note="integer counts and a rounded column")


if __name__ == "__main__":
    main()
