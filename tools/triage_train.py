"""Train the triage demo's models on missions `embex triage simulate` wrote (thesis chapter 4).

Run (from the repository root):
    cargo build -p embex-host-sim
    python tools/triage_train.py target/debug/embex models/triage

The script has embex simulate the training set (150 missions, seed 1) and the test set (60
missions, seed 2) into a temporary directory, so the data are exactly what the simulator writes
(`host-sim/src/sim/triage/features.rs` documents the 16 features of Table A.7 and the 46 columns
with `area_present_in` one-hot).

Models, per label (`next_victim`: binary, 0 critical / 1 regular, seconds after a mission's
last triage left out; `knowledge`: 0 TriageSignal, 1 TriageNoSignal, 2 NoTriageNoSignal):

* `xgboost`: XGBoost, exact tree method, depth 4, eta 0.3, 40 rounds (binary:logistic /
  multi:softprob), `Booster.save_model` JSON.
* `random_forest`: scikit-learn RandomForestClassifier as in section 4.4.1 (gini, max_depth 7,
  max_features "sqrt", 500 trees), exported by tools/export_sklearn.py and written as embex's
  postcard blob (`embex convert --blob`: the JSON of 500 trees is tens of MB).
* `xgboost_no_timer`: the XGBoost model without the `mission_timer` column.
* `xgboost_indicator` (knowledge only): every count column replaced by whether it is non-zero,
  the thesis's indicator knowledge model beside the count one.

Writes <out>/<label>/<model>/model.{json,bin} and <out>/meta.json: library versions,
parameters, the data sets, and per label and model the libraries' own test accuracy overall,
per mission-time bin (0-150 s, 150-300 s, 300-600 s) with the mean confidence (probability of
the predicted class) and the majority baseline, and per true class and bin (the form of Tables
4.1-4.3). Deterministic: fixed seeds, one thread for XGBoost; features are float32 as embex
reads them.

Also writes the TreeSHAP conformance fixture fixtures/triage/: data.csv (every 900th test row
with a next-victim label) and <label>_<model>_contribs.csv in the `embex explain-trees` layout
(row,output,base_value,prediction,<columns>; XGBoost pred_contribs in margin space, shap
TreeExplainer for the forest in probability space).
"""

import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile

import numpy as np
import pandas as pd
import sklearn
import xgboost as xgb
from sklearn.ensemble import RandomForestClassifier

HERE = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location("embex_sklearn_export", os.path.join(HERE, "export_sklearn.py"))
_export = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_export)

ROOMS = [f"{r}{c}" for r in "abcd" for c in range(1, 8)] + ["west", "hall1", "hall2"]
COLUMNS = (
    ["mission_timer", "pos_x", "pos_z"]
    + [f"area_present_in_{a}" for a in ROOMS]
    + ["map_coverage", "green_seen", "yellow_seen", "doors_seen", "yellow_triaged", "green_triaged",
       "doors_opened", "green_saved_per_door", "yellow_saved_per_door", "beep", "beep_beep", "map_type"]
)
COUNTS = ["green_seen", "yellow_seen", "doors_seen", "yellow_triaged", "green_triaged", "doors_opened",
          "beep", "beep_beep"]
LABELS = {"next_victim": 2, "knowledge": 3}
BINS = [(0, 150), (150, 300), (300, 600)]
XGB = {"tree_method": "exact", "max_depth": 4, "eta": 0.3, "min_child_weight": 5, "nthread": 1, "seed": 0}
ROUNDS = 40
FOREST = {"n_estimators": 500, "criterion": "gini", "max_depth": 7, "max_features": "sqrt",
          "random_state": 0, "n_jobs": 2}
TRAIN = {"missions": 150, "seed": 1}
TEST = {"missions": 60, "seed": 2}
FIXTURE = os.path.join(HERE, "..", "fixtures", "triage")
STRIDE = 900


def models_of(label):
    names = ["xgboost", "random_forest", "xgboost_no_timer"]
    return names + (["xgboost_indicator"] if label == "knowledge" else [])


def columns_of(model):
    return [c for c in COLUMNS if c != "mission_timer"] if model == "xgboost_no_timer" else COLUMNS


def inputs(d, model):
    x = d[columns_of(model)].to_numpy(dtype=np.float32)
    if model == "xgboost_indicator":
        for name in COUNTS:
            j = COLUMNS.index(name)
            x[:, j] = (x[:, j] != 0).astype(np.float32)
    return x


def load(path):
    d = pd.read_csv(path)
    return d


def labelled(d, label):
    """The rows that have the label (next_victim is empty after a mission's last triage)."""
    return d[d[label].notna()].reset_index(drop=True)


def tables(d, p, label, k):
    """Accuracy per bin (with confidence and majority) and per true class and bin."""
    pred = p.argmax(axis=1)
    conf = p.max(axis=1)
    y = d[label].to_numpy().astype(int)
    t = d["mission_timer"].to_numpy()
    bins, classes = {}, {}
    for lo, hi in BINS:
        m = (t >= lo) & (t < hi)
        counts = np.bincount(y[m], minlength=k)
        bins[f"{lo}-{hi}s"] = {
            "rows": int(m.sum()),
            "accuracy": float((pred[m] == y[m]).mean()),
            "mean_confidence": float(conf[m].mean()),
            "majority": float(counts.max() / m.sum()),
        }
        for c in range(k):
            mc = m & (y == c)
            classes[f"{c} {lo}-{hi}s"] = {
                "rows": int(mc.sum()),
                "accuracy": float((pred[mc] == c).mean()) if mc.any() else None,
                "mean_confidence": float(conf[mc].mean()) if mc.any() else None,
            }
    return {"test_accuracy": float((pred == y).mean()), "test_bins": bins, "test_classes": classes}


