"""What each tree library does with the value classes of issue 29, and how far shap 0.51's
interventional TreeSHAP is from the exact values: the measurements behind docs/exactness.md.

    target/python-venv/bin/python tools/interventional_reference.py

Part 1 trains a one-split model (a stump) per library on a column of -1, 0 and 1 (and NaN
where the library trains with it), twice: once so that it splits between -1 and 0, once
between 0 and 1. It prints the threshold the library wrote and, for every probe value, the
side the library's own predict sends it to (L, R, or the error it raises), found by comparing
its margin with the margins of -1 and 1.

Part 2 runs, for every model of python/tests/test_differential.py, shap.TreeExplainer with
``feature_perturbation="interventional"`` and embexplain.TreeExplainer against the same
background, and compares both with the exact values of python/tests/tree_reference.py
(checked there against the library: base = mean margin over the background, base + sum(phi)
= margin): the expected value's distance from the library's mean margin, and the largest
attribution error relative to the largest exact attribution.
"""

import os
import sys
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "python", "tests"))

Z = float(np.float32(1e-35))


def probes(t):
    t32 = np.float32(t)
    up32 = float(np.nextafter(t32, np.float32(np.inf)))
    down32 = float(np.nextafter(t32, np.float32(-np.inf)))
    out = [("t", t), ("t-1ulp64", np.nextafter(t, -np.inf)), ("t+1ulp64", np.nextafter(t, np.inf)),
           ("f32(t)", float(t32)), ("f32(t)-1ulp32", down32), ("f32(t)+1ulp32", up32)]
    out += [(repr(v), v) for v in (0.0, -0.0, 5e-324, -5e-324, 1e-40, -1e-40, 1e-35, -1e-35, Z, -Z,
                                   np.nextafter(Z, np.inf), np.nextafter(-Z, -np.inf), np.nan, np.inf, -np.inf)]
    return out


def stumps():
    import catboost as cb
    import lightgbm as lgb
    import xgboost as xgb
    from sklearn import ensemble as E
    from sklearn import tree as T

    import tree_reference as ref

    rng = np.random.default_rng(0)
    base = np.repeat([-1.0, 0.0, 1.0], 100)
    xn = np.concatenate([base, np.full(30, np.nan)])
    for cut, y in (("between -1 and 0", (base >= 0).astype(float)), ("between 0 and 1", (base > 0).astype(float))):
        yn = np.concatenate([y, np.full(30, 0.5)]) + rng.normal(scale=1e-3, size=330)
        x1, xnn = base.reshape(-1, 1), xn.reshape(-1, 1)
        models = {
            "LightGBM (Booster.predict, f64 rows)": (
                lgb.train({"verbose": -1, "num_leaves": 2, "min_data_in_leaf": 1, "min_data_in_bin": 1,
                           "num_threads": 1}, lgb.Dataset(xnn, yn), 1),
                lambda m, x: m.predict(x, raw_score=True), lambda m: ref.lightgbm(m)),
            "XGBoost (inplace_predict; DMatrix refuses +-inf)": (
                xgb.train({"max_depth": 1, "nthread": 1}, xgb.DMatrix(xnn, yn), 1),
                lambda m, x: m.inplace_predict(x, predict_type="margin"), lambda m: ref.xgboost(m)),
            "scikit-learn DecisionTreeRegressor (predict)": (
                T.DecisionTreeRegressor(max_depth=1).fit(xnn, yn), lambda m, x: m.predict(x),
                lambda m: ref.sklearn_trees(m)),
            "scikit-learn GradientBoostingRegressor (predict)": (
                E.GradientBoostingRegressor(n_estimators=1, max_depth=1).fit(x1, y), lambda m, x: m.predict(x),
                lambda m: ref.sklearn_trees(m)),
            "HistGradientBoostingRegressor (predict)": (
                E.HistGradientBoostingRegressor(max_iter=1, max_depth=1, min_samples_leaf=1).fit(xnn, yn),
                lambda m, x: m.predict(x), lambda m: ref.hist_gradient_boosting(m)),
            "CatBoostRegressor (predict RawFormulaVal)": (
                cb.CatBoostRegressor(iterations=1, depth=1, verbose=0, thread_count=1,
                                     allow_writing_files=False).fit(xnn, yn),
                lambda m, x: m.predict(x, prediction_type="RawFormulaVal"), lambda m: ref.catboost(m)),
        }
        print(f"\n## split {cut}\n")
        for name, (m, predict, reader) in models.items():
            ts = [t for t in reader(m).thresholds()[0] if np.isfinite(t)]
            left, right = predict(m, np.array([[-1.0]]))[0], predict(m, np.array([[1.0]]))[0]
            for t in ts:
                if not (-1 <= t <= 1):
                    continue
                cells = []
                for label, v in probes(t):
                    try:
                        p = predict(m, np.array([[v]]))[0]
                        side = "L" if p == left else "R" if p == right else f"? {p}"
                    except Exception as e:  # the library refuses the value
                        side = "refused (" + type(e).__name__ + ")"
                    cells.append(f"{label}: {side}")
                print(f"- {name}: threshold {t!r}\n  " + "; ".join(cells))


