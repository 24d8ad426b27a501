"""shap's modern interface: ``explainer(X)`` returns a ``shap.Explanation`` of the shapes shap
0.51's own explainer returns for the same model, ``embexplain.Explainer`` picks the explainer as
``shap.Explainer`` does, the explainers take shap's arguments in shap's positions, and shap's
plots draw embex's explanations. Every expected value comes from shap run here."""

import inspect
import pickle
import sys

import numpy as np
import pandas as pd
import pytest
import torch

import embexplain
import shap
from conftest import FIXTURES, assert_close_to_reference

CARTPOLE = FIXTURES / "mlp" / "cartpole_ppo"


def _data(seed=0, n=300, f=5):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, f))
    x[:, 0] = rng.integers(0, 4, n)
    y = x[:, 0] * 0.5 + x[:, 1] - x[:, 2] * x[:, 3] + rng.normal(scale=0.2, size=n)
    return x, y, (y > np.median(y)).astype(int), np.digitize(y, np.quantile(y, [0.33, 0.66]))


def _tree_models():
    import lightgbm as lgb
    import xgboost as xgb
    from sklearn import ensemble as E
    from sklearn import tree as T

    x, yr, yb, ym = _data()
    return [
        ("XGBRegressor", xgb.XGBRegressor(n_estimators=20, max_depth=4).fit(x, yr)),
        ("XGBClassifier binary", xgb.XGBClassifier(n_estimators=20, max_depth=3).fit(x, yb)),
        ("XGBClassifier multi", xgb.XGBClassifier(n_estimators=10, max_depth=3).fit(x, ym)),
        ("lgb.Booster", lgb.train({"verbose": -1, "num_leaves": 8}, lgb.Dataset(x, yr), 20)),
        ("LGBMClassifier binary", lgb.LGBMClassifier(n_estimators=20, verbose=-1).fit(x, yb)),
        ("LGBMClassifier multi", lgb.LGBMClassifier(n_estimators=10, verbose=-1).fit(x, ym)),
        ("DecisionTreeRegressor", T.DecisionTreeRegressor(max_depth=5, random_state=0).fit(x, yr)),
        ("RandomForestClassifier", E.RandomForestClassifier(n_estimators=10, max_depth=5, random_state=0).fit(x, yb)),
        ("GradientBoostingRegressor", E.GradientBoostingRegressor(n_estimators=20, max_depth=3, random_state=0).fit(x, yr)),
    ]


TREES = _tree_models()
X, _, _, _ = _data()
NAMES = [f"f{i}" for i in range(X.shape[1])]
DF = pd.DataFrame(X, columns=NAMES)


