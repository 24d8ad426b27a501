"""Tree ensembles from what a user has in Python. Each library saves its model the way it
always does (XGBoost's JSON, LightGBM's text, CatBoost's JSON, embex's scikit-learn export),
in memory, and embex-io parses those bytes: the same readers as `embex explain-trees`."""

import os
import tempfile

from . import _embex


def _class_names(obj):
    return [c.__name__ for c in type(obj).__mro__]


def _modules(obj):
    return [c.__module__ or "" for c in type(obj).__mro__]


def _label(model):
    return f"<{type(model).__module__}.{type(model).__name__}>"


def _xgboost(model):
    booster = model.get_booster() if hasattr(model, "get_booster") else model
    raw = booster.save_raw("json")
    return _embex.Trees.parse(_label(model), bytes(raw), "xgboost")


def _lightgbm(model):
    booster = model.booster_ if hasattr(model, "booster_") else model
    text = booster.model_to_string()
    return _embex.Trees.parse(_label(model), text.encode(), "lightgbm")


def _catboost(model):
    # CatBoost writes its JSON to a file only.
    with tempfile.TemporaryDirectory(prefix="embex-catboost-") as d:
        path = os.path.join(d, "model.json")
        model.save_model(path, format="json")
        with open(path, "rb") as f:
            data = f.read()
    return _embex.Trees.parse(_label(model), data, "catboost")


def _sklearn(model):
    import json

    from . import _sklearn as export

    try:
        doc = export.export(model)
    except TypeError as e:
        raise ValueError(f"{_label(model)}: {e}") from None
    return _embex.Trees.parse(_label(model), json.dumps(doc, separators=(",", ":")).encode(), "sklearn")


def to_trees(model, format=None):
    """``(trees, library)``: an ``_embex.Trees`` for ``model`` (a path, or an XGBoost,
    LightGBM, CatBoost or scikit-learn model object) and the library that made it."""
    if isinstance(model, _embex.Trees):
        return model, model.format
    if isinstance(model, (str, os.PathLike)):
        t = _embex.Trees.load(os.fspath(model), format)
        return t, t.format
    mods = _modules(model)
    names = _class_names(model)
    if any(m.startswith("xgboost") for m in mods):
        return _xgboost(model), "xgboost"
    if any(m.startswith("lightgbm") for m in mods):
        return _lightgbm(model), "lightgbm"
    if any(m.startswith("catboost") for m in mods):
        return _catboost(model), "catboost"
    if any(m.startswith("sklearn") for m in mods) and "BaseEstimator" in names:
        return _sklearn(model), "sklearn"
    raise ValueError(
        f"{_label(model)}: not a model embex reads (a path, or an XGBoost, LightGBM, CatBoost "
        "or scikit-learn tree model)"
    )