def _shap_interventional(model, bg, x, shape, out):
    """shap's interventional values and expected value, through ``out`` (run in a child
    process: shap 0.51 aborts the process on some models)."""
    import shap

    e = shap.TreeExplainer(model, bg, feature_perturbation="interventional")
    phi = np.asarray(e.shap_values(x, check_additivity=False), dtype=np.float64)
    if phi.size != np.prod(shape):
        out.put(f"returns shape {phi.shape}, not {shape}")
        return
    out.put((phi.reshape(shape), np.asarray(e.expected_value, dtype=np.float64).reshape(-1)))


def _in_child(*args):
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_shap_interventional, args=(*args, q))
    p.start()
    p.join()
    if p.exitcode != 0:
        return f"the process dies (exit {p.exitcode})"
    return q.get()


def shap_against_exact():
    import embexplain
    import test_differential as td
    import tree_reference as ref

    print("\n## interventional: shap 0.51 and embex against the exact values\n")
    print("Rows and background: 'ordinary' = 40 training rows against 30 training rows; 'issue 29' = the")
    print("interventional rows of test_differential.py (threshold steps, special values, mixed) against its")
    print("background (12 training rows and 12 mixed rows); rows XGBoost's DMatrix refuses (+-inf) left out.")
    print("E: largest |expected value - the library's mean margin over the background|;")
    print("phi: largest |phi - exact| over the largest |exact|.\n")
    print("| model | shap, ordinary: E / phi | shap, issue 29: E / phi | embex, issue 29: E / phi |")
    print("|---|---|---|---|")
    for name in td.NAMES:
        lib, rows = td._case(name)
        pick = td._interventional_rows(rows, 160, seed=2)
        sets = {"ordinary": (lib.x[:40], lib.x[200:230]), "issue 29": (rows.x[pick], td._background(lib, rows))}
        cells = []
        for tag, (x, b) in sets.items():
            x, b = x[lib.contrib_rows(x)], b[lib.contrib_rows(b)]
            want = ref.interventional(lib.ens, x, b)
            mean = lib.margin(b).mean(axis=0)
            scale = float(np.abs(want).max())
            got = _in_child(lib.model, b, x, want.shape)
            if isinstance(got, str):
                cells.append(got)
            else:
                phi, ev = got
                cells.append(f"{np.abs(ev - mean).max():.3g} / {np.abs(phi - want).max() / scale:.3g}")
            if tag == "issue 29":
                e = embexplain.TreeExplainer(lib.model, b, n_threads=1)
                phi, base, _ = (np.asarray(a, dtype=np.float64) for a in e.explain(x))
                cells.append(f"{np.abs(base[0] - mean).max():.3g} / {np.abs(phi - want).max() / scale:.3g}")
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    from threadpoolctl import threadpool_limits

    import catboost
    import lightgbm
    import shap
    import sklearn
    import xgboost

    print(f"LightGBM {lightgbm.__version__}, XGBoost {xgboost.__version__}, scikit-learn {sklearn.__version__}, "
          f"CatBoost {catboost.__version__}, shap {shap.__version__}, numpy {np.__version__}")
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stumps()
        shap_against_exact()