def _same_explanation(got, want, what, base_values=None):
    """Shapes, dtypes, data, names of shap's Explanation; values and base values to float32."""
    assert type(got) is shap.Explanation, f"{what}: {type(got)}"
    assert got.values.shape == want.values.shape and got.values.dtype == want.values.dtype, (
        f"{what}: values {got.values.shape} {got.values.dtype}, shap {want.values.shape} {want.values.dtype}"
    )
    gb, wb = np.asarray(got.base_values), np.asarray(want.base_values)
    assert gb.shape == wb.shape and gb.dtype == wb.dtype, f"{what}: base_values {gb.shape} {gb.dtype}, shap {wb.shape} {wb.dtype}"
    np.testing.assert_array_equal(np.asarray(got.data), np.asarray(want.data))
    assert got.feature_names == want.feature_names, what
    assert got.output_names == want.output_names, what
    assert_close_to_reference(got.values, want.values, what)
    wb = wb if base_values is None else base_values
    np.testing.assert_allclose(gb.astype(np.float64), wb.astype(np.float64), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("background", [False, True], ids=["path_dependent", "interventional"])
@pytest.mark.parametrize("frame", [False, True], ids=["numpy", "DataFrame"])
@pytest.mark.parametrize("name,model", TREES, ids=[t[0] for t in TREES])
def test_tree_call_is_shaps_explanation(name, model, frame, background):
    bg = (DF if frame else X)[200:250] if background else None
    rows = (DF if frame else X)[:40]
    want = shap.TreeExplainer(model, bg)(rows)
    got = embexplain.TreeExplainer(model, bg)(rows)
    base = None
    if background and name == "XGBClassifier multi":
        # shap 0.51's interventional expected value of an XGBoost 3 multi-class model is off for
        # one class (see test_trees.py): the base value is the library's mean margin over bg
        import xgboost as xgb

        mean = model.get_booster().predict(xgb.DMatrix(np.asarray(bg)), output_margin=True).mean(0)
        base = np.tile(mean, (len(rows), 1))
    _same_explanation(got, want, name, base)


@pytest.mark.parametrize("name,model", TREES, ids=[t[0] for t in TREES])
def test_tree_single_row_is_flat(name, model):
    """A 1-D row (``x[0]``, ``X.iloc[0]``) gives shap's flat values; its Explanation is shap's
    explanation of that row (shap's own call on 1-D input repeats the base value per feature,
    or fails for XGBoost and LightGBM's path-dependent values)."""
    ref = shap.TreeExplainer(model)
    mine = embexplain.TreeExplainer(model)
    want = ref.shap_values(X[:1])[0]
    for row in (X[0], DF.iloc[0]):
        got = mine.shap_values(row)
        assert got.shape == want.shape and got.dtype == want.dtype, name
        assert_close_to_reference(got, want, name)
    want_e = ref(DF[:1])[0]
    got_e = mine(DF.iloc[0])
    assert got_e.values.shape == want_e.values.shape and np.shape(got_e.base_values) == np.shape(want_e.base_values)
    assert got_e.feature_names == want_e.feature_names == NAMES
    np.testing.assert_array_equal(got_e.data, want_e.data)
    assert_close_to_reference(got_e.values, want_e.values, name)
    # interventional: shap's 1-D path, compared directly
    bg = X[200:250]
    want = shap.TreeExplainer(model, bg).shap_values(X[0])
    got = embexplain.TreeExplainer(model, bg).shap_values(X[0])
    assert got.shape == np.shape(want) and got.dtype == np.asarray(want).dtype, name
    assert_close_to_reference(got, want, name + " interventional")


# shap 0.51's interaction values of a multiclass LightGBM model are one (rows, F, F) array whose
# rows sum to no class's SHAP values (tools/interaction_fixtures.py): there the reference is
# LightGBM's own pred_contrib, which every matrix row must sum to.
SHAP_WRONG_INTERACTIONS = {"LGBMClassifier multi"}


@pytest.mark.parametrize("name,model", TREES, ids=[t[0] for t in TREES])
def test_tree_interaction_values_are_shaps(name, model):
    mine = embexplain.TreeExplainer(model)
    got = mine.shap_interaction_values(X[:25])
    # Rows of every matrix sum to the SHAP values (shap_values' own shapes, with the matrix axis).
    phi = mine.shap_values(X[:25], check_additivity=False)
    np.testing.assert_allclose(got.sum(axis=2), phi, rtol=1e-5, atol=1e-5 * max(1.0, float(np.abs(phi).max())))
    np.testing.assert_array_equal(got, np.swapaxes(got, 1, 2))
    if name in SHAP_WRONG_INTERACTIONS:
        contrib = model.booster_.predict(X[:25], pred_contrib=True).reshape(25, -1, X.shape[1] + 1)[:, :, :-1]
        assert_close_to_reference(np.transpose(got.sum(axis=2), (0, 2, 1)), contrib, name + " rows vs LightGBM")
        return
    want = shap.TreeExplainer(model).shap_interaction_values(X[:25])
    assert got.shape == np.shape(want) and got.dtype == np.asarray(want).dtype, (
        f"{name}: {got.shape} {got.dtype}, shap {np.shape(want)} {np.asarray(want).dtype}"
    )
    assert_close_to_reference(got, want, name)
    one = mine.shap_interaction_values(X[3])
    np.testing.assert_array_equal(one, got[3])
    e = mine(X[:5], interactions=True)
    w = shap.TreeExplainer(model)(X[:5], interactions=True)
    assert type(e) is shap.Explanation and e.values.shape == w.values.shape, (e.values.shape, w.values.shape)
    np.testing.assert_allclose(np.asarray(e.base_values, dtype=np.float64), np.asarray(w.base_values, dtype=np.float64), rtol=1e-5, atol=1e-5)
    assert_close_to_reference(e.values, w.values, name + " explanation")


# Binary models with a logistic output, and a classifier forest whose leaves are probabilities:
# shap's probability-space interventional values (LightGBM's own rule differs from shap's at
# thresholds, tools/interventional_reference.py, so it is checked against the exact reference).
PROBABILITY = ["XGBClassifier binary", "RandomForestClassifier"]


@pytest.mark.parametrize("name", PROBABILITY)
def test_tree_probability_output_is_shaps(name):
    model = dict(TREES)[name]
    bg = X[200:240]
    mine = embexplain.TreeExplainer(model, bg, model_output="probability")
    theirs = shap.TreeExplainer(model, bg, model_output="probability")
    got, want = mine.shap_values(X[:30]), theirs.shap_values(X[:30])
    assert got.shape == np.shape(want) and got.dtype == np.asarray(want).dtype, (got.shape, np.shape(want))
    assert_close_to_reference(got, want, name)
    np.testing.assert_allclose(np.asarray(mine.expected_value, dtype=np.float64), np.asarray(theirs.expected_value, dtype=np.float64), rtol=1e-5, atol=1e-6)
    proba = model.predict_proba(X[:30])
    total = np.asarray(mine.expected_value) + (got.sum(axis=1))
    np.testing.assert_allclose(total if total.ndim == 1 else total, proba[:, 1] if total.ndim == 1 else proba, rtol=1e-4, atol=1e-5)


def test_tree_probability_of_lightgbm_is_the_exact_rescaled_value():
    import tree_reference as ref

    model = dict(TREES)["LGBMClassifier binary"]
    bg = X[200:240]
    mine = embexplain.TreeExplainer(model, bg, model_output="probability")
    got = mine.shap_values(X[:30])
    ens = ref.lightgbm(model.booster_)
    margin = lambda a: model.booster_.predict(a, raw_score=True)
    sig = lambda m: 1 / (1 + np.exp(-m))
    mx = margin(X[:30])
    want = np.zeros_like(got)
    for j in range(bg.shape[0]):
        phi = ref.interventional(ens, X[:30], bg[j : j + 1])[:, :, 0]
        mz = margin(bg[j : j + 1])[0]
        scale = np.where(mx == mz, 1.0, (sig(mx) - sig(mz)) / np.where(mx == mz, 1.0, mx - mz))
        want += phi * scale[:, None] / bg.shape[0]
    assert_close_to_reference(got, want, "LightGBM probability")
    np.testing.assert_allclose(mine.expected_value, sig(margin(bg)).mean(), rtol=1e-6)
    with pytest.raises(ValueError, match="one logistic output"):
        embexplain.TreeExplainer(dict(TREES)["LGBMClassifier multi"], bg, model_output="probability")
    with pytest.raises(ValueError, match="neither log-odds nor a probability"):
        embexplain.TreeExplainer(dict(TREES)["DecisionTreeRegressor"], bg, model_output="probability")


def test_tree_log_loss_is_shaps():
    """model_output="log_loss" on a binary XGBoost model: shap's values and its expected_value(y)
    (a function of the labels), base values per row in explainer(X, y) where shap leaves its
    function, and base + sum equal to the loss of XGBoost's own margin."""
    model = dict(TREES)["XGBClassifier binary"]
    _, _, yb, _ = _data()
    bg, x, y = X[200:240], X[:30], yb[:30]
    mine = embexplain.TreeExplainer(model, bg, model_output="log_loss")
    theirs = shap.TreeExplainer(model, bg, model_output="log_loss")
    got, want = mine.shap_values(x, y), theirs.shap_values(x, y)
    assert got.shape == want.shape and got.dtype == want.dtype, (got.shape, want.shape)
    assert_close_to_reference(got, want, "XGBoost log loss")
    # shap's expected_value takes one label; embex's also one per row.
    np.testing.assert_allclose(mine.expected_value(y), [theirs.expected_value(v) for v in y], rtol=1e-5, atol=1e-6)
    for v in (0, 1):
        np.testing.assert_allclose(mine.expected_value(v), theirs.expected_value(v), rtol=1e-5)
    m = model.get_booster().predict(__import__("xgboost").DMatrix(x), output_margin=True).astype(np.float64)
    loss = np.logaddexp(0.0, m) - y * m
    np.testing.assert_allclose(mine.expected_value(y) + got.sum(axis=1), loss, rtol=1e-4, atol=1e-5)
    e = mine(x, y)
    assert type(e) is shap.Explanation and e.values.shape == got.shape
    np.testing.assert_allclose(e.base_values, mine.expected_value(y), rtol=1e-6)
    one = mine.shap_values(x[3], y[3:4])
    np.testing.assert_allclose(one, got[3], rtol=1e-6)
    again = pickle.loads(pickle.dumps(mine))
    np.testing.assert_array_equal(again.shap_values(x, y), got)


def test_tree_log_loss_of_lightgbm_is_the_exact_rescaled_value():
    """LightGBM's own rule differs from shap's at thresholds (see the probability test): the
    reference is the exact interventional value of each reference, rescaled by the loss."""
    import tree_reference as ref

    model = dict(TREES)["LGBMClassifier binary"]
    _, _, yb, _ = _data()
    bg, x, y = X[200:240], X[:30], yb[:30].astype(np.float64)
    got = embexplain.TreeExplainer(model, bg, model_output="log_loss").shap_values(x, y)
    ens = ref.lightgbm(model.booster_)
    margin = lambda a: model.booster_.predict(a, raw_score=True)
    loss = lambda m: np.logaddexp(0.0, m) - y * m
    mx = margin(x)
    want = np.zeros_like(got)
    for j in range(bg.shape[0]):
        phi = ref.interventional(ens, x, bg[j : j + 1])[:, :, 0]
        mz = np.full_like(mx, margin(bg[j : j + 1])[0])
        scale = np.where(mx == mz, 1.0, (loss(mx) - loss(mz)) / np.where(mx == mz, 1.0, mx - mz))
        want += phi * scale[:, None] / bg.shape[0]
    assert_close_to_reference(got, want, "LightGBM log loss")


@pytest.mark.parametrize(
    "make,message",
    [
        (lambda bg: embexplain.TreeExplainer(dict(TREES)["XGBClassifier binary"], model_output="log_loss"), "model_output='log_loss' needs data"),
        (lambda bg: embexplain.TreeExplainer(dict(TREES)["XGBRegressor"], bg, model_output="log_loss"), "one logistic output"),
        (lambda bg: embexplain.TreeExplainer(dict(TREES)["XGBClassifier multi"], bg, model_output="log_loss"), "one logistic output"),
        (lambda bg: embexplain.TreeExplainer(dict(TREES)["XGBClassifier binary"], bg, model_output="log_loss").shap_values(X[:3]), "labels must be provided"),
        (lambda bg: embexplain.TreeExplainer(dict(TREES)["XGBClassifier binary"], bg, model_output="log_loss").shap_values(X[:3], [0, 1]), r"number of labels \(2\)"),
        (lambda bg: embexplain.TreeExplainer(dict(TREES)["XGBClassifier binary"], bg, model_output="log_loss").shap_values(X[:2], [0, 2]), r"label 1 is 2: log loss needs labels in \[0, 1\]"),
    ],
)
def test_tree_log_loss_refusals(make, message):
    with pytest.raises(ValueError, match=message):
        make(X[200:240])


def test_tree_feature_names_as_shap():
    _, model = TREES[0]
    want = shap.TreeExplainer(model, feature_names=NAMES)(X[:5])
    got = embexplain.TreeExplainer(model, feature_names=NAMES)(X[:5])
    assert got.feature_names == want.feature_names == NAMES
    want = shap.TreeExplainer(model, DF[200:250])(X[:5])
    got = embexplain.TreeExplainer(model, DF[200:250])(X[:5])
    assert got.feature_names == want.feature_names == NAMES


def _net(outputs, seed=0):
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.ReLU(), torch.nn.Linear(16, 16), torch.nn.Tanh(), torch.nn.Linear(16, outputs)).eval()


