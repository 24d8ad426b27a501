"""Differential tests (issue 29): embex's tree models against the libraries themselves, on
rows built from each model's own thresholds.

Each case trains a small model here (LightGBM, XGBoost, scikit-learn trees, forests and
GradientBoosting, HistGradientBoosting, CatBoost; regression, binary and multi-class) on data
with repeated values, zeros, NaN and integer columns. The rows to explain take, per feature,
every split threshold the model's own dump holds, one f64 and one f32 step on each side of
it, and the special values below, put into ordinary rows one at a time and mixed. On every
row:

- embex's prediction equals the library's margin, within a bound on float32 rounding that
  is below the smallest change any single flipped branch would make on that row (asserted),
  so a branch taken differently fails the test;
- embex's path-dependent TreeSHAP equals the library's own (LightGBM ``pred_contrib``,
  XGBoost ``pred_contribs``, CatBoost ``ShapValues``; shap.TreeExplainer for scikit-learn);
- embex's interventional TreeSHAP equals the exact values computed here from the model's
  dump with the library's split rule (``tree_reference.interventional``), themselves checked
  against the library: base value = mean of its margins over the background, base + sum(phi)
  = its margin of the row. shap's interventional values are not the reference (shap 0.51 is
  off for some of these models; docs/exactness.md has the numbers).

The reference routing (``tree_reference``) is checked against the libraries' own leaf
indices (LightGBM and XGBoost ``pred_leaf``, scikit-learn ``apply``, CatBoost
``calc_leaf_indexes``) and margins on every row. Values a library refuses are left out for
it (scikit-learn refuses +-inf, GradientBoosting NaN; XGBoost's DMatrix refuses +-inf, which
its ``inplace_predict`` accepts: such rows are checked for predictions and interventional
values only).
"""

import copy
import functools
import math
import warnings

import numpy as np
import pytest

import embexplain
import tree_reference as ref

Z = ref.LGB_ZERO  # 1.0000000180025095e-35
SPECIAL = [0.0, -0.0, 1e-35, -1e-35, Z, -Z, 5e-324, -5e-324, 1e-40, -1e-40, np.nan, np.inf, -np.inf]
SPECIAL += [v for a in (1e-35, -1e-35, Z, -Z) for v in (np.nextafter(a, -np.inf), np.nextafter(a, np.inf))]
U32 = 2.0**-24  # float32 unit roundoff
ATTRIBUTION_TOL = 1e-5  # of max(1, the largest reference attribution)


def _data(seed=0, n=400):
    """Integer counts, one-decimal values (repeated), a column with NaN, a mostly-zero column
    of both signs, small integers around 0, and values over eight orders of magnitude."""
    rng = np.random.default_rng(seed)
    x = np.empty((n, 6))
    x[:, 0] = rng.integers(0, 6, n)
    x[:, 1] = np.round(rng.normal(size=n), 1)
    x[:, 2] = rng.normal(size=n)
    x[rng.random(n) < 0.15, 2] = np.nan
    x[:, 3] = np.where(rng.random(n) < 0.6, 0.0, rng.normal(size=n))
    x[:, 4] = rng.integers(-3, 4, n)
    x[:, 5] = rng.normal(size=n) * 10.0 ** rng.uniform(-4, 4, n)
    y = 0.7 * x[:, 0] - x[:, 1] + np.nan_to_num(x[:, 2]) + x[:, 3] + 0.3 * x[:, 4] + np.sign(x[:, 5])
    y += rng.normal(scale=0.3, size=n)
    return x, y, (y > np.median(y)).astype(int), np.digitize(y, np.quantile(y, [0.33, 0.66]))


# --- the libraries, each behind the same small interface ------------------------------------


class Library:
    """A trained model, its reference ensemble, and the library's own functions."""

    rejects = ()  # value classes ("nan", "inf") the library's predict refuses
    contribs_reject_inf = False  # its contributions / leaf indices refuse +-inf

    def __init__(self, model, x):
        self.model, self.x = model, x
        self.ens = self.reference()

    def contrib_rows(self, x):
        return ~np.isinf(x).any(axis=1) if self.contribs_reject_inf else np.ones(len(x), dtype=bool)


