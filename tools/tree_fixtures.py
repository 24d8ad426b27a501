"""Regenerate fixtures/trees/<case>/ with the reference libraries' own TreeSHAP.

Run: /opt/refvenv/bin/python tools/tree_fixtures.py [fixtures/trees]

Each case folder holds
    model.json | model.txt     the model as the library saves it (sklearn: tools/export_sklearn.py)
    data.csv                   rows to explain (header of feature names, empty cell = missing)
    expected.csv               row,output,base_value,prediction,<features>: the library's
                               pred_contribs / pred_contrib / shap.TreeExplainer values in raw
                               (margin) space; prediction = the library's own margin prediction
    predictions.csv            row,output,margin,probability from the library's predict
    background.csv             (interventional cases only) the reference rows
    meta.json                  library versions, parameters, the kind of explanation
Data are rounded to float32 before training so every tool sees the same numbers embex reads.
"""

import json
import os
import sys

import lightgbm as lgb
import numpy as np
import shap
import sklearn
import xgboost as xgb
from sklearn import datasets, ensemble, tree

sys.path.insert(0, os.path.dirname(__file__))
import export_sklearn  # noqa: E402

ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "fixtures", "trees")
VERSIONS = {"xgboost": xgb.__version__, "lightgbm": lgb.__version__, "scikit-learn": sklearn.__version__,
            "shap": shap.__version__, "numpy": np.__version__}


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


def write_case(name, model_writer, names, X, contribs, base, margin, prob, meta, background=None):
    """contribs: (n, K, F); base: (n, K); margin/prob: (n, K)."""
    d = os.path.join(ROOT, name)
    os.makedirs(d, exist_ok=True)
    model_file = model_writer(d)
    write_csv(os.path.join(d, "data.csv"), names, X)
    if background is not None:
        write_csv(os.path.join(d, "background.csv"), names, background)
    n, k, _ = contribs.shape
    sums = base + contribs.sum(axis=2)
    err = np.abs(sums - margin).max()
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
    meta = dict(meta, model=model_file, versions=VERSIONS, rows=int(n), outputs=int(k))
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump(meta, f, indent=1)
    size = os.path.getsize(os.path.join(d, model_file))
    print(f"{name}: {n} rows x {k} outputs, model {size / 1e3:.0f} kB")


def with_nans(X, frac, seed):
    rng = np.random.default_rng(seed)
    X = X.copy()
    X[rng.random(X.shape) < frac] = np.nan
    return X


# ---------------------------------------------------------------- XGBoost

def xgb_case(name, X, y, names, params, rounds, rows, feature_types=None, background=None, note=""):
    dtrain = xgb.DMatrix(X, label=y, feature_names=names, feature_types=feature_types,
                         enable_categorical=feature_types is not None)
    params = dict(params, nthread=1, seed=0)
    bst = xgb.train(params, dtrain, num_boost_round=rounds)
    Xe = X[:rows]
    de = xgb.DMatrix(Xe, feature_names=names, feature_types=feature_types,
                     enable_categorical=feature_types is not None)
    margin = bst.predict(de, output_margin=True).astype(np.float64)
    prob = bst.predict(de).astype(np.float64)
    if margin.ndim == 1:
        margin, prob = margin[:, None], prob[:, None]
    if params["objective"] == "multi:softmax":
        # predict() gives the class id; the probability is the softmax of the margins.
        e = np.exp(margin - margin.max(axis=1, keepdims=True))
        prob = e / e.sum(axis=1, keepdims=True)
    if background is None:
        c = bst.predict(de, pred_contribs=True).astype(np.float64)
        if c.ndim == 2:
            c = c[:, None, :]
        contribs, base = c[:, :, :-1], c[:, :, -1]
        kind = "xgboost pred_contribs (path-dependent TreeSHAP)"
    else:
        ex = shap.TreeExplainer(bst, data=background, feature_perturbation="interventional", model_output="raw")
        sv = np.asarray(ex.shap_values(Xe), dtype=np.float64)
        if sv.ndim == 2:
            sv = sv[:, None, :]
        contribs = sv
        base = np.broadcast_to(np.atleast_1d(np.asarray(ex.expected_value, dtype=np.float64)), (rows, sv.shape[1])).copy()
        kind = "shap.TreeExplainer interventional, model_output=raw"

    def save(d):
        bst.save_model(os.path.join(d, "model.json"))
        return "model.json"

    depth = max(_xgb_depth(t) for t in bst.get_dump(dump_format="json"))
    write_case(name, save, names, Xe, contribs, base, margin, prob,
               {"library": "xgboost", "format": "xgboost", "params": params, "rounds": rounds, "explainer": kind,
                "max_depth_reached": depth, "note": note}, background)


def _xgb_depth(dump):
    node = json.loads(dump)

    def d(n):
        return 0 if "children" not in n else 1 + max(d(c) for c in n["children"])
    return d(node)