def _net_data(seed=1):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(30, 5, generator=g), torch.randn(12, 5, generator=g)


@pytest.mark.parametrize("outputs", [1, 3])
def test_deep_call_is_shaps_explanation_with_base_values(outputs):
    """shap's DeepExplainer(model, bg)(X) leaves base_values out (so its waterfall fails); ours
    has them: shap's expected value per row, and shap.Explanation's output names for them."""
    net = _net(outputs)
    bg, x = _net_data()
    ref = shap.DeepExplainer(net, bg)
    want = ref(x)
    assert want.base_values is None  # what embex fills in
    filled = shap.Explanation(want.values, base_values=np.tile(ref.expected_value, (len(x), 1)), data=want.data.numpy())
    got = embexplain.DeepExplainer(net, bg)(x)
    _same_explanation(got, filled, f"deep {outputs}")
    # base + sum(phi) is the network's output
    np.testing.assert_allclose(got.base_values + got.values.sum(1), net(x).detach().numpy(), rtol=1e-4, atol=1e-4)
    one = embexplain.DeepExplainer(net, bg)(x[0])
    assert one.values.shape == (5, outputs) and np.shape(one.base_values) == (outputs,)
    np.testing.assert_array_equal(one.values, got.values[0])
    assert embexplain.DeepExplainer(net, bg).shap_values(x[0]).shape == (5, outputs)