class LightGBM(Library):
    def reference(self):
        return ref.lightgbm(self.model)

    def margin(self, x):
        return self.model.predict(x, raw_score=True).reshape(len(x), -1)

    def leaf_ids(self, x):
        return self.model.predict(x, pred_leaf=True).reshape(len(x), -1)

    def contribs(self, x):
        c = self.model.predict(x, pred_contrib=True).reshape(len(x), self.ens.groups, -1)
        return c[:, :, :-1].transpose(0, 2, 1), c[:, :, -1]


class XGBoost(Library):
    contribs_reject_inf = True

    def reference(self):
        return ref.xgboost(self.model)

    def margin(self, x):
        # DMatrix refuses +-inf; inplace_predict takes them (and agrees elsewhere: asserted).
        return self.model.inplace_predict(x, predict_type="margin").reshape(len(x), -1).astype(np.float64)

    def leaf_ids(self, x):
        import xgboost as xgb

        return self.model.predict(xgb.DMatrix(x), pred_leaf=True).reshape(len(x), -1)

    def contribs(self, x):
        import xgboost as xgb

        c = self.model.predict(xgb.DMatrix(x), pred_contribs=True).reshape(len(x), self.ens.groups, -1)
        return c[:, :, :-1].transpose(0, 2, 1).astype(np.float64), c[:, :, -1].astype(np.float64)

    def dmatrix_margin(self, x):
        import xgboost as xgb

        return self.model.predict(xgb.DMatrix(x), output_margin=True).reshape(len(x), -1)


class CatBoost(Library):
    def reference(self):
        return ref.catboost(self.model)

    def margin(self, x):
        return np.asarray(self.model.predict(x, prediction_type="RawFormulaVal")).reshape(len(x), -1)

    def leaf_ids(self, x):
        import catboost as cb

        return np.asarray(self.model.calc_leaf_indexes(cb.Pool(x))).reshape(len(x), -1)

    def contribs(self, x):
        import catboost as cb

        c = np.asarray(self.model.get_feature_importance(cb.Pool(x), type="ShapValues"))
        c = c.reshape(len(x), self.ens.groups, -1)
        return c[:, :, :-1].transpose(0, 2, 1), c[:, :, -1]


class Sklearn(Library):
    """Trees, forests, GradientBoosting: the input is cast to float32; +-inf refused."""

    rejects = ("inf",)

    def reference(self):
        return ref.sklearn_trees(self.model)

    def margin(self, x):
        m = self.model
        if hasattr(m, "decision_function"):  # GradientBoostingClassifier: the margin
            return m.decision_function(x).reshape(len(x), -1)
        if hasattr(m, "predict_proba"):  # classifier trees and forests: shap's raw space
            return m.predict_proba(x)
        return m.predict(x).reshape(len(x), -1)

    def leaf_ids(self, x):
        return self.model.apply(x).reshape(len(x), -1)

    def contribs(self, x):
        import shap

        e = shap.TreeExplainer(self.model)
        phi = np.asarray(e.shap_values(x)).reshape(len(x), self.ens.features, -1)
        base = np.broadcast_to(np.asarray(e.expected_value, dtype=np.float64).reshape(-1), (len(x), phi.shape[2]))
        return phi, base


class GradientBoosting(Sklearn):
    rejects = ("inf", "nan")


class HistGradientBoosting(Sklearn):
    """f64 input, +-inf and NaN accepted; scikit-learn offers no leaf indices."""

    rejects = ()

    def reference(self):
        return ref.hist_gradient_boosting(self.model)

    def margin(self, x):
        m = self.model
        if hasattr(m, "decision_function"):
            return m.decision_function(x).reshape(len(x), -1)
        return m.predict(x).reshape(len(x), -1)

    leaf_ids = None


