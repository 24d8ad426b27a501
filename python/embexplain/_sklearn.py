"""Export scikit-learn trees, forests and (Hist)GradientBoosting as the JSON `embex` reads
(`--format sklearn`).

Schema (version 1: trees, forests, GradientBoosting*), one object:

    format         "embex-sklearn-trees"
    version        1
    sklearn        scikit-learn version that wrote it
    estimator      class name (DecisionTree*, RandomForest*, ExtraTrees*, GradientBoosting*)
    n_features     number of input columns
    n_outputs      output groups (1 for regression / binary GB, n_classes for classifier forests
                   and multi-class GB)
    link           "identity" | "logistic" | "softmax" (how margins become probabilities)
    base_score     list of n_outputs raw (margin-space) offsets added to every prediction
    tree_scale     factor applied to the sum of the trees (1/n_trees for forests, the learning
                   rate for gradient boosting)
    trees          list of trees, each with the arrays of sklearn's `tree_` object:
        group                    output group the tree adds to
        children_left/right      child node ids, -1 at leaves
        feature                  split feature per node (-2 at leaves)
        threshold                split threshold per node (float64; rule is x <= t); an
                                 infinite threshold (scikit-learn >= 1.3 writes +inf for a
                                 split of missing values from all others) is written as
                                 +-DBL_MAX, which JSON can hold and which routes every finite
                                 input the same way (scikit-learn refuses infinite inputs)
        missing_go_to_left       1 if NaN goes left (sklearn >= 1.3), per node
        value                    leaf value per node for this group (class fraction for
                                 classifier forests, raw value for regression/GB)
        weighted_n_node_samples  cover per node (what shap's TreeExplainer weighs paths by)

Schema version 2 (HistGradientBoostingClassifier / Regressor): version 1's keys, and

    version        2
    input          "float64": the library compares float64 input with float64 thresholds
                   (HistGradientBoosting converts X to float64), so embex places each input on
                   the f32 grid it uses for LightGBM; "float32" would mean version 1's rule
                   (the input cast to float32 first)
    link           also "exp" (loss poisson / gamma: the raw prediction is the log of the mean)
    base_score     `_baseline_prediction` (one value per tree of an iteration)
    tree_scale     1.0 (HistGradientBoosting's leaf values are already shrunk)
    trees          per iteration, per class / output, one tree from `_predictors[i][k].nodes`:
        children_left/right      `left` / `right`, -1 at leaves (`is_leaf`)
        feature                  `feature_idx`, -2 at leaves
        threshold                `num_threshold` (float64, x <= t goes left)
        missing_go_to_left       `missing_go_to_left` (NaN follows it)
        value                    `value` (the leaf's raw contribution)
        weighted_n_node_samples  `count` (what shap.TreeExplainer weighs paths by)
        is_categorical           `is_categorical`: embex rejects categorical splits (their
                                 bitsets are not exported)

Version 1 is written whenever it suffices, so files of trees, forests and GradientBoosting
are the same as before; version 2 exists so that a version-1 reader refuses a
HistGradientBoosting file instead of rounding its float64 comparisons to float32. Models with
categorical features (`categorical_features`, which reorders and encodes columns before the
trees see them) are refused here, naming the features.

Values are in the space shap.TreeExplainer explains with model_output="raw": class
probabilities for classifier forests, log-odds / raw scores for gradient boosting.
"""

import json
import sys

import numpy as np
import sklearn
from sklearn import ensemble, tree


def _thresholds(values):
    """Thresholds as JSON numbers: +-inf become +-DBL_MAX (see the schema)."""
    big = sys.float_info.max
    return [float(x) if np.isfinite(x) else (big if x > 0 else -big) for x in np.asarray(values, dtype=np.float64)]


def _tree_arrays(t, group, column):
    tr = t.tree_
    v = tr.value[:, :, :]  # (nodes, n_outputs, n_classes)
    if column == "fraction":
        s = v[:, 0, :].sum(axis=1, keepdims=True)
        vals = (v[:, 0, :] / np.where(s == 0, 1, s))[:, group]
    else:
        vals = v[:, 0, 0]
    mgl = getattr(tr, "missing_go_to_left", None)
    if mgl is None:
        mgl = np.zeros(tr.node_count, dtype=np.uint8)
    return {
        "group": int(group),
        "children_left": tr.children_left.tolist(),
        "children_right": tr.children_right.tolist(),
        "feature": tr.feature.tolist(),
        "threshold": _thresholds(tr.threshold),
        "missing_go_to_left": [int(x) for x in mgl],
        "value": [float(x) for x in vals],
        "weighted_n_node_samples": [float(x) for x in tr.weighted_n_node_samples],
    }