@pytest.mark.parametrize("order", ["max", "min", "max_abs"])
def test_ranked_outputs_are_shaps(order):
    net = _net(4, seed=3)
    bg, x = _net_data(4)
    # shap 0.51's own additivity check compares ranked values with unranked outputs: off here
    want, want_idx = shap.DeepExplainer(net, bg).shap_values(x, ranked_outputs=2, output_rank_order=order, check_additivity=False)
    got, idx = embexplain.DeepExplainer(net, bg).shap_values(x, ranked_outputs=2, output_rank_order=order)
    np.testing.assert_array_equal(idx, want_idx.numpy())
    assert got.shape == want.shape and got.dtype == want.dtype
    assert_close_to_reference(got, want, f"ranked {order}")
    # the second positional argument is ranked_outputs, as in shap (it once was n_threads)
    got2, idx2 = embexplain.DeepExplainer(net, bg).shap_values(x, 2, order)
    np.testing.assert_array_equal(idx2, idx)
    np.testing.assert_array_equal(got2, got)


def _positional(f):
    return [p.name for p in inspect.signature(f).parameters.values() if p.kind == p.POSITIONAL_OR_KEYWORD]


@pytest.mark.parametrize(
    "mine,theirs",
    [
        (embexplain.TreeExplainer.__init__, shap.TreeExplainer.__init__),
        (embexplain.TreeExplainer.shap_values, shap.TreeExplainer.shap_values),
        (embexplain.TreeExplainer.__call__, shap.TreeExplainer.__call__),
        (embexplain.DeepExplainer.__init__, shap.DeepExplainer.__init__),
        (embexplain.DeepExplainer.shap_values, shap.DeepExplainer.shap_values),
        (embexplain.DeepExplainer.__call__, shap.DeepExplainer.__call__),
    ],
    ids=["Tree.__init__", "Tree.shap_values", "Tree.__call__", "Deep.__init__", "Deep.shap_values", "Deep.__call__"],
)
def test_positions_are_shaps_and_threads_keyword_only(mine, theirs):
    ours = _positional(mine)
    assert ours == _positional(theirs)[: len(ours)], f"{ours} against shap's {_positional(theirs)}"
    threads = inspect.signature(mine).parameters.get("n_threads")
    assert threads is None or threads.kind == threads.KEYWORD_ONLY