def _models():
    """name -> (Library class, fit function)."""
    import catboost as cb
    import lightgbm as lgb
    import xgboost as xgb
    from sklearn import ensemble as E
    from sklearn import tree as T

    x, yr, yb, ym = _data()
    xf = np.nan_to_num(x, nan=0.0)
    # A target that depends on whether feature 2 is missing: splits of the missing values from
    # all others (HistGradientBoosting writes t = +inf there, and +inf goes left of it).
    ymiss = yr + 3.0 * np.isnan(x[:, 2])
    lp = {"verbose": -1, "num_leaves": 15, "min_data_in_leaf": 5, "num_threads": 1, "seed": 0}
    xp = {"max_depth": 4, "nthread": 1, "seed": 0}
    cp = {"depth": 4, "verbose": 0, "random_seed": 0, "thread_count": 1, "allow_writing_files": False}
    return {
        "lgb regression": (LightGBM, lambda: (lgb.train(lp, lgb.Dataset(x, yr), 30), x)),
        "lgb regression zero_as_missing": (
            LightGBM, lambda: (lgb.train({**lp, "zero_as_missing": True}, lgb.Dataset(x, yr), 20), x)),
        "lgb binary": (LightGBM, lambda: (lgb.train({**lp, "objective": "binary"}, lgb.Dataset(x, yb), 30), x)),
        "lgb multiclass": (LightGBM, lambda: (
            lgb.train({**lp, "objective": "multiclass", "num_class": 3}, lgb.Dataset(x, ym), 15), x)),
        "xgb regression": (XGBoost, lambda: (xgb.train(xp, xgb.DMatrix(x, yr), 30), x)),
        "xgb binary": (XGBoost, lambda: (
            xgb.train({**xp, "objective": "binary:logistic"}, xgb.DMatrix(x, yb), 30), x)),
        "xgb multiclass": (XGBoost, lambda: (
            xgb.train({**xp, "objective": "multi:softprob", "num_class": 3}, xgb.DMatrix(x, ym), 15), x)),
        "DecisionTreeRegressor": (Sklearn, lambda: (T.DecisionTreeRegressor(max_depth=7, random_state=0).fit(x, yr), x)),
        "DecisionTreeClassifier": (Sklearn, lambda: (
            T.DecisionTreeClassifier(max_depth=6, random_state=0).fit(x, yb), x)),
        "RandomForestRegressor": (Sklearn, lambda: (
            E.RandomForestRegressor(n_estimators=15, max_depth=6, random_state=0, n_jobs=1).fit(x, yr), x)),
        "RandomForestClassifier": (Sklearn, lambda: (
            E.RandomForestClassifier(n_estimators=15, max_depth=6, random_state=0, n_jobs=1).fit(x, ym), x)),
        "GradientBoostingRegressor": (GradientBoosting, lambda: (
            E.GradientBoostingRegressor(n_estimators=30, max_depth=3, random_state=0).fit(xf, yr), xf)),
        "GradientBoostingClassifier": (GradientBoosting, lambda: (
            E.GradientBoostingClassifier(n_estimators=30, max_depth=3, random_state=0).fit(xf, yb), xf)),
        "HistGradientBoostingRegressor": (HistGradientBoosting, lambda: (
            E.HistGradientBoostingRegressor(max_iter=30, random_state=0).fit(x, yr), x)),
        "HistGradientBoostingRegressor missing splits": (HistGradientBoosting, lambda: (
            E.HistGradientBoostingRegressor(max_iter=20, random_state=0).fit(x, ymiss), x)),
        "lgb regression missing splits": (LightGBM, lambda: (lgb.train(lp, lgb.Dataset(x, ymiss), 20), x)),
        "HistGradientBoostingClassifier binary": (HistGradientBoosting, lambda: (
            E.HistGradientBoostingClassifier(max_iter=20, random_state=0).fit(x, yb), x)),
        "HistGradientBoostingClassifier multiclass": (HistGradientBoosting, lambda: (
            E.HistGradientBoostingClassifier(max_iter=10, random_state=0).fit(x, ym), x)),
        "CatBoostRegressor": (CatBoost, lambda: (cb.CatBoostRegressor(iterations=30, **cp).fit(x, yr), x)),
        "CatBoostClassifier binary": (CatBoost, lambda: (cb.CatBoostClassifier(iterations=30, **cp).fit(x, yb), x)),
        "CatBoostClassifier multiclass": (CatBoost, lambda: (
            cb.CatBoostClassifier(iterations=15, loss_function="MultiClass", **cp).fit(x, ym), x)),
    }


MODELS = _models()


# --- the rows ------------------------------------------------------------------------------


