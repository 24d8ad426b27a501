"""Export scikit-learn trees, forests and (Hist)GradientBoosting as the JSON `embex` reads
(`--format sklearn`): `python tools/export_sklearn.py MODEL.pkl OUT.json`.

The exporter itself is the Python package's (`python/embexplain/_sklearn.py`, whose docstring gives
the schema), so the CLI's files and `embexplain.TreeExplainer(sklearn_model)` are made by one
implementation. It is loaded from that file here, so this script runs without the package
being built or installed.
"""

import importlib.util
import os
import sys

_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python", "embex", "_sklearn.py")
_spec = importlib.util.spec_from_file_location("embex_sklearn_export", _PATH)
_module = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_module)

export = _module.export
save = _module.save

if __name__ == "__main__":
    sys.exit(_module.main(sys.argv[1:]))