def test_threads_are_keyword_only_everywhere():
    for cls in (embexplain.TreeExplainer, embexplain.DeepExplainer, embexplain.ExactExplainer, embexplain.IntegratedGradients):
        for name in ("__init__", "shap_values", "explain", "__call__", "attribute"):
            f = getattr(cls, name, None)
            if f is None:
                continue
            p = inspect.signature(f).parameters.get("n_threads")
            assert p is not None and p.kind == p.KEYWORD_ONLY, f"{cls.__name__}.{name}"
    _, model = TREES[0]
    e = embexplain.TreeExplainer(model)
    np.testing.assert_array_equal(e.shap_values(X[:20], n_threads=2), e.shap_values(X[:20], n_threads=1))


@pytest.mark.parametrize(
    "call,text",
    [
        (lambda m: embexplain.TreeExplainer(m).shap_values(X[:3], approximate=True), "approximate=True"),
        (lambda m: embexplain.TreeExplainer(m)(X[:3], approximate=True), "approximate=True"),
        (lambda m: embexplain.TreeExplainer(m).shap_values(X[:3], tree_limit=5), "tree_limit=5"),
        (lambda m: embexplain.TreeExplainer(m, model_output="log_loss"), "model_output='log_loss'"),
        (lambda m: embexplain.TreeExplainer(m, model_output="probability"), "model_output='probability' needs data"),
        (lambda m: embexplain.TreeExplainer(m, X[:20]).shap_interaction_values(X[:3]), "interaction values are path-dependent"),
        (lambda m: embexplain.TreeExplainer(m).shap_interaction_values(X[:3], tree_limit=5), "tree_limit=5"),
        (lambda m: embexplain.TreeExplainer(m, feature_names=["a"]), "feature_names: 1 names"),
        (lambda m: embexplain.Explainer(m, algorithm="permutation"), "algorithm='permutation'"),
        (lambda m: embexplain.Explainer(m, algorithm="exact"), "algorithm='exact'"),
        (lambda m: embexplain.Explainer(_net(2), None), "data:"),
        (lambda m: embexplain.DeepExplainer(_net(2), _net_data()[0]).shap_values(_net_data()[1], ranked_outputs=0), "ranked_outputs=0"),
        (lambda m: embexplain.DeepExplainer(_net(2), _net_data()[0]).shap_values(_net_data()[1], 1, "top"), "output_rank_order='top'"),
    ],
)
def test_what_embex_does_not_do_is_refused_in_one_line(call, text):
    _, model = TREES[0]
    with pytest.raises(ValueError) as info:
        call(model)
    msg = str(info.value)
    assert text in msg and "\n" not in msg, msg


