"""TreeExplainer against the reference tools: every tree fixture (values from the libraries'
own TreeSHAP and shap, see tools/tree_fixtures.py and friends) read from its file, and live
models of XGBoost, LightGBM, scikit-learn and CatBoost trained here on data with repeated
values, values at the thresholds and NaN, compared with shap.TreeExplainer run here."""

import json
import pickle
import warnings

import numpy as np
import pytest

import embexplain
import shap
from conftest import FIXTURES, assert_close_to_reference, read_expected, read_table

# boundary_lgb_timestamps holds values no float32 can route as LightGBM's float64 does; it has
# its own test below.
TREE_CASES = sorted(
    p.name for p in (FIXTURES / "trees").iterdir() if (p / "expected.csv").exists() and p.name != "boundary_lgb_timestamps"
)
FORMATS = ("xgboost", "lightgbm", "sklearn", "catboost", "embex")


def _model_file(d):
    for name in ("model.json", "model.txt", "model.ubj"):
        if (d / name).exists():
            return d / name
    raise AssertionError(f"{d}: no model file")


@pytest.mark.parametrize("case", TREE_CASES)
def test_fixture_from_its_file(case):
    d = FIXTURES / "trees" / case
    meta = json.loads((d / "meta.json").read_text())
    _, x = read_table(d / "data.csv")
    bg = read_table(d / "background.csv")[1] if (d / "background.csv").exists() else None
    fmt = meta.get("format") if meta.get("format") in FORMATS else None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no input of these cases is unroutable
        t = embexplain.TreeExplainer(str(_model_file(d)), bg, format=fmt)
        phi, base, pred = t.explain(x)
    want_phi, want_base, want_pred = read_expected(d / "expected.csv")
    assert_close_to_reference(phi, want_phi, f"{case} phi")
    np.testing.assert_allclose(base, want_base, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(pred, want_pred, rtol=1e-5, atol=1e-5 * max(1.0, float(np.abs(want_pred).max())))


def test_unroutable_values_are_reported():
    """Values that differ below float32 resolution between two LightGBM thresholds: a warning
    naming the feature, the line the CLI prints."""
    d = FIXTURES / "trees" / "boundary_lgb_timestamps"
    _, x = read_table(d / "data.csv")
    t = embexplain.TreeExplainer(str(d / "model.txt"))
    with pytest.warns(UserWarning, match="timestamp"):
        t.shap_values(x)
    assert any("timestamp" in w for w in t.warnings)


def _data(seed=0, n=400, f=6):
    """Counts and a rounded column (repeated values), a column with NaN, a continuous one."""
    rng = np.random.default_rng(seed)
    x = np.empty((n, f))
    x[:, 0] = rng.integers(0, 6, n)
    x[:, 1] = np.round(rng.normal(size=n), 1)
    x[:, 2] = rng.normal(size=n)
    x[rng.random(n) < 0.15, 2] = np.nan
    x[:, 3:] = rng.normal(size=(n, f - 3))
    y_reg = x[:, 0] * 0.7 + np.nan_to_num(x[:, 2]) - x[:, 1] + rng.normal(scale=0.3, size=n)
    y_bin = (y_reg > np.median(y_reg)).astype(int)
    y_multi = np.digitize(y_reg, np.quantile(y_reg, [0.33, 0.66]))
    return x, y_reg, y_bin, y_multi


def _rows_to_explain(x, model_thresholds=None):
    # The training rows themselves (every value a training value), plus rows with NaN.
    rows = x[:60].copy()
    rows[::7, 2] = np.nan
    return rows


def _models():
    import catboost as cb
    import lightgbm as lgb
    import xgboost as xgb
    from sklearn import ensemble as E
    from sklearn import tree as T

    x, yr, yb, ym = _data()
    xf = np.nan_to_num(x, nan=0.0)  # for the scikit-learn models that refuse NaN in fit
    out = [
        ("xgb.Booster", xgb.train({"max_depth": 4, "seed": 0}, xgb.DMatrix(x, yr), 30), x),
        ("XGBRegressor", xgb.XGBRegressor(n_estimators=30, max_depth=5).fit(x, yr), x),
        ("XGBClassifier binary", xgb.XGBClassifier(n_estimators=30, max_depth=4).fit(x, yb), x),
        ("XGBClassifier multi", xgb.XGBClassifier(n_estimators=20, max_depth=4).fit(x, ym), x),
        ("lgb.Booster", lgb.train({"verbose": -1, "num_leaves": 15}, lgb.Dataset(x, yr), 30), x),
        ("LGBMClassifier binary", lgb.LGBMClassifier(n_estimators=30, verbose=-1).fit(x, yb), x),
        ("LGBMClassifier multi", lgb.LGBMClassifier(n_estimators=20, verbose=-1).fit(x, ym), x),
        ("DecisionTreeRegressor", T.DecisionTreeRegressor(max_depth=6, random_state=0).fit(x, yr), x),
        ("RandomForestClassifier", E.RandomForestClassifier(n_estimators=30, max_depth=6, random_state=0).fit(x, yb), x),
        ("ExtraTreesRegressor", E.ExtraTreesRegressor(n_estimators=20, max_depth=6, random_state=0).fit(xf, yr), xf),
        ("GradientBoostingClassifier", E.GradientBoostingClassifier(n_estimators=30, random_state=0).fit(xf, yb), xf),
        ("HistGradientBoostingRegressor", E.HistGradientBoostingRegressor(max_iter=30, random_state=0).fit(x, yr), x),
        ("HistGradientBoostingClassifier multi", E.HistGradientBoostingClassifier(max_iter=20, random_state=0).fit(x, ym), x),
        ("CatBoostRegressor", cb.CatBoostRegressor(iterations=40, depth=4, verbose=0, random_seed=0, allow_writing_files=False).fit(x, yr), x),
        ("CatBoostClassifier binary", cb.CatBoostClassifier(iterations=40, depth=4, verbose=0, random_seed=0, allow_writing_files=False).fit(x, yb), x),
        ("CatBoostClassifier multi", cb.CatBoostClassifier(iterations=30, depth=4, verbose=0, random_seed=0, allow_writing_files=False).fit(x, ym), x),
    ]
    return out


MODELS = _models()


def _expected_type(ev):
    if isinstance(ev, list):
        return ("list", len(ev), type(ev[0]))
    return (type(ev), np.shape(ev), getattr(ev, "dtype", None))


@pytest.mark.parametrize("name,model,x", MODELS, ids=[m[0] for m in MODELS])
def test_path_dependent_equals_shap_live(name, model, x):
    rows = _rows_to_explain(x)
    if "GradientBoostingClassifier" == name or "ExtraTrees" in name:
        rows = np.nan_to_num(rows, nan=0.0)
    ref = shap.TreeExplainer(model)
    want = ref.shap_values(rows)
    mine = embexplain.TreeExplainer(model)
    got = mine.shap_values(rows)
    assert type(got) is np.ndarray and got.shape == np.shape(want) and got.dtype == np.asarray(want).dtype, (
        f"{name}: embex {got.shape} {got.dtype}, shap {np.shape(want)} {np.asarray(want).dtype}"
    )
    assert_close_to_reference(got, want, name)
    if "CatBoost" not in name:  # shap's expected value for CatBoost is CatBoost's own scale
        assert _expected_type(mine.expected_value) == _expected_type(ref.expected_value), name
        np.testing.assert_allclose(np.asarray(mine.expected_value, dtype=np.float64), np.asarray(ref.expected_value, dtype=np.float64), rtol=1e-5, atol=1e-5)


def _raw(model, x):
    """The library's own raw output (margins; probabilities for forests)."""
    import xgboost as xgb

    if hasattr(model, "get_booster"):
        return model.get_booster().predict(xgb.DMatrix(x), output_margin=True)
    if hasattr(model, "booster_"):
        return model.predict(x, raw_score=True)
    if hasattr(model, "predict_proba") and hasattr(model, "estimators_"):
        return model.predict_proba(x)
    return model.predict(x)


def _exact_interventional(model, rows, bg):
    """Interventional Shapley values by their definition, from the library's predictions:
    v(S) = mean over the background of f(x_S, b_rest), every coalition S."""
    import itertools
    import math

    n = rows.shape[1]
    out = None
    for r in range(rows.shape[0]):
        v = {}
        for s in itertools.product((0, 1), repeat=n):
            m = np.array(s, dtype=bool)
            z = bg.copy()
            z[:, m] = rows[r, m]
            v[s] = np.asarray(_raw(model, z), dtype=np.float64).reshape(len(bg), -1).mean(0)
        if out is None:
            out = np.zeros((rows.shape[0], n, v[s].shape[0]))
        for i in range(n):
            for s, val in v.items():
                if s[i]:
                    continue
                k = sum(s)
                t = list(s)
                t[i] = 1
                out[r, i] += math.factorial(k) * math.factorial(n - k - 1) / math.factorial(n) * (v[tuple(t)] - val)
    return out if out.shape[2] > 1 else out[:, :, 0]


LIVE_INTERVENTIONAL = [m for m in MODELS if m[0] in ("XGBRegressor", "LGBMClassifier binary", "LGBMClassifier multi")]
EXACT_INTERVENTIONAL = [
    m for m in MODELS if m[0] in ("XGBClassifier multi", "RandomForestClassifier", "HistGradientBoostingRegressor")
]


@pytest.mark.parametrize("name,model,x", LIVE_INTERVENTIONAL, ids=[m[0] for m in LIVE_INTERVENTIONAL])
def test_interventional_equals_shap_live(name, model, x):
    bg = x[200:260]
    rows = _rows_to_explain(x)[:30]
    ref = shap.TreeExplainer(model, bg, feature_perturbation="interventional")
    want = ref.shap_values(rows)
    mine = embexplain.TreeExplainer(model, bg)
    assert mine.feature_perturbation == "interventional"
    got = mine.shap_values(rows)
    assert got.shape == np.shape(want) and got.dtype == np.asarray(want).dtype, name
    assert_close_to_reference(got, want, name + " interventional")
    assert _expected_type(mine.expected_value) == _expected_type(ref.expected_value), name
    np.testing.assert_allclose(np.asarray(mine.expected_value, dtype=np.float64), np.asarray(ref.expected_value, dtype=np.float64), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("name,model,x", EXACT_INTERVENTIONAL, ids=[m[0] for m in EXACT_INTERVENTIONAL])
def test_interventional_equals_the_definition(name, model, x):
    """Where shap 0.51 is off (XGBoost 3 multi-class expected value; scikit-learn forests and
    HistGradientBoosting trained with missing values: up to 0.8% of the largest value), the
    reference is the definition, evaluated with the library's own predictions."""
    x = x[~np.isnan(x).any(axis=1)]
    bg, rows = x[200:230], x[:6]
    want = _exact_interventional(model, rows, bg)
    e = embexplain.TreeExplainer(model, bg)
    assert_close_to_reference(e.shap_values(rows), want, name + " interventional (definition)")
    mean = np.asarray(_raw(model, bg), dtype=np.float64).reshape(len(bg), -1).mean(0)
    np.testing.assert_allclose(np.asarray(e.expected_value, dtype=np.float64).reshape(-1), mean, rtol=1e-5, atol=1e-6)


def test_interventional_expected_value_with_nan_is_the_library_mean():
    import xgboost as xgb

    name, model, x = next(m for m in MODELS if m[0] == "XGBClassifier multi")
    bg = x[200:260]
    assert np.isnan(bg).any()
    want = model.get_booster().predict(xgb.DMatrix(bg), output_margin=True).mean(0)
    e = embexplain.TreeExplainer(model, bg)
    np.testing.assert_allclose(e.expected_value, want, rtol=1e-5, atol=1e-6)
    phi, base, pred = e.explain(x[:40])
    np.testing.assert_allclose(pred, model.get_booster().predict(xgb.DMatrix(x[:40]), output_margin=True), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(base[:, :, None].squeeze(-1) + phi.sum(1), pred, rtol=1e-5, atol=1e-4)


def test_object_and_saved_file_agree(tmp_path):
    import lightgbm as lgb

    x, yr, _, _ = _data(1)
    m = lgb.LGBMRegressor(n_estimators=25, verbose=-1).fit(x, yr)
    m.booster_.save_model(str(tmp_path / "m.txt"))
    a = embexplain.TreeExplainer(m).shap_values(x[:50])
    b = embexplain.TreeExplainer(str(tmp_path / "m.txt")).shap_values(x[:50])
    np.testing.assert_array_equal(a, b)


def test_pandas_input_and_threads():
    import pandas as pd
    import xgboost as xgb

    x, yr, _, _ = _data(2, n=2000)
    m = xgb.XGBRegressor(n_estimators=40, max_depth=6).fit(x, yr)
    df = pd.DataFrame(x, columns=[f"c{i}" for i in range(x.shape[1])])
    one = embexplain.TreeExplainer(m, n_threads=1).shap_values(df)
    two = embexplain.TreeExplainer(m, n_threads=2).shap_values(x)
    np.testing.assert_array_equal(one, two)


def test_tree_explainer_pickles_as_the_blob():
    import xgboost as xgb

    x, yr, _, _ = _data(3)
    m = xgb.XGBRegressor(n_estimators=20, max_depth=4).fit(x, yr)
    for data in (None, x[:20]):
        e = embexplain.TreeExplainer(m, data)
        e2 = pickle.loads(pickle.dumps(e))
        assert e2.model is None and e2.library == "xgboost"
        np.testing.assert_array_equal(e.shap_values(x[:40]), e2.shap_values(x[:40]))
        assert e2.expected_value == e.expected_value if data is None else np.all(e2.expected_value == e.expected_value)
