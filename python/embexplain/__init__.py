"""embexplain: explanations of neural policies and tree ensembles by the code that runs on the
microcontroller.

shap's interface (0.51) over embex's Rust core, the same code the firmware runs::

    import embexplain
    sv = embexplain.Explainer(model, data)(X)          # a shap.Explanation: shap.plots.beeswarm(sv)
    e = embexplain.DeepExplainer(model, background)   # path, torch nn.Sequential, SB3 model/policy
    phi = e.shap_values(X)                        # shape/dtype/order of shap's for the same call
    e.expected_value
    t = embexplain.TreeExplainer(model, data=None)     # xgboost/lightgbm/sklearn/catboost or a path
    t.shap_values(X); t.expected_value            # as shap's TreeExplainer, model_output="raw"
    embexplain.ExactExplainer(model, background)
    embexplain.IntegratedGradients(model, baseline=None, steps=50)
    embexplain.read_records(path)                      # -> pyarrow.Table

Every explainer and call takes the keyword ``n_threads=`` (0 or None: every core); the GIL is
released while the core works. Bad input raises ``ValueError`` (``FileNotFoundError`` for a missing file) with
the one-line message the ``embex`` CLI prints.
"""

from ._embex import MAX_EXACT_FEATURES, __version__, cpu_level, cpu_levels
from ._explainers import DeepExplainer, ExactExplainer, Explainer, ExplainerError, IntegratedGradients, TreeExplainer
from ._explanation import Explanation
from ._records import read_records

__all__ = [
    "DeepExplainer",
    "ExactExplainer",
    "Explainer",
    "ExplainerError",
    "Explanation",
    "IntegratedGradients",
    "MAX_EXACT_FEATURES",
    "TreeExplainer",
    "cpu_level",
    "cpu_levels",
    "read_records",
    "__version__",
]