def _hgb_tree(predictor, group):
    nd = predictor.nodes
    leaf = nd["is_leaf"].astype(bool)
    return {
        "group": int(group),
        "children_left": np.where(leaf, -1, nd["left"].astype(np.int64)).tolist(),
        "children_right": np.where(leaf, -1, nd["right"].astype(np.int64)).tolist(),
        "feature": np.where(leaf, -2, nd["feature_idx"].astype(np.int64)).tolist(),
        "threshold": _thresholds(nd["num_threshold"]),
        "missing_go_to_left": [int(x) for x in nd["missing_go_to_left"]],
        "value": [float(x) for x in nd["value"]],
        "weighted_n_node_samples": [float(x) for x in nd["count"]],
        "is_categorical": [int(x) for x in nd["is_categorical"]],
    }


def _export_hgb(model, out):
    cat = getattr(model, "is_categorical_", None)
    if getattr(model, "_preprocessor", None) is not None or (cat is not None and np.any(cat)):
        idx = [int(i) for i in np.flatnonzero(cat)] if cat is not None else []
        names = getattr(model, "feature_names_in_", None)
        which = ", ".join(f"{i} ({names[i]})" if names is not None else str(i) for i in idx)
        raise TypeError(f"{type(model).__name__}: categorical feature(s) {which} are not supported "
                        "(embex reads numeric HistGradientBoosting splits only)")
    k = int(model.n_trees_per_iteration_)
    trees = [_hgb_tree(p, g) for iteration in model._predictors for g, p in enumerate(iteration)]
    base = np.asarray(model._baseline_prediction, dtype=np.float64).reshape(-1)
    if isinstance(model, ensemble.HistGradientBoostingClassifier):
        link = "logistic" if k == 1 else "softmax"
    else:
        link = {"squared_error": "identity", "absolute_error": "identity", "quantile": "identity",
                "poisson": "exp", "gamma": "exp"}.get(model.loss)
        if link is None:
            raise TypeError(f"{type(model).__name__}: loss {model.loss!r} is not supported")
    out.update(version=2, input="float64", n_outputs=k, link=link, base_score=[float(b) for b in base],
               tree_scale=1.0, trees=trees)
    return out


def export(model):
    name = type(model).__name__
    out = {"format": "embex-sklearn-trees", "version": 1, "sklearn": sklearn.__version__,
           "estimator": name, "n_features": int(model.n_features_in_)}
    if isinstance(model, (ensemble.HistGradientBoostingClassifier, ensemble.HistGradientBoostingRegressor)):
        return _export_hgb(model, out)
    trees = []
    if isinstance(model, (tree.DecisionTreeClassifier, tree.DecisionTreeRegressor)):
        members, scale = [model], 1.0
    elif isinstance(model, (ensemble.RandomForestClassifier, ensemble.RandomForestRegressor,
                            ensemble.ExtraTreesClassifier, ensemble.ExtraTreesRegressor)):
        members, scale = list(model.estimators_), 1.0 / len(model.estimators_)
    else:
        members, scale = None, None
    if members is not None:
        if hasattr(model, "classes_"):
            k = len(model.classes_)
            for m in members:
                for g in range(k):
                    trees.append(_tree_arrays(m, g, "fraction"))
            out.update(n_outputs=k, link="identity", base_score=[0.0] * k)
        else:
            for m in members:
                trees.append(_tree_arrays(m, 0, "raw"))
            out.update(n_outputs=1, link="identity", base_score=[0.0])
        out["tree_scale"] = scale
    elif isinstance(model, (ensemble.GradientBoostingClassifier, ensemble.GradientBoostingRegressor)):
        est = model.estimators_  # (n_stages, K)
        k = est.shape[1]
        for stage in est:
            for g, m in enumerate(stage):
                trees.append(_tree_arrays(m, g, "raw"))
        x0 = np.zeros((1, model.n_features_in_))
        base = model._raw_predict_init(x0)[0]
        link = "identity"
        if isinstance(model, ensemble.GradientBoostingClassifier):
            link = "logistic" if k == 1 else "softmax"
        out.update(n_outputs=k, link=link, base_score=[float(b) for b in base],
                   tree_scale=float(model.learning_rate))
    else:
        raise TypeError(f"unsupported estimator {name}")
    out["trees"] = trees
    return out


def save(model, path):
    out = export(model)  # before opening: a refused model leaves no file
    with open(path, "w") as f:
        json.dump(out, f, separators=(",", ":"))


def main(argv):
    """`MODEL.pkl OUT.json`: export a pickled model; one line and a non-zero exit on failure."""
    import pickle
    if len(argv) != 2:
        return "usage: export_sklearn.py MODEL.pkl OUT.json"
    with open(argv[0], "rb") as f:
        model = pickle.load(f)
    try:
        save(model, argv[1])
    except TypeError as e:  # an unsupported estimator or feature: one line, non-zero exit
        return f"{argv[0]}: {e}"
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
