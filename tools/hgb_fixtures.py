"""scikit-learn HistGradientBoosting fixtures: fixtures/trees/sk_hgb_<case>/.

Run: /opt/refvenv/bin/python tools/hgb_fixtures.py [fixtures/trees]
(scikit-learn==1.9.1, shap==0.51.0, numpy==2.4.6; versions are recorded in each meta.json)

HistGradientBoosting converts its input to float64 and compares it with float64 thresholds
(`x <= num_threshold` goes left, NaN follows `missing_go_to_left`), as LightGBM does. So the
models are trained on float64 data as scikit-learn ships it (not rounded to float32), with
repeated values and NaN, and the rows to explain are some training rows plus, for a selection
of split nodes (those where rounding the input to the nearest float32 would go the wrong way
first), a training row that reaches the node with the split feature set to the threshold read
back from the model, one float64 step either side, and the float32 values next to it.

Each folder has the layout of tools/tree_fixtures.py (model.json via tools/export_sklearn.py,
data.csv, expected.csv, predictions.csv, meta.json) plus leaves.csv as
tools/boundary_fixtures.py writes it:

    expected.csv      shap.TreeExplainer(model).shap_values (path-dependent, model_output raw);
                      prediction = model._raw_predict
    predictions.csv   margin = _raw_predict; probability = predict_proba (class 1 for binary)
                      or predict (regressor)
    leaves.csv        the node each tree sends the row to, in `_predictors` order (iteration,
                      then class), from scikit-learn's own TreePredictor.predict run on a copy
                      of the tree whose leaf values are their node ids

It also writes a one-tree cut of the binary model as a fuzz seed (fuzz/seeds/sklearn/).
"""

import copy
import json
import os
import sys

import numpy as np
import shap
import sklearn
from sklearn import datasets, ensemble
from sklearn.ensemble._hist_gradient_boosting.predictor import TreePredictor

sys.path.insert(0, os.path.dirname(__file__))
import export_sklearn  # noqa: E402
import tree_fixtures as tf  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "..", "fixtures", "trees")
tf.ROOT = ROOT
tf.VERSIONS = {"scikit-learn": sklearn.__version__, "shap": shap.__version__, "numpy": np.__version__}
RNG = np.random.default_rng(23)


def predictors(model):
    return [p for iteration in model._predictors for p in iteration]


def leaves(model, X):
    """The node each tree reaches, by scikit-learn's own raw-data predictor."""
    known, f_idx_map = model._bin_mapper.make_known_categories_bitsets()
    out = []
    for p in predictors(model):
        nodes = p.nodes.copy()
        nodes["value"] = np.arange(len(nodes), dtype=np.float64)
        q = TreePredictor(nodes, p.binned_left_cat_bitsets, p.raw_left_cat_bitsets)
        out.append(q.predict(X, known, f_idx_map, n_threads=1))
    return np.column_stack(out).astype(np.int64)


def nearest_misroutes(t, v):
    """Whether the float64 value v, rounded to the nearest float32, falls on the other side of
    the threshold t rounded down to float32 than v falls of t."""
    t32 = np.float32(t)
    if float(t32) > t:
        t32 = np.nextafter(t32, np.float32(-np.inf))
    return (float(np.float32(v)) <= float(t32)) != (v <= t)


def boundary_values(t):
    t32 = np.float32(t)
    out = [t, np.nextafter(t, -np.inf), np.nextafter(t, np.inf), float(t32),
           float(np.nextafter(t32, np.float32(np.inf)))]
    seen, uniq = set(), []
    for v in out:
        if v not in seen:
            seen.add(v)
            uniq.append(float(v))
    return uniq


def boundary_rows(model, X, plain, splits):
    """`plain` training rows, then rows at the thresholds of `splits` split nodes (distinct
    feature and threshold), those that nearest rounding gets wrong first."""
    rows = [X[i] for i in RNG.choice(len(X), size=plain, replace=False)]
    train_leaves = leaves(model, X)
    candidates, seen = [], set()
    for k, p in enumerate(predictors(model)):
        nd = p.nodes
        parent = {int(c): i for i in range(len(nd)) if not nd["is_leaf"][i] for c in (nd["left"][i], nd["right"][i])}
        for i in range(len(nd)):
            if nd["is_leaf"][i]:
                continue
            key = (int(nd["feature_idx"][i]), float(nd["num_threshold"][i]))
            if key in seen:
                continue
            seen.add(key)
            trap = any(nearest_misroutes(key[1], v) for v in boundary_values(key[1]))
            candidates.append((not trap, k, i, key, parent))
    # Trapped thresholds first, then the rest in a seeded order.
    order = RNG.permutation(len(candidates))
    candidates = sorted((candidates[o] for o in order), key=lambda c: c[0])
    trapped = sum(1 for c in candidates if not c[0])
    for _, k, node, (j, t), parent in candidates[:splits]:
        def reaches(leaf):
            while leaf in parent:
                leaf = parent[leaf]
                if leaf == node:
                    return True
            return False
        reach = [r for r in range(len(X)) if reaches(int(train_leaves[r, k]))]
        base = X[reach[RNG.integers(len(reach))]]
        for v in boundary_values(t):
            r = base.copy()
            r[j] = v
            rows.append(r)
    return np.array(rows), trapped


