"""Regenerate fixtures/trees/cb_*/ with CatBoost's own TreeSHAP and predictions.

Run: /opt/refvenv/bin/python tools/catboost_fixtures.py [fixtures/trees]

Reference versions (pinned; install catboost with --no-deps so numpy is left alone, it needs
only numpy, pandas, scipy and six to train and explain):
    catboost==1.2.10  numpy==2.4.6  pandas==3.1.2  scipy==1.17.1  six==1.17.0  scikit-learn==1.9.1

Each case folder holds the same files as tools/tree_fixtures.py writes:
    model.json       model.save_model(..., format="json"), re-serialized compactly by json.dump
                     (same keys and numbers: CatBoost's own indentation made the files 4x larger),
                     except cb_regression, kept byte for byte as CatBoost writes it
                     (cb_small: the model of tests/tests/generated/cb_small.rs, `embex convert`)
    data.csv         rows to explain (empty cell = missing)
    expected.csv     row,output,base_value,prediction,<features>: get_feature_importance(
                     type="ShapValues") (its last column is the base value), prediction =
                     predict(prediction_type="RawFormulaVal")
    predictions.csv  row,output,margin,probability ("Probability" for classifiers, the margin
                     for regression)
    meta.json        versions, parameters, what the rows exercise
Data are rounded to float32 before training (CatBoost casts to float32 anyway). The explained
rows include training rows, values equal to split borders read back from the trained model
(CatBoost sends `x > border` right, so `x == border` goes left), the next float32 above a
border, repeated values, and NaN in features with and without NaN in training.
"""

import json
import os
import sys

import catboost
import numpy as np
import pandas
import scipy
import sklearn
from catboost import CatBoostClassifier, CatBoostRegressor, Pool
from sklearn import datasets

ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "fixtures", "trees")
VERSIONS = {"catboost": catboost.__version__, "numpy": np.__version__, "pandas": pandas.__version__,
            "scipy": scipy.__version__, "scikit-learn": sklearn.__version__}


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


def with_nans(X, cols, frac, seed):
    rng = np.random.default_rng(seed)
    X = X.copy()
    for c in cols:
        X[rng.random(len(X)) < frac, c] = np.nan
    return X


def used_borders(model_json):
    """(feature, border) of every split the trees use, in file order, without repeats."""
    seen, out = set(), []
    for t in model_json["oblivious_trees"]:
        for s in t["splits"]:
            key = (s["float_feature_index"], s["border"])
            if key not in seen:
                seen.add(key)
                out.append(key)
    return out


def rows_to_explain(X, model_json, n_train, n_border, n_nan, nan_cols, seed):
    """Training rows, rows with a value set to a border (and one float32 above), and NaN rows."""
    rng = np.random.default_rng(seed)
    rows = [X[i].copy() for i in range(n_train)]
    borders = used_borders(model_json)
    # Borders near the data's minimum (Min mode's -FLT_MAX) are also fine: NaN-free rows at
    # -FLT_MAX do not occur in practice, so keep borders inside the data range.
    borders = [b for b in borders if abs(b[1]) < 1e30]
    picks = rng.choice(len(borders), size=min(n_border, len(borders)), replace=False)
    for k, p in enumerate(picks):
        f, b = borders[p]
        r = X[rng.integers(len(X))].copy()
        b32 = np.float32(b)
        r[f] = float(b32) if k % 2 == 0 else float(np.nextafter(b32, np.float32(np.inf)))
        rows.append(r)
    for k in range(n_nan):
        r = X[rng.integers(len(X))].copy()
        # A feature that had NaN in training, and (every other row) one that had none.
        r[nan_cols[k % len(nan_cols)]] = np.nan
        if k % 2 == 1:
            r[rng.integers(X.shape[1])] = np.nan
        rows.append(r)
    return np.array(rows)


def max_depth(model_json):
    return max(len(t["splits"]) for t in model_json["oblivious_trees"])


def write_case(name, model, names, X, classifier, params, note, verbatim=False):
    d = os.path.join(ROOT, name)
    os.makedirs(d, exist_ok=True)
    path = os.path.join(d, "model.json")
    model.save_model(path, format="json")
    with open(path) as f:
        mj = json.load(f)
    if not verbatim:
        with open(path, "w") as f:
            json.dump(mj, f, separators=(",", ":"))
    pool = Pool(X)
    margin = np.asarray(model.predict(pool, prediction_type="RawFormulaVal"), dtype=np.float64)
    if classifier:
        prob = np.asarray(model.predict(pool, prediction_type="Probability"), dtype=np.float64)
        if margin.ndim == 1:  # binary: Probability gives [P(0), P(1)]
            prob = prob[:, 1:]
    else:
        prob = None
    if margin.ndim == 1:
        margin = margin[:, None]
    if prob is None:
        prob = margin
    sv = np.asarray(model.get_feature_importance(data=pool, type="ShapValues"), dtype=np.float64)
    if sv.ndim == 2:
        sv = sv[:, None, :]
    contribs, base = sv[:, :, :-1], sv[:, :, -1]
    n, k, _ = contribs.shape
    err = np.abs(base + contribs.sum(axis=2) - margin).max()
    assert err < 1e-3 * max(1.0, np.abs(margin).max()), f"{name}: library not additive ({err})"
    write_csv(os.path.join(d, "data.csv"), names, X)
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
    treatments = [ff["nan_value_treatment"] for ff in mj["features_info"]["float_features"]]
    meta = {"library": "catboost", "format": "catboost", "params": params,
            "iterations": len(mj["oblivious_trees"]), "max_depth_reached": max_depth(mj),
            "nan_value_treatment": {t: treatments.count(t) for t in sorted(set(treatments))},
            "explainer": "catboost get_feature_importance(type='ShapValues') (path-dependent TreeSHAP)",
            "model_json": "as saved" if verbatim else "re-serialized compactly (json.dump), same values",
            "note": note, "model": "model.json", "versions": VERSIONS, "rows": int(n), "outputs": int(k)}
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump(meta, f, indent=1)
    print(f"{name}: {n} rows x {k} outputs, depth {max_depth(mj)}, model {os.path.getsize(path) / 1e3:.0f} kB")


