"""Fixtures from older XGBoost releases, so the importer is tested on their JSON layouts.

Run once per release, each with its own venv (numpy + scikit-learn + that xgboost):
    /opt/xgb17/bin/python tools/tree_fixtures_old_xgboost.py [fixtures/trees]   # xgboost 1.7.x
    /opt/xgb21/bin/python tools/tree_fixtures_old_xgboost.py [fixtures/trees]   # xgboost 2.1.x

Writes fixtures/trees/xgb<MAJOR><MINOR>_binary_missing and xgb<MAJOR><MINOR>_multiclass in the
same layout and formats as tools/tree_fixtures.py (model.json from save_model, data.csv,
expected.csv from pred_contribs=True, predictions.csv with margin and probability, meta.json).
Kept self-contained (no lightgbm / shap import) so it runs in a minimal old-release venv.
"""

import json
import os
import sys

import numpy as np
import sklearn
import xgboost as xgb
from sklearn import datasets

ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "fixtures", "trees")
MAJOR, MINOR = (int(p) for p in xgb.__version__.split(".")[:2])
PREFIX = f"xgb{MAJOR}{MINOR}"
VERSIONS = {"xgboost": xgb.__version__, "scikit-learn": sklearn.__version__, "numpy": np.__version__}


def f32(x):
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def num(v):
    v = float(v)
    return "" if np.isnan(v) else repr(v)


def write_csv(path, names, X):
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in X:
            f.write(",".join(num(v) for v in row) + "\n")


def with_nans(X, frac, seed):
    rng = np.random.default_rng(seed)
    X = X.copy()
    X[rng.random(X.shape) < frac] = np.nan
    return X


def _xgb_depth(dump):
    node = json.loads(dump)

    def d(n):
        return 0 if "children" not in n else 1 + max(d(c) for c in n["children"])
    return d(node)


def xgb_case(name, X, y, names, params, rounds, rows, note=""):
    """Same outputs as tools/tree_fixtures.py's xgb_case (path-dependent pred_contribs only).

    rows: a count (the first rows) or an index array of the training rows to explain."""
    dtrain = xgb.DMatrix(X, label=y, feature_names=names)
    params = dict(params, nthread=1, seed=0)
    bst = xgb.train(params, dtrain, num_boost_round=rounds)
    Xe = X[:rows] if np.isscalar(rows) else X[rows]
    de = xgb.DMatrix(Xe, feature_names=names)
    margin = bst.predict(de, output_margin=True).astype(np.float64)
    prob = bst.predict(de).astype(np.float64)
    if margin.ndim == 1:
        margin, prob = margin[:, None], prob[:, None]
    c = bst.predict(de, pred_contribs=True).astype(np.float64)
    if c.ndim == 2:
        c = c[:, None, :]
    contribs, base = c[:, :, :-1], c[:, :, -1]

    d = os.path.join(ROOT, name)
    os.makedirs(d, exist_ok=True)
    bst.save_model(os.path.join(d, "model.json"))
    write_csv(os.path.join(d, "data.csv"), names, Xe)
    n, k, _ = contribs.shape
    err = np.abs(base + contribs.sum(axis=2) - margin).max()
    assert err < 1e-3 * max(1.0, np.abs(margin).max()), f"{name}: library not additive ({err})"
    with open(os.path.join(d, "expected.csv"), "w") as f:
        f.write("row,output,base_value,prediction," + ",".join(names) + "\n")
        for i in range(n):
            for j in range(k):
                f.write(f"{i},{j},{num(base[i, j])},{num(margin[i, j])}," + ",".join(num(v) for v in contribs[i, j]) + "\n")
    with open(os.path.join(d, "predictions.csv"), "w") as f:
        f.write("row,output,margin,probability\n")
        for i in range(n):
            for j in range(k):
                f.write(f"{i},{j},{num(margin[i, j])},{num(prob[i, j])}\n")
    depth = max(_xgb_depth(t) for t in bst.get_dump(dump_format="json"))
    meta = {"library": "xgboost", "format": "xgboost", "params": params, "rounds": rounds,
            "explainer": "xgboost pred_contribs (path-dependent TreeSHAP)", "max_depth_reached": depth,
            "note": note, "model": "model.json", "versions": VERSIONS, "rows": int(n), "outputs": int(k)}
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump(meta, f, indent=1)
    size = os.path.getsize(os.path.join(d, "model.json"))
    print(f"{name}: {n} rows x {k} outputs, model {size / 1e3:.0f} kB")


def main():
    os.makedirs(ROOT, exist_ok=True)
    note = f"older-release layout: written by xgboost {xgb.__version__}"
    bc = datasets.load_breast_cancer()
    bc_names = [f"f{i}_" + n.replace(" ", "_") for i, n in enumerate(bc.feature_names)]
    Xbc_nan = f32(with_nans(bc.data, 0.1, 1))
    iris = datasets.load_iris()
    Xir = f32(iris.data)
    ir_names = ["sepal_length", "sepal_width", "petal_length", "petal_width"]
    xgb_case(f"{PREFIX}_binary_missing", Xbc_nan, bc.target, bc_names,
             {"objective": "binary:logistic", "max_depth": 4, "eta": 0.3}, 20, 20, note)
    # Iris is sorted by class: every 5th row, so all three classes are explained.
    xgb_case(f"{PREFIX}_multiclass", Xir, iris.target, ir_names,
             {"objective": "multi:softprob", "num_class": 3, "max_depth": 3, "eta": 0.3}, 10,
             np.arange(0, 150, 5), note)


if __name__ == "__main__":
    main()