# ---------------------------------------------------------------- LightGBM

def lgb_case(name, X, y, names, params, rounds, rows, categorical=(), note=""):
    params = dict(params, num_threads=1, seed=0, verbose=-1, deterministic=True)
    ds = lgb.Dataset(X, label=y, feature_name=names, categorical_feature=list(categorical) or "auto", free_raw_data=False)
    bst = lgb.train(params, ds, num_boost_round=rounds)
    Xe = X[:rows]
    margin = bst.predict(Xe, raw_score=True).astype(np.float64)
    prob = bst.predict(Xe).astype(np.float64)
    if margin.ndim == 1:
        margin, prob = margin[:, None], prob[:, None]
    k = margin.shape[1]
    f = X.shape[1]
    c = np.asarray(bst.predict(Xe, pred_contrib=True), dtype=np.float64).reshape(rows, k, f + 1)
    if params.get("boosting") == "rf":
        # LightGBM's raw_score and pred_contrib are sums over the iterations; predict() averages
        # them (average_output). embex's margin is the averaged model output, so the library's
        # values are divided by the iteration count, and checked against predict().
        n_iter = bst.num_trees() // k
        c, margin = c / n_iter, margin / n_iter
        assert np.allclose(margin, prob, rtol=1e-12, atol=0), "rf average"

    def save(d):
        bst.save_model(os.path.join(d, "model.txt"))
        return "model.txt"

    write_case(name, save, names, Xe, c[:, :, :-1], c[:, :, -1], margin, prob,
               {"library": "lightgbm", "format": "lightgbm", "params": params, "rounds": rounds,
                "explainer": "lightgbm pred_contrib (path-dependent TreeSHAP)", "note": note})


# ---------------------------------------------------------------- scikit-learn

def sk_case(name, model, X, y, names, rows, note=""):
    model.fit(X, y)
    Xe = X[:rows]
    ex = shap.TreeExplainer(model)
    sv = np.asarray(ex.shap_values(Xe, check_additivity=True), dtype=np.float64)
    if sv.ndim == 2:
        sv = sv[:, None, :]
    else:
        sv = np.transpose(sv, (0, 2, 1))  # (n, F, K) -> (n, K, F)
    k = sv.shape[1]
    base = np.broadcast_to(np.atleast_1d(np.asarray(ex.expected_value, dtype=np.float64)), (rows, k)).copy()
    if hasattr(model, "predict_proba") and not isinstance(model, ensemble.GradientBoostingClassifier):
        margin = model.predict_proba(Xe).astype(np.float64)
        prob = margin
    elif isinstance(model, ensemble.GradientBoostingClassifier):
        m = model.decision_function(Xe).astype(np.float64)
        margin = m[:, None] if m.ndim == 1 else m
        p = model.predict_proba(Xe).astype(np.float64)
        prob = p[:, 1:] if k == 1 else p
    else:
        margin = model.predict(Xe).astype(np.float64)[:, None]
        prob = margin

    def save(d):
        export_sklearn.save(model, os.path.join(d, "model.json"))
        return "model.json"

    write_case(name, save, names, Xe, sv, base, margin, prob,
               {"library": "scikit-learn", "format": "sklearn", "estimator": type(model).__name__,
                "params": {k2: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v))
                           for k2, v in model.get_params().items()},
                "explainer": "shap.TreeExplainer (path-dependent), model_output=raw", "note": note})