def binary_case(name, nan_mode):
    ds = datasets.load_breast_cancer()
    X = f32(ds.data[:, :10])
    names = [f"f{i}_{n.replace(' ', '_')}" for i, n in enumerate(ds.feature_names[:10])]
    nan_cols = [1, 4, 7]
    X = with_nans(X, nan_cols, 0.15, seed=1)
    y = ds.target
    params = dict(iterations=80, depth=6, learning_rate=0.1, loss_function="Logloss", nan_mode=nan_mode,
                  random_seed=0, thread_count=1, verbose=0, allow_writing_files=False)
    m = CatBoostClassifier(**params).fit(X, y)
    acc = (m.predict(X) == y).mean()
    tmp = os.path.join(ROOT, name + ".tmp.json")
    m.save_model(tmp, format="json")
    with open(tmp) as f:
        mj = json.load(f)
    os.remove(tmp)
    Xe = rows_to_explain(X, mj, 20, 10, 6, nan_cols, seed=2)
    write_case(name, m, names, Xe, True, params,
               f"breast cancer, 10 features, NaN in training in {nan_cols}; train accuracy {acc:.3f}")


def multiclass_case():
    ds = datasets.load_wine()
    X = f32(ds.data)
    names = [n.replace("/", "_") for n in ds.feature_names]
    X = with_nans(X, [2], 0.1, seed=3)
    y = ds.target
    params = dict(iterations=60, depth=6, learning_rate=0.15, loss_function="MultiClass",
                  random_seed=0, thread_count=1, verbose=0, allow_writing_files=False)
    m = CatBoostClassifier(**params).fit(X, y)
    acc = (m.predict(X).ravel() == y).mean()
    tmp = os.path.join(ROOT, "cb_multiclass.tmp.json")
    m.save_model(tmp, format="json")
    with open(tmp) as f:
        mj = json.load(f)
    os.remove(tmp)
    Xe = rows_to_explain(X, mj, 16, 10, 4, [2], seed=4)
    write_case("cb_multiclass", m, names, Xe, True, params,
               f"wine, 3 classes, NaN in training in feature 2; train accuracy {acc:.3f}")


def regression_case():
    ds = datasets.load_diabetes()
    X = f32(ds.data[:, :6])
    names = list(ds.feature_names[:6])
    y = ds.target
    params = dict(iterations=50, depth=6, learning_rate=0.1, loss_function="RMSE",
                  random_seed=0, thread_count=1, verbose=0, allow_writing_files=False)
    m = CatBoostRegressor(**params).fit(X, y)
    r2 = m.score(X, y)
    tmp = os.path.join(ROOT, "cb_regression.tmp.json")
    m.save_model(tmp, format="json")
    with open(tmp) as f:
        mj = json.load(f)
    os.remove(tmp)
    # Column 1 (sex) has two values: every row repeats one of them.
    Xe = rows_to_explain(X, mj, 16, 10, 4, [0, 2], seed=5)
    write_case("cb_regression", m, names, Xe, False, params,
               f"diabetes, 6 features (sex: two repeated values), no NaN in training; train R^2 {r2:.3f}",
               verbatim=True)


def small_case():
    """A small model for the converter's snapshot (tests/tests/generated/cb_small.rs)."""
    ds = datasets.load_breast_cancer()
    X = f32(ds.data[:, [0, 1, 7, 20]])
    names = ["mean_radius", "mean_texture", "mean_concave_points", "worst_radius"]
    X = with_nans(X, [1], 0.2, seed=6)
    y = ds.target
    params = dict(iterations=8, depth=3, learning_rate=0.3, loss_function="Logloss", nan_mode="Max",
                  random_seed=0, thread_count=1, verbose=0, allow_writing_files=False)
    m = CatBoostClassifier(**params).fit(X, y)
    acc = (m.predict(X) == y).mean()
    tmp = os.path.join(ROOT, "cb_small.tmp.json")
    m.save_model(tmp, format="json")
    with open(tmp) as f:
        mj = json.load(f)
    os.remove(tmp)
    Xe = rows_to_explain(X, mj, 12, 6, 4, [1], seed=7)
    write_case("cb_small", m, names, Xe, True, params,
               f"breast cancer, 4 features, NaN in training in feature 1 (nan_mode Max); train accuracy {acc:.3f}")


def main():
    binary_case("cb_binary_nan_min", "Min")
    binary_case("cb_binary_nan_max", "Max")
    multiclass_case()
    regression_case()
    small_case()


if __name__ == "__main__":
    main()