def hgb_case(name, model, X, y, names, plain, splits, note=""):
    model.fit(X, y)
    score = float(model.score(X, y))
    Xe, trapped = boundary_rows(model, X, plain, splits)
    n = len(Xe)
    margin = np.asarray(model._raw_predict(Xe), dtype=np.float64)
    k = margin.shape[1]
    if isinstance(model, ensemble.HistGradientBoostingClassifier):
        p = model.predict_proba(Xe).astype(np.float64)
        prob = p[:, 1:] if k == 1 else p
    else:
        prob = model.predict(Xe).astype(np.float64)[:, None]
    ex = shap.TreeExplainer(model)
    sv = np.asarray(ex.shap_values(Xe, check_additivity=True), dtype=np.float64)
    sv = sv[:, None, :] if sv.ndim == 2 else np.transpose(sv, (0, 2, 1))  # (n, F, K) -> (n, K, F)
    base = np.broadcast_to(np.atleast_1d(np.asarray(ex.expected_value, dtype=np.float64)), (n, k)).copy()
    err = np.abs(base + sv.sum(axis=2) - margin).max()
    assert err < 1e-9 * max(1.0, np.abs(margin).max()), f"{name}: shap not additive against _raw_predict ({err})"

    def save(d):
        export_sklearn.save(model, os.path.join(d, "model.json"))
        return "model.json"

    params = {k2: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v))
              for k2, v in model.get_params().items()}
    tf.write_case(name, save, names, Xe, sv, base, margin, prob,
                  {"library": "scikit-learn", "format": "sklearn", "estimator": type(model).__name__,
                   "params": params, "explainer": "shap.TreeExplainer (path-dependent), model_output=raw",
                   "predictions": "_raw_predict (margin); predict_proba or predict",
                   "leaves": "TreePredictor.predict on leaf values replaced by node ids (node id)",
                   "trained_on": "float64", "training_score": score,
                   "boundary_splits": splits, "thresholds_nearest_rounding_misroutes": trapped,
                   "note": note})
    tf_leaves = leaves(model, Xe)
    with open(os.path.join(ROOT, name, "leaves.csv"), "w") as f:
        f.write("row," + ",".join(f"tree{t}" for t in range(tf_leaves.shape[1])) + "\n")
        for i, row in enumerate(tf_leaves):
            f.write(f"{i}," + ",".join(str(int(v)) for v in row) + "\n")
    print(f"  training score {score:.3f}, {trapped} thresholds where nearest float32 misroutes")
    return model


def fuzz_seed(model, path):
    m = export_sklearn.export(model)
    m["trees"] = m["trees"][:1]
    with open(path, "w") as f:
        json.dump(m, f, separators=(",", ":"))


def main():
    bc = datasets.load_breast_cancer()
    cols = [0, 1, 4, 6, 10, 20, 21, 27]
    Xbc = bc.data[:, cols].copy()  # float64, 2-4 decimals: many repeated values
    bc_names = [bc.feature_names[c].replace(" ", "_") for c in cols]
    Xbc[RNG.random(Xbc.shape) < 0.05] = np.nan
    wine = datasets.load_wine()
    Xw = wine.data.copy()
    w_names = [n.replace("/", "_") for n in wine.feature_names]
    dia = datasets.load_diabetes()
    Xd = np.round(dia.data, 3)  # three decimals: repeated values
    Xd[RNG.random(Xd.shape) < 0.05] = np.nan
    d_names = list(dia.feature_names)

    common = dict(early_stopping=False, random_state=0)
    binary = hgb_case("sk_hgb_binary_missing",
                      ensemble.HistGradientBoostingClassifier(max_iter=60, max_leaf_nodes=8, learning_rate=0.1,
                                                              **common),
                      Xbc, bc.target, bc_names, 20, 8, note="breast cancer, 8 float64 columns, 5% NaN")
    hgb_case("sk_hgb_multiclass",
             ensemble.HistGradientBoostingClassifier(max_iter=50, max_leaf_nodes=6, learning_rate=0.1,
                                                     min_samples_leaf=10, **common),
             Xw, wine.target, w_names, 20, 8, note="wine, 3 classes, float64 as shipped")
    hgb_case("sk_hgb_regression_missing",
             ensemble.HistGradientBoostingRegressor(max_iter=80, max_leaf_nodes=8, learning_rate=0.1, **common),
             Xd, dia.target, d_names, 20, 8, note="diabetes rounded to 3 decimals, 5% NaN")
    fuzz_seed(binary, os.path.join(HERE, "..", "fuzz", "seeds", "sklearn", "sk_hgb_binary_1tree.json"))


if __name__ == "__main__":
    main()
