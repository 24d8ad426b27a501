"""XGBoost models saved as UBJSON and as JSON: fixtures/trees/xgb_ubj_<case>/.

Run: /opt/refvenv/bin/python tools/ubj_fixtures.py [fixtures/trees]
Needs only the reference venv (xgboost 3.2.0, numpy, scikit-learn for the data sets).

`Booster.save_model("m.ubj")` (XGBoost's default binary format since 2.1) and
`save_model("m.json")` of the same booster; embex must read both to the same model. The data are
float64 as users have them, with repeated values (2-4 decimals, integer counts), NaN, and the
boundary rows of tools/boundary_fixtures.py (inputs at, one step either side of, and at the
float32 neighbours of every split threshold of the first trees). Each case folder holds

    model.ubj, model.json   the same booster in both formats
    data.csv, expected.csv  rows and xgboost pred_contribs (path-dependent TreeSHAP, margins)
    predictions.csv         xgboost predict(output_margin=True) and predict()
    meta.json               library versions, parameters (meta["model"] is model.ubj)
"""

import json
import os
import sys

import numpy as np
import xgboost as xgb
from sklearn import datasets

sys.path.insert(0, os.path.dirname(__file__))
import boundary_fixtures as bf  # noqa: E402
import tree_fixtures as tf  # noqa: E402

ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "fixtures", "trees")
tf.ROOT = ROOT
bf.ROOT = ROOT
RNG = np.random.default_rng(23)


def ubj_case(name, X, y, names, params, rounds, feature_types=None, per_tree_limit=4, note=""):
    cat = feature_types is not None
    dtrain = xgb.DMatrix(X, label=y, feature_names=names, feature_types=feature_types, enable_categorical=cat)
    params = dict(params, nthread=1, seed=0)
    bst = xgb.train(params, dtrain, num_boost_round=rounds)
    trees = bf.xgb_trees(bst)
    train_leaves = bst.predict(dtrain, pred_leaf=True).reshape(len(X), -1)
    bf.RNG = RNG
    Xe = bf.boundary_rows(X, trees, train_leaves, bf.node_reaches, "xgboost",
                          per_tree_limit=per_tree_limit, plain=20)
    de = xgb.DMatrix(Xe, feature_names=names, feature_types=feature_types, enable_categorical=cat)
    margin = bst.predict(de, output_margin=True).astype(np.float64)
    prob = bst.predict(de).astype(np.float64)
    if margin.ndim == 1:
        margin, prob = margin[:, None], prob[:, None]
    c = bst.predict(de, pred_contribs=True).astype(np.float64)
    if c.ndim == 2:
        c = c[:, None, :]

    def save(d):
        ubj, js = os.path.join(d, "model.ubj"), os.path.join(d, "model.json")
        bst.save_model(ubj)
        bst.save_model(js)
        with open(ubj, "rb") as f:
            head = f.read(2)
        assert head[:1] == b"{" and head[1:2] in b"iUIlL", f"{name}: model.ubj is not UBJSON ({head!r})"
        # Both files hold the same booster: reloading either predicts the same margins.
        for p in (ubj, js):
            again = xgb.Booster(model_file=p)
            assert np.array_equal(again.predict(de, output_margin=True), bst.predict(de, output_margin=True)), p
        return "model.ubj"

    tf.write_case(name, save, names, Xe, c[:, :, :-1], c[:, :, -1], margin, prob,
                  {"library": "xgboost", "format": "xgboost (UBJSON; model.json is the same booster)",
                   "params": params, "rounds": rounds,
                   "explainer": "xgboost pred_contribs (path-dependent TreeSHAP)", "trained_on": "float64",
                   "model_json": "model.json", "note": note})
    with open(os.path.join(ROOT, name, "meta.json")) as f:
        meta = json.load(f)
    print(f"{name}: model.json {os.path.getsize(os.path.join(ROOT, name, 'model.json')) / 1e3:.0f} kB, "
          f"meta model {meta['model']}")


def main():
    bc = datasets.load_breast_cancer()
    bc_names = [f"f{i}_" + n.replace(" ", "_") for i, n in enumerate(bc.feature_names)]
    cols = [0, 1, 4, 6, 20, 27]
    Xbc = bc.data[:, cols].copy()
    Xbc[RNG.random(Xbc.shape) < 0.08] = np.nan
    names = [bc_names[c] for c in cols]

    # Four classes from integer counts, a rounded column and a categorical room id.
    n = 500
    room = RNG.integers(0, 5, n).astype(np.float64)
    seen = RNG.poisson(4.0, n).astype(np.float64)
    saved = np.minimum(seen, RNG.poisson(2.0, n)).astype(np.float64)
    minutes = np.round(RNG.uniform(0, 10, n), 1)
    Xcnt = np.column_stack([room, seen, saved, minutes])
    Xcnt[RNG.random(n) < 0.05, 3] = np.nan
    score = np.isin(room, [1, 3]) * 1.0 + 0.4 * saved - 0.2 * seen + 0.15 * minutes + RNG.normal(scale=0.4, size=n)
    ycnt = np.digitize(score, np.quantile(score, [0.25, 0.5, 0.75])).astype(np.float64)
    cnt_names = ["room", "victims_seen", "victims_saved", "minutes"]

    ubj_case("xgb_ubj_binary_missing", Xbc, bc.target, names,
             {"objective": "binary:logistic", "max_depth": 3, "eta": 0.3}, 8,
             note="float64 measurements with 8% NaN, boundary rows of the first 4 splits of each tree")
    ubj_case("xgb_ubj_multiclass", Xcnt, ycnt, cnt_names,
             {"objective": "multi:softprob", "num_class": 4, "max_depth": 3, "eta": 0.3, "tree_method": "hist",
              "max_cat_to_onehot": 1}, 4, feature_types=["c", "q", "q", "q"], per_tree_limit=2,
             note="4 classes; integer counts, a rounded column with NaN, a categorical column")


if __name__ == "__main__":
    main()