def _steps(t):
    """The threshold, one f64 step on each side, its nearest float32 and one float32 step on
    each side of that."""
    with np.errstate(over="ignore"):  # CatBoost's border -FLT_MAX has -inf one f32 step below
        t32 = np.float32(t)
        out = [t, np.nextafter(t, -np.inf), np.nextafter(t, np.inf)]
        if np.isfinite(t32):
            out += [float(t32), float(np.nextafter(t32, np.float32(-np.inf))), float(np.nextafter(t32, np.float32(np.inf)))]
    return out


def _refused(lib, v):
    return ("nan" in lib.rejects and np.isnan(v)) or ("inf" in lib.rejects and np.isinf(v))


def _describe(v, t=None):
    return f"{float(v)!r}" if t is None else f"{float(v)!r} (threshold {float(t)!r})"


class Rows:
    """Rows to explain, each with a label naming the values put into it."""

    def __init__(self, lib, seed, mixed=300):
        rng = np.random.default_rng(seed)
        f = lib.ens.features
        pools = []
        for feat, ts in enumerate(lib.ens.thresholds()):
            pool = [(v, _describe(v, t)) for t in ts if np.isfinite(t) for v in _steps(t)]
            pool += [(v, _describe(v)) for v in SPECIAL]
            pools.append([(v, d) for v, d in pool if not _refused(lib, v)])
        ordinary = lib.x[~np.isnan(lib.x).any(axis=1)] if "nan" in lib.rejects else lib.x
        rows, labels = [], []
        for feat, pool in enumerate(pools):
            for v, d in pool:
                r = ordinary[rng.integers(len(ordinary))].copy()
                r[feat] = v
                rows.append(r)
                labels.append(f"x{feat}={d}")
        for _ in range(mixed):
            r = ordinary[rng.integers(len(ordinary))].copy()
            what = []
            for feat in np.flatnonzero(rng.random(f) < 0.5):
                v, d = pools[feat][rng.integers(len(pools[feat]))]
                r[feat] = v
                what.append(f"x{feat}={d}")
            rows.append(r)
            labels.append("mixed " + ", ".join(what))
        for r in ordinary[:40]:
            rows.append(r.copy())
            labels.append("training row")
        self.x = np.array(rows)
        self.labels = labels


@functools.lru_cache(maxsize=None)
def _case(name):
    kind, fit = MODELS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, x = fit()
    lib = kind(model, x)
    return lib, Rows(lib, seed=1)


def _explainer(lib, data=None):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every value here has an f32 that routes as the library
        return embexplain.TreeExplainer(lib.model, data, n_threads=1)


def _explain(e, x):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return [np.asarray(a, dtype=np.float64) for a in e.explain(x)]


def _first_bad(bad, labels, got, want, what):
    rows = np.flatnonzero(bad.reshape(len(bad), -1).any(axis=1))
    lines = [f"{len(rows)} of {len(bad)} rows: {what} differ; first ones:"]
    for r in rows[:6]:
        g, w = got[r].reshape(-1), want[r].reshape(-1)
        lines.append(f"  row {r} [{labels[r]}] embex {g[:6]} library {w[:6]}")
    return "\n".join(lines)


def _pred_tol(lib, x):
    """Per row and group, a bound on the float32 rounding between embex's margin and the
    library's: embex rounds each leaf, the base and the tree scale to f32 and the f64 sum once;
    XGBoost also adds its f32 leaves in f32, one rounding per tree."""
    ens = lib.ens
    nodes, _ = ens.leaves(x)
    mag = np.zeros((len(x), ens.groups))
    count = np.zeros(ens.groups)
    for i, t in enumerate(ens.trees):
        mag[:, t.group] += np.abs(t.value[nodes[:, i]])
        count[t.group] += 1
    base = np.abs(lib.margin(x) - ens.leaf_sum(x))  # the base margin, as the library adds it
    roundings = count + 4 if ens.library == "xgboost" else 4
    return roundings * U32 * (base + mag) + 1e-12  # (the libraries' own f64 noise on exact zeros)


# --- the tests -----------------------------------------------------------------------------

NAMES = list(MODELS)