@pytest.mark.parametrize(
    "model,text",
    [(lambda x: x, "a callable (test_shap_api.<lambda>)"), (object(), "builtins.object is not a model embex explains"), ({"a": 1}, "builtins.dict")],
    ids=["function", "object", "dict"],
)
def test_explainer_of_an_unknown_model_is_a_type_error(model, text):
    with pytest.raises(TypeError) as info:
        embexplain.Explainer(model, X[:10])
    msg = str(info.value)
    assert text in msg and "\n" not in msg, msg


def test_explainer_picks_as_shap_does():
    name, model = TREES[2]  # XGBClassifier multi
    e = embexplain.Explainer(model)
    assert type(e) is embexplain.TreeExplainer and isinstance(e, embexplain.Explainer)
    assert e.feature_perturbation == "tree_path_dependent"
    ref = shap.Explainer(model)
    assert isinstance(ref, shap.TreeExplainer)
    _same_explanation(e(DF[:30]), ref(DF[:30]), "Explainer(tree)")
    bg = X[200:250]
    _, regressor = TREES[0]
    e = embexplain.Explainer(regressor, bg)
    assert e.feature_perturbation == "interventional"
    _same_explanation(e(X[:30]), shap.Explainer(regressor, bg)(X[:30]), "Explainer(tree, data)")
    assert embexplain.Explainer(model, masker=bg).feature_perturbation == "interventional"
    net = _net(2)
    bgt, x = _net_data()
    d = embexplain.Explainer(net, bgt)
    assert type(d) is embexplain.DeepExplainer
    np.testing.assert_array_equal(d(x).values, embexplain.DeepExplainer(net, bgt).shap_values(x))
    ex = embexplain.Explainer(net, bgt, algorithm="exact")
    assert type(ex) is embexplain.ExactExplainer
    np.testing.assert_array_equal(ex(x).values, embexplain.ExactExplainer(net, bgt).shap_values(x))
    assert type(embexplain.Explainer(str(CARTPOLE / "model.safetensors"), np.zeros((3, 4)))) is embexplain.DeepExplainer
    named = embexplain.Explainer(model, feature_names=NAMES, output_names=["lo", "mid", "hi"])(X[:4])
    assert named.feature_names == NAMES and named.output_names == ["lo", "mid", "hi"]


def test_check_additivity_against_the_models_own_output():
    """A model changed after its explainer was built: shap's check catches it, with shap's
    message; ``check_additivity=False`` returns the values of the model as it was."""
    import xgboost as xgb

    x, yr, _, _ = _data(5)
    model = xgb.XGBRegressor(n_estimators=10, max_depth=3).fit(x, yr)
    e = embexplain.TreeExplainer(model)
    e.shap_values(x[:20])
    model.fit(x, -3 * yr)  # the object now holds other trees
    with pytest.raises(embexplain.ExplainerError, match=r"^Additivity check failed in TreeExplainer! .*check_additivity=False") as info:
        e.shap_values(x[:20])
    assert "\n" not in str(info.value)
    with pytest.raises(embexplain.ExplainerError):
        e(x[:20])
    assert e.shap_values(x[:20], check_additivity=False).shape == (20, x.shape[1])

    net = _net(3)
    bg, xt = _net_data()
    d = embexplain.DeepExplainer(net, bg)
    d.shap_values(xt)
    with torch.no_grad():
        net[0].bias += 1.0
    with pytest.raises(embexplain.ExplainerError, match=r"^Additivity check failed in DeepExplainer!"):
        d.shap_values(xt)
    assert d.shap_values(xt, check_additivity=False).shape == (12, 5, 3)