def probabilities(model, x):
    if isinstance(model, xgb.Booster):
        p = model.predict(xgb.DMatrix(x))
        return np.stack([1 - p, p], axis=1) if p.ndim == 1 else p
    return model.predict_proba(x)


def train(name, label, k, dtr):
    x, y = inputs(dtr, name), dtr[label].to_numpy().astype(int)
    if name == "random_forest":
        return RandomForestClassifier(**FOREST).fit(x, y)
    obj = {"objective": "binary:logistic"} if k == 2 else {"objective": "multi:softprob", "num_class": k}
    return xgb.train({**obj, **XGB}, xgb.DMatrix(x, label=y), num_boost_round=ROUNDS)


def save(embex, model, folder):
    os.makedirs(folder, exist_ok=True)
    if isinstance(model, xgb.Booster):
        model.save_model(os.path.join(folder, "model.json"))
        return "model.json"
    with tempfile.TemporaryDirectory() as tmp:
        js = os.path.join(tmp, "model.json")
        _export.save(model, js)
        subprocess.run([embex, "convert", "--model", js, "--format", "sklearn",
                        "--blob", os.path.join(folder, "model.bin")], check=True)
    return "model.bin"


def write_contribs(model, name, label, rows):
    """Reference attributions of `rows` (a DataFrame of test rows) in the explain-trees layout."""
    x = inputs(rows, name)
    cols = columns_of(name)
    if isinstance(model, xgb.Booster):
        dm = xgb.DMatrix(x)
        c = model.predict(dm, pred_contribs=True)
        margin = model.predict(dm, output_margin=True)
        if c.ndim == 2:  # binary: one group
            c, margin = c[:, None, :], margin[:, None]
        phi, base, pred = c[:, :, :-1], c[:, :, -1], margin
    else:
        import shap

        e = shap.TreeExplainer(model)
        sv = np.asarray(e.shap_values(x))  # rows x features x classes (shap >= 0.45)
        phi = np.transpose(sv, (0, 2, 1))
        base = np.broadcast_to(np.asarray(e.expected_value), (x.shape[0], phi.shape[1]))
        pred = model.predict_proba(x)
    path = os.path.join(FIXTURE, f"{label}_{name}_contribs.csv")
    with open(path, "w") as f:
        f.write("row,output,base_value,prediction," + ",".join(cols) + "\n")
        for r in range(phi.shape[0]):
            for g in range(phi.shape[1]):
                vals = ",".join(repr(float(v)) for v in phi[r, g])
                f.write(f"{r},{g},{float(base[r, g])!r},{float(pred[r, g])!r},{vals}\n")


def simulate(embex, spec, tmp, name):
    out = os.path.join(tmp, name)
    subprocess.run([embex, "triage", "simulate", "--missions", str(spec["missions"]),
                    "--seed", str(spec["seed"]), "--out", out], check=True)
    return os.path.join(out, "missions.csv")


def main(embex, out):
    import shap

    with tempfile.TemporaryDirectory() as tmp:
        dtr = load(simulate(embex, TRAIN, tmp, "train"))
        dte = load(simulate(embex, TEST, tmp, "test"))
    meta = {
        "python": platform.python_version(),
        "xgboost": xgb.__version__,
        "scikit-learn": sklearn.__version__,
        "shap": shap.__version__,
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "xgboost_params": XGB,
        "rounds": ROUNDS,
        "random_forest_params": FOREST,
        "columns": COLUMNS,
        "train": dict(TRAIN, rows=len(dtr), command="embex triage simulate"),
        "test": dict(TEST, rows=len(dte), command="embex triage simulate"),
        "labels": {},
    }
    os.makedirs(FIXTURE, exist_ok=True)
    fixture_rows = labelled(dte, "next_victim").iloc[::STRIDE].reset_index(drop=True)
    fixture_rows[COLUMNS].astype(np.float32).to_csv(os.path.join(FIXTURE, "data.csv"), index=False)
    for label, k in LABELS.items():
        tr, te = labelled(dtr, label), labelled(dte, label)
        meta["labels"][label] = {"classes": k, "train_rows": len(tr), "test_rows": len(te), "models": {}}
        for name in models_of(label):
            model = train(name, label, k, tr)
            file = save(embex, model, os.path.join(out, label, name))
            entry = {"file": f"{label}/{name}/{file}", "columns": len(columns_of(name))}
            entry.update(tables(te, probabilities(model, inputs(te, name)), label, k))
            meta["labels"][label]["models"][name] = entry
            for b, v in entry["test_bins"].items():
                print(f"{label} {name} {b}: {100 * v['accuracy']:.1f}% (majority {100 * v['majority']:.1f}%)"
                      f" confidence {v['mean_confidence']:.2f}", flush=True)
            if name in ("xgboost", "random_forest"):
                write_contribs(model, name, label, fixture_rows)
    with open(os.path.join(FIXTURE, "meta.json"), "w") as f:
        json.dump({"xgboost": xgb.__version__, "scikit-learn": sklearn.__version__, "shap": shap.__version__,
                   "numpy": np.__version__, "stride": STRIDE,
                   "source": "test set of models/triage/meta.json (rows with a next_victim label); "
                             "XGBoost pred_contribs (margins), shap.TreeExplainer for the forest (probabilities)"},
                  f, indent=2)
        f.write("\n")
    with open(os.path.join(out, "meta.json"), "w") as f:
        json.dump(meta, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main(*sys.argv[1:3])