@pytest.fixture(autouse=True, scope="module")
def _one_core():
    """One thread for the OpenMP pools (HistGradientBoosting's fit and predict)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        yield


@pytest.mark.parametrize("name", NAMES)
def test_reference_routes_as_the_library(name):
    """The reference's split rule reaches the library's own leaves and margins on every row."""
    lib, rows = _case(name)
    x = rows.x
    if lib.leaf_ids is not None:
        ok = lib.contrib_rows(x)
        got = lib.ens.leaves(x[ok])[1]
        want = lib.leaf_ids(x[ok])[:, [t.source for t in lib.ens.trees]]
        bad = got != want
        labels = [rows.labels[i] for i in np.flatnonzero(ok)]
        assert not bad.any(), _first_bad(bad, labels, got, want, "reference leaves and library leaves")
    margin = lib.margin(x)
    offset = margin - lib.ens.leaf_sum(x)  # the library's base margin, the same on every row
    tol = _pred_tol(lib, x)
    if lib.ens.base is not None:
        assert np.all(np.abs(offset - lib.ens.base) <= tol), name
    assert np.all(np.abs(offset - offset[0]) <= 2 * tol), name
    if isinstance(lib, XGBoost):
        ok = lib.contrib_rows(x)
        np.testing.assert_array_equal(lib.dmatrix_margin(x[ok]), margin[ok])


@pytest.mark.parametrize("name", NAMES)
def test_predictions_equal_the_library(name):
    lib, rows = _case(name)
    x = rows.x
    want = lib.margin(x)
    tol = _pred_tol(lib, x)
    gap = lib.ens.flip_gaps(x)
    # The tolerance is below the change any one flipped branch would make on the row.
    assert np.all(tol < gap), f"{name}: rounding bound {tol.max():.3g} not below the flip gap {gap.min():.3g}"
    _, _, pred = _explain(_explainer(lib), x)
    bad = np.abs(pred - want) > tol
    assert not bad.any(), _first_bad(bad, rows.labels, pred, want, f"{name}: margins")


@pytest.mark.parametrize("name", NAMES)
def test_path_dependent_equals_the_library(name):
    lib, rows = _case(name)
    ok = lib.contrib_rows(rows.x)
    x, labels = rows.x[ok], [rows.labels[i] for i in np.flatnonzero(ok)]
    want_phi, want_base = lib.contribs(x)
    phi, base, _ = _explain(_explainer(lib), x)
    tol = ATTRIBUTION_TOL * max(1.0, float(np.abs(want_phi).max()))
    bad = np.abs(phi - want_phi) > tol
    assert not bad.any(), _first_bad(bad, labels, phi, want_phi, f"{name}: path-dependent attributions")
    np.testing.assert_allclose(base, want_base, rtol=1e-6, atol=1e-6 * max(1.0, float(np.abs(want_base).max())))


def _interventional_rows(rows, n, seed):
    """Every row with a special value in one feature, and a sample of the others."""
    rng = np.random.default_rng(seed)
    special = [i for i, l in enumerate(rows.labels) if "threshold" not in l and not l.startswith(("mixed", "training"))]
    rest = np.setdiff1d(np.arange(len(rows.x)), special)
    pick = np.concatenate([special, rng.choice(rest, n - len(special), replace=False)])
    return np.sort(pick)


def _background(lib, rows):
    """12 training rows and 12 mixed rows (threshold steps and special values)."""
    mixed = [i for i, lab in enumerate(rows.labels) if lab.startswith("mixed")]
    return np.concatenate([lib.x[~np.isnan(lib.x).any(axis=1)][200:212], rows.x[mixed[-12:]]])


def _by_definition(lib, x, bg):
    """Interventional Shapley values from the library's own margins: ``v(S)`` = mean over
    ``bg`` of the margin of ``(x_S, bg_rest)``, every coalition ``S``; and a bound on their
    float32 noise (XGBoost's margins are float32)."""
    n, g = x.shape[1], lib.ens.groups
    masks = np.array([[m >> i & 1 for i in range(n)] for m in range(1 << n)], dtype=bool)
    weight = {k: math.factorial(k) * math.factorial(n - k - 1) / math.factorial(n) for k in range(n)}
    out, noise = np.zeros((len(x), n, g)), 0.0
    for r in range(len(x)):
        hybrid = np.where(masks[:, None, :], x[r], bg[None, :, :]).reshape(-1, n)
        v = lib.margin(hybrid).reshape(len(masks), len(bg), g).mean(axis=1)
        noise = max(noise, float(_pred_tol(lib, hybrid).max()))
        for i in range(n):
            without = np.flatnonzero(~masks[:, i])
            with_i = without + (1 << i)
            k = masks[without].sum(axis=1)
            out[r, i] = (np.array([weight[j] for j in k])[:, None] * (v[with_i] - v[without])).sum(axis=0)
    return out, 2 * noise


@pytest.mark.parametrize("name", NAMES)
def test_interventional_equals_the_exact_values(name):
    lib, rows = _case(name)
    pick = _interventional_rows(rows, 160, seed=2)
    x, labels = rows.x[pick], [rows.labels[i] for i in pick]
    bg = _background(lib, rows)
    want = ref.interventional(lib.ens, x, bg)
    # The exact values against the library: base = its mean margin over the background, and
    # base + sum(phi) = its margin of the row; on a few rows (NaN, -inf, the zero band, a
    # threshold step, a mixed row), every value against the definition evaluated with the
    # library's margins.
    base = lib.margin(bg).mean(axis=0)
    margin = lib.margin(x)
    tol = _pred_tol(lib, x) + _pred_tol(lib, bg).max(axis=0)
    assert np.all(np.abs(base + want.sum(axis=1) - margin) <= tol), f"{name}: the exact values do not add up"
    few = [next((i for i, lab in enumerate(labels) if key(lab)), None) for key in (
        lambda lab: lab.endswith("=nan"), lambda lab: lab.endswith("=-inf"), lambda lab: lab.endswith(f"={-Z!r}"),
        lambda lab: "threshold" in lab and not lab.startswith("mixed"), lambda lab: lab.startswith("mixed"))]
    few = [i for i in few if i is not None]  # (no NaN or inf where the library refuses them)
    defined, noise = _by_definition(lib, x[few], bg[::2])
    exact = ref.interventional(lib.ens, x[few], bg[::2])
    assert np.abs(exact - defined).max() <= noise, f"{name}: the exact values differ from the definition"
    e = _explainer(lib, bg)
    phi, got_base, pred = _explain(e, x)
    scale = max(1.0, float(np.abs(want).max()))
    bad = np.abs(phi - want) > ATTRIBUTION_TOL * scale
    assert not bad.any(), _first_bad(bad, labels, phi, want, f"{name}: interventional attributions")
    np.testing.assert_allclose(got_base, np.broadcast_to(base, got_base.shape), rtol=0,
                               atol=ATTRIBUTION_TOL * max(1.0, float(np.abs(base).max())))
    bad = np.abs(pred - margin) > _pred_tol(lib, x)
    assert not bad.any(), _first_bad(bad, labels, pred, margin, f"{name}: margins (interventional)")


def _mutant(lib, what):
    """The reference with its split rule changed in one respect (``what``)."""
    ens = lib.ens
    if what == "no zero band":  # LightGBM without its dense-row filter
        return ref.lightgbm(lib.model, zero_band=False)
    f32 = lambda c: c.astype(np.float32).astype(np.float64)  # noqa: E731
    at = {  # the input equals the threshold, as the library compares them
        "lightgbm": lambda c, th: c == th, "hgb": lambda c, th: c == th,
        "sklearn": lambda c, th: f32(c) == th,
        "xgboost": lambda c, th: f32(c) == f32(th), "catboost": lambda c, th: f32(c) == f32(th),
    }[ens.library]
    # Under the f64 comparison the library does not make, x == t goes right for XGBoost (x < t)
    # and left for the others.
    tie = np.inf if ens.library == "xgboost" else -np.inf

    def rule(t, col, n):
        if what == "the other way at the threshold":
            return t.rule(col, n) ^ at(col, t.threshold[n])
        if what == "NaN the other way":
            return t.rule(col, n) ^ np.isnan(col)
        if what == "the input rounded to float32":
            return t.rule(f32(col), n)
        if what == "the input compared in float64":  # moved off the f32 grid to its f64 side
            th = t.threshold[n]
            with np.errstate(invalid="ignore"):
                return t.rule(np.where(col < th, -np.inf, np.where(col > th, np.inf, np.where(col == th, tie, col))), n)
        raise ValueError(what)

    trees = []
    for t in ens.trees:
        m = copy.copy(t)
        m.rule = functools.partial(rule, t)
        trees.append(m)
    return ref.Ensemble(ens.library, trees, ens.groups, ens.features, ens.base)


def _lgb_missing_types(booster):
    kinds = {0: "None", 1: "Zero", 2: "NaN"}
    lines = [ln for ln in booster.model_to_string().splitlines() if ln.startswith("decision_type=")]
    return {kinds[(int(d) >> 2) & 3] for ln in lines for d in ln.split("=", 1)[1].split()}


def _mutations(lib):
    out = ["the other way at the threshold"]
    if lib.ens.library in ("lightgbm", "hgb"):
        out.append("the input rounded to float32")
    else:
        out.append("the input compared in float64")
    if lib.ens.library == "lightgbm" and _lgb_missing_types(lib.model) != {"Zero"}:
        out.append("no zero band")  # (at a split of missing type Zero the band is missing anyway)
    if "nan" not in lib.rejects:
        out.append("NaN the other way")
    return out


@pytest.mark.parametrize("name", NAMES)
def test_rows_tell_the_rules_apart(name):
    """Every rule that differs from the library's in one respect (the comparison at the
    threshold, the precision compared in, LightGBM's zero band, NaN's side) reaches other
    leaves than the library on some of the rows: the rows exercise each part of the rule."""
    lib, rows = _case(name)
    x = rows.x
    margin = lib.margin(x)
    offset = margin - lib.ens.leaf_sum(x)
    tol = _pred_tol(lib, x)
    for what in _mutations(lib):
        m = _mutant(lib, what)
        ids = m.leaves(x)[1]
        differs = np.abs(m.leaf_sum(x) + offset - margin) > tol
        if lib.leaf_ids is not None:
            ok = lib.contrib_rows(x)
            want = lib.leaf_ids(x[ok])[:, [t.source for t in m.trees]]
            n_leaves = int((ids[ok] != want).any(axis=1).sum())
        else:
            n_leaves = int(differs.any(axis=1).sum())
        assert n_leaves > 0, f"{name}: no row tells the library's rule from one where {what}"


def _saved_files(lib, d):
    """The files the library itself writes for the model (embex's export for scikit-learn)."""
    m = lib.model
    if isinstance(lib, XGBoost):
        m.save_model(str(d / "m.ubj"))
        m.save_model(str(d / "m.json"))
        return [d / "m.ubj", d / "m.json"]
    if isinstance(lib, LightGBM):
        m.save_model(str(d / "m.txt"))
        return [d / "m.txt"]
    if isinstance(lib, CatBoost):
        m.save_model(str(d / "m.json"), format="json")
        return [d / "m.json"]
    from embexplain import _sklearn

    _sklearn.save(m, str(d / "m.json"))
    return [d / "m.json"]


@pytest.mark.parametrize("name", NAMES)
def test_saved_files_give_the_same_values(name, tmp_path):
    """The model read from the files its library writes (XGBoost UBJSON and JSON, LightGBM
    text, CatBoost JSON) explains every row bit for bit as the model object does."""
    lib, rows = _case(name)
    x = rows.x[::4]
    want = _explain(_explainer(lib), x)
    for path in _saved_files(lib, tmp_path):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            e = embexplain.TreeExplainer(str(path), n_threads=1)
        for got, w, what in zip(_explain(e, x), want, ("phi", "base", "prediction")):
            np.testing.assert_array_equal(got, w, err_msg=f"{name}: {path.name} {what}")


def test_missing_splits_have_infinite_thresholds():
    """The case above means what it says: HistGradientBoosting wrote +inf thresholds."""
    lib, _ = _case("HistGradientBoostingRegressor missing splits")
    nodes = [p[0].nodes for p in lib.model._predictors]
    n_inf = sum(int(np.isinf(n["num_threshold"][n["is_leaf"] == 0]).sum()) for n in nodes)
    assert n_inf > 0