def test_pickled_explainer_is_called_like_the_original():
    _, model = TREES[4]
    e = embexplain.TreeExplainer(model)
    e2 = pickle.loads(pickle.dumps(e))
    a, b = e(DF[:20]), e2(DF[:20])
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.base_values, b.base_values)


def test_without_shap_an_embex_explanation_slices_as_shaps(monkeypatch):
    name, model = TREES[2]  # three outputs
    want = embexplain.TreeExplainer(model)(DF[:10])
    monkeypatch.setitem(sys.modules, "shap", None)  # `import shap` raises ImportError
    got = embexplain.TreeExplainer(model)(DF[:10])
    assert type(got) is embexplain.Explanation
    for sl in ((), (0,), (slice(None), slice(None), 1), (slice(2, 5),), (3, slice(None), 2), (slice(None), 1)):
        g, w = got[sl] if sl else got, want[sl] if sl else want
        assert g.values.shape == w.values.shape, sl
        np.testing.assert_array_equal(g.values, w.values)
        np.testing.assert_array_equal(np.asarray(g.base_values), np.asarray(w.base_values))
        np.testing.assert_array_equal(np.asarray(g.data), np.asarray(w.data))
        assert g.feature_names == w.feature_names and g.output_names == w.output_names, sl
    one = embexplain.TreeExplainer(model)(DF.iloc[0])
    assert one.values.shape == (X.shape[1], 3) and one[:, 1].values.shape == (X.shape[1],)


def test_without_shap_an_interaction_explanation_slices_as_shaps(monkeypatch):
    name, model = TREES[2]  # three outputs
    want = embexplain.TreeExplainer(model)(DF[:10], interactions=True)
    monkeypatch.setitem(sys.modules, "shap", None)
    got = embexplain.TreeExplainer(model)(DF[:10], interactions=True)
    assert type(got) is embexplain.Explanation and got.values.shape == (10, X.shape[1], X.shape[1], 3)
    for sl in ((0,), (slice(None), 1), (slice(None), slice(None), slice(None), 2), (3, 1, slice(None), 0)):
        g, w = got[sl], want[sl]
        assert g.values.shape == w.values.shape, sl
        np.testing.assert_array_equal(g.values, w.values)
        np.testing.assert_array_equal(np.asarray(g.base_values), np.asarray(w.base_values))
        np.testing.assert_array_equal(np.asarray(g.data), np.asarray(w.data))


@pytest.fixture
def figures():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.close("all")
    yield plt
    plt.close("all")


def _drew(plt, result=None):
    fig = result if result is not None and hasattr(result, "savefig") else plt.gcf()
    assert fig.axes, "no axes were drawn"
    fig.canvas.draw()
    plt.close("all")


def _plots(plt, sv, one):
    shap.plots.beeswarm(sv, show=False)
    _drew(plt)
    shap.plots.bar(sv, show=False)
    _drew(plt)
    shap.plots.waterfall(one, show=False)
    _drew(plt)
    shap.plots.scatter(sv[:, 1], show=False)
    _drew(plt)
    shap.plots.heatmap(sv, show=False)
    _drew(plt)
    _drew(plt, shap.plots.force(one, matplotlib=True, show=False))


def test_plots_draw_a_tree_explanation(figures):
    _, model = TREES[4]  # LGBMClassifier binary
    sv = embexplain.TreeExplainer(model)(DF[:60])
    _plots(figures, sv, sv[0])


def test_plots_draw_a_network_explanation(figures):
    net = _net(2)
    bg, x = _net_data()
    sv = embexplain.DeepExplainer(net, bg)(pd.DataFrame(x.numpy(), columns=NAMES))[:, :, 1]
    _plots(figures, sv, sv[0])
    # shap's own explanation of the network has no base values: its waterfall cannot draw
    with pytest.raises(Exception):
        shap.plots.waterfall(shap.DeepExplainer(net, bg)(x)[0, :, 1], show=False)
