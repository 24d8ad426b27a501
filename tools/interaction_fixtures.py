"""Reference TreeSHAP interaction values for the committed tree fixtures.

Run: target/python-venv/bin/python tools/interaction_fixtures.py [fixtures/trees]

For each case below it writes fixtures/trees/<case>/interactions.csv, the long table
`embex explain-trees --interactions` writes (`row,output,feature,<features>`: one line per row,
output and feature, that feature's row of the interaction matrix), and interactions.json (the
explainer and the versions that made it). The models are the committed files:

- XGBoost: `Booster.predict(pred_interactions=True)`, checked against
  `shap.TreeExplainer(booster).shap_interaction_values` (they agree to f32 rounding);
- LightGBM (which has no interaction output of its own): `shap.TreeExplainer` on the
  `lightgbm.Booster` read from model.txt;
- scikit-learn: the estimator is trained again exactly as tools/tree_fixtures.py trains it
  (checked: its predictions equal the committed predictions.csv), then `shap.TreeExplainer`.

Every matrix is checked against the library's own numbers: its rows sum to the committed
SHAP values (expected.csv) and the whole matrix plus the base value to the library's margin.
"""

import json
import os
import sys
import warnings

import lightgbm as lgb
import numpy as np
import shap
import sklearn
import xgboost as xgb
from sklearn import datasets, ensemble, tree

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "..", "fixtures", "trees")
VERSIONS = {"xgboost": xgb.__version__, "lightgbm": lgb.__version__, "scikit-learn": sklearn.__version__,
            "shap": shap.__version__, "numpy": np.__version__}

XGB = ["xgb_binary_missing", "xgb_multiclass", "xgb_regression_deep", "xgb_categorical", "xgb_forest"]
# Not lgb_multiclass: for a multiclass LightGBM booster shap 0.51 returns one (n, F, F) array
# whose rows sum to no class's SHAP values (off by up to 1.75), so it is no reference there;
# XGBoost's own multiclass output (xgb_multiclass) covers several outputs.
LGB = ["lgb_binary_missing", "lgb_categorical"]


def f32(x):
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def sklearn_models():
    """The estimators and data of tools/tree_fixtures.py's sklearn cases, trained the same way."""
    iris = datasets.load_iris()
    bc = datasets.load_breast_cancer()
    Xs, ys = datasets.make_friedman1(n_samples=600, n_features=8, noise=0.5, random_state=0)
    return {
        "sk_rf_iris": (ensemble.RandomForestClassifier(n_estimators=15, max_depth=4, random_state=0),
                       f32(iris.data), iris.target),
        "sk_gbc_binary": (ensemble.GradientBoostingClassifier(n_estimators=20, max_depth=2, random_state=0),
                          f32(bc.data), bc.target),
        "sk_decision_tree": (tree.DecisionTreeRegressor(max_depth=6, random_state=0), f32(Xs), ys),
    }


def read_csv(path):
    with open(path) as f:
        names = f.readline().strip().split(",")
        rows = [[float(v) if v != "" else np.nan for v in line.strip().split(",")] for line in f if line.strip()]
    return names, np.array(rows, dtype=np.float64)


def as_nkff(v, n, f):
    """shap's interaction output (a list per class, or (n, F, F[, K])) as (n, K, F, F)."""
    if isinstance(v, list):
        return np.stack([np.asarray(c) for c in v], axis=1)
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 3:
        return v[:, None]
    return np.transpose(v, (0, 3, 1, 2))