def main():
    os.makedirs(ROOT, exist_ok=True)
    bc = datasets.load_breast_cancer()
    bc_names = [f"f{i}_" + n.replace(" ", "_") for i, n in enumerate(bc.feature_names)]
    Xbc = f32(bc.data)
    Xbc_nan = f32(with_nans(bc.data, 0.1, 1))
    iris = datasets.load_iris()
    Xir = f32(iris.data)
    ir_names = ["sepal_length", "sepal_width", "petal_length", "petal_width"]
    wine = datasets.load_wine()
    Xw = f32(wine.data)
    w_names = [n.replace("/", "_") for n in wine.feature_names]
    dia = datasets.load_diabetes()
    Xd = f32(dia.data)
    d_names = list(dia.feature_names)
    # Fetch-free synthetic regression deep enough for depth >= 10.
    Xs, ys = datasets.make_friedman1(n_samples=600, n_features=8, noise=0.5, random_state=0)
    Xs = f32(Xs)
    s_names = [f"x{i}" for i in range(8)]
    # Categorical: column 0 has 8 categories with distinct effects, 3 numeric columns (one unused).
    rng = np.random.default_rng(7)
    cat = rng.integers(0, 8, 500)
    num3 = rng.normal(size=(500, 3))
    Xc = f32(np.column_stack([cat, num3]))
    Xc[rng.random(500) < 0.05, 1] = np.nan
    yc = (np.isin(cat, [1, 3, 6]) * 2.0 + Xc[:, 1].clip(-2, 2) * np.nan_to_num(1.0) + rng.normal(scale=0.3, size=500))
    yc = np.nan_to_num(yc)
    c_names = ["colour", "speed", "load", "unused"]
    Xc[:, 3] = 0.0  # no split can use a constant column

    xgb_case("xgb_binary_missing", Xbc_nan, bc.target, bc_names,
             {"objective": "binary:logistic", "max_depth": 3, "eta": 0.3}, 20, 20)
    xgb_case("xgb_multiclass", Xir, iris.target, ir_names,
             {"objective": "multi:softprob", "num_class": 3, "max_depth": 3, "eta": 0.3}, 10, 15)
    xgb_case("xgb_softmax_wine", Xw, wine.target, w_names,
             {"objective": "multi:softmax", "num_class": 3, "max_depth": 2, "eta": 0.3}, 8, 10)
    yd = (dia.target - dia.target.min()) / (dia.target.max() - dia.target.min())
    xgb_case("xgb_reg_logistic", Xd, yd, d_names,
             {"objective": "reg:logistic", "max_depth": 3, "eta": 0.3}, 15, 15)
    xgb_case("xgb_regression_deep", Xs, ys, s_names,
             {"objective": "reg:squarederror", "max_depth": 11, "eta": 0.3, "min_child_weight": 1}, 4, 20,
             note="depth >= 10")
    xgb_case("xgb_forest", Xd[:90], dia.target[:90], d_names,
             {"objective": "reg:squarederror", "max_depth": 7, "eta": 1.0, "num_parallel_tree": 500,
              "subsample": 0.8, "colsample_bynode": 0.8, "min_child_weight": 0, "lambda": 1e-5}, 1, 8,
             note="500-tree depth-7 random forest (num_parallel_tree), few rows to keep the file small")
    xgb_case("xgb_categorical", Xc, yc, c_names,
             {"objective": "reg:squarederror", "max_depth": 3, "eta": 0.3, "max_cat_to_onehot": 1,
              "tree_method": "hist"}, 15, 20, feature_types=["c", "q", "q", "q"])
    xgb_case("xgb_interventional", Xd, dia.target, d_names,
             {"objective": "reg:squarederror", "max_depth": 4, "eta": 0.3}, 10, 10,
             background=Xd[100:130])

    lgb_case("lgb_binary_missing", Xbc_nan, bc.target, bc_names,
             {"objective": "binary", "num_leaves": 8, "learning_rate": 0.2, "min_data_in_leaf": 5}, 20, 20)
    lgb_case("lgb_multiclass", Xw, wine.target, w_names,
             {"objective": "multiclass", "num_class": 3, "num_leaves": 6, "learning_rate": 0.2,
              "min_data_in_leaf": 5}, 8, 12)
    lgb_case("lgb_categorical", Xc, yc, c_names,
             {"objective": "regression", "num_leaves": 8, "learning_rate": 0.2, "min_data_in_leaf": 5,
              "min_data_per_group": 5, "cat_smooth": 1.0}, 15, 20, categorical=[0])
    Xz = Xd.copy()
    Xz[np.abs(Xz) < 0.01] = 0.0
    lgb_case("lgb_zero_missing", Xz, dia.target, d_names,
             {"objective": "regression", "num_leaves": 8, "learning_rate": 0.2, "min_data_in_leaf": 5,
              "zero_as_missing": True}, 15, 20, note="missing type Zero")
    lgb_case("lgb_rf", Xd, dia.target, d_names,
             {"objective": "regression", "boosting": "rf", "num_leaves": 8, "bagging_fraction": 0.7,
              "bagging_freq": 1, "feature_fraction": 0.8, "min_data_in_leaf": 5}, 20, 15,
             note="random forest (average_output)")

    sk_case("sk_rf_iris", ensemble.RandomForestClassifier(n_estimators=15, max_depth=4, random_state=0),
            Xir, iris.target, ir_names, 15)
    sk_case("sk_gbr_diabetes", ensemble.GradientBoostingRegressor(n_estimators=25, max_depth=3, random_state=0),
            Xd, dia.target, d_names, 15)
    sk_case("sk_gbc_binary", ensemble.GradientBoostingClassifier(n_estimators=20, max_depth=2, random_state=0),
            Xbc, bc.target, bc_names, 15)
    sk_case("sk_extratrees", ensemble.ExtraTreesRegressor(n_estimators=10, max_depth=5, random_state=0),
            Xd, dia.target, d_names, 15)
    sk_case("sk_decision_tree", tree.DecisionTreeRegressor(max_depth=6, random_state=0),
            Xs, ys, s_names, 15)


if __name__ == "__main__":
    main()