def check_and_write(case, names, inter, how):
    d = os.path.join(ROOT, case)
    _, exp = read_csv(os.path.join(d, "expected.csv"))
    n, k, f, _ = inter.shape
    phi = exp[:, 4:].reshape(n, k, f)
    base, margin = exp[:, 2].reshape(n, k), exp[:, 3].reshape(n, k)
    scale = max(1.0, np.abs(phi).max())
    rows_err = np.abs(inter.sum(axis=3) - phi).max() / scale
    total_err = np.abs(base + inter.sum(axis=(2, 3)) - margin).max() / max(1.0, np.abs(margin).max())
    sym = np.abs(inter - np.swapaxes(inter, 2, 3)).max() / scale
    assert rows_err < 1e-4 and total_err < 1e-4 and sym < 1e-5, (case, rows_err, total_err, sym)
    with open(os.path.join(d, "interactions.csv"), "w") as out:
        out.write("row,output,feature," + ",".join(names) + "\n")
        for i in range(n):
            for j in range(k):
                for a in range(f):
                    out.write(f"{i},{j},{names[a]}," + ",".join(repr(float(v)) for v in inter[i, j, a]) + "\n")
    with open(os.path.join(d, "interactions.json"), "w") as out:
        json.dump({"explainer": how, "versions": VERSIONS, "rows": int(n), "outputs": int(k),
                   "rows_sum_to_shap_values": float(rows_err), "symmetry": float(sym)}, out, indent=1)
    print(f"{case}: {n} rows x {k} outputs x {f}^2, rows sum to SHAP within {rows_err:.1e} "
          f"(relative), {how}")


def xgb_case(case):
    d = os.path.join(ROOT, case)
    names, X = read_csv(os.path.join(d, "data.csv"))
    meta = json.load(open(os.path.join(d, "meta.json")))
    bst = xgb.Booster()
    bst.load_model(os.path.join(d, "model.json"))
    types = bst.feature_types
    dm = xgb.DMatrix(X, feature_names=bst.feature_names, feature_types=types,
                     enable_categorical=types is not None and "c" in types)
    v = bst.predict(dm, pred_interactions=True).astype(np.float64)
    if v.ndim == 3:
        v = v[:, None]
    inter = v[:, :, :-1, :-1]
    how = "xgboost Booster.predict(pred_interactions=True)"
    if not (types is not None and "c" in types):
        # shap reads the same booster; it should agree where it supports the model.
        s = as_nkff(shap.TreeExplainer(bst).shap_interaction_values(X), len(X), len(names))
        err = np.abs(s - inter).max() / max(1.0, np.abs(inter).max())
        assert err < 1e-4, (case, "shap and xgboost disagree", err)
        how += f"; shap.TreeExplainer.shap_interaction_values agrees within {err:.1e} (relative)"
    check_and_write(case, names, inter, how)
    assert meta["library"] == "xgboost"


def lgb_case(case):
    d = os.path.join(ROOT, case)
    names, X = read_csv(os.path.join(d, "data.csv"))
    bst = lgb.Booster(model_file=os.path.join(d, "model.txt"))
    inter = as_nkff(shap.TreeExplainer(bst).shap_interaction_values(X), len(X), len(names))
    check_and_write(case, names, inter, "shap.TreeExplainer(lightgbm.Booster).shap_interaction_values")


def sk_case(case, model, X, y):
    d = os.path.join(ROOT, case)
    names, Xe = read_csv(os.path.join(d, "data.csv"))
    model.fit(X, y)
    assert np.array_equal(Xe, X[: len(Xe)]), case
    _, pred = read_csv(os.path.join(d, "predictions.csv"))
    if isinstance(model, ensemble.GradientBoostingClassifier):
        mine = model.decision_function(Xe)
    elif hasattr(model, "predict_proba"):
        mine = model.predict_proba(Xe)
    else:
        mine = model.predict(Xe)
    assert np.allclose(np.ravel(mine), pred[:, 2], rtol=1e-6, atol=1e-9), (case, "retrained model differs")
    inter = as_nkff(shap.TreeExplainer(model).shap_interaction_values(Xe), len(Xe), len(names))
    check_and_write(case, names, inter, f"shap.TreeExplainer({type(model).__name__}).shap_interaction_values")


def main():
    warnings.filterwarnings("ignore")
    for case in XGB:
        xgb_case(case)
    for case in LGB:
        lgb_case(case)
    for case, (model, X, y) in sklearn_models().items():
        sk_case(case, model, X, y)


if __name__ == "__main__":
    main()
