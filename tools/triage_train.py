"""Train the triage demo's two XGBoost models on missions `embex triage simulate` wrote.

Run (from the repository root):
    cargo build -p embex-host-sim
    /opt/refvenv/bin/python tools/triage_train.py target/debug/embex models/triage

The script has embex simulate the training set (150 missions, seed 1) and the test set (60
missions, seed 2) into a temporary directory, so the data are exactly what the simulator writes.

Writes <out>/next_triage/model.json, <out>/knowledge/model.json (Booster.save_model) and
<out>/meta.json: library versions, parameters, the data sets, and for each label the training
and test accuracy overall and per mission-time bin (0-150 s, 150-300 s, 300-600 s), the mean
confidence (probability of the predicted class) per bin and the majority baseline per bin
(share of the test bin's most frequent class). Deterministic: exact tree method, one thread,
fixed seed; features are float32 as embex reads them.

Also writes the TreeSHAP conformance fixture fixtures/triage/: data.csv (every 900th test row)
and <label>_contribs.csv with XGBoost's pred_contribs in the `embex explain-trees` layout
(row,output,base_value,prediction,<features>; margin space).
"""

import json
import os
import platform
import subprocess
import sys
import tempfile

import numpy as np
import pandas as pd
import xgboost as xgb

FEATURES = [
    "mission_timer", "pos_x", "pos_z", "area", "map_coverage", "green_seen", "yellow_seen",
    "doors_seen", "yellow_triaged", "green_triaged", "doors_opened", "saved_per_door", "beep",
    "beep_beep", "map_type",
]
LABELS = {"next_triage": 3, "knowledge": 3}
BINS = [(0, 150), (150, 300), (300, 600)]
PARAMS = {
    "objective": "multi:softprob",
    "num_class": 3,
    "tree_method": "exact",
    "max_depth": 4,
    "eta": 0.3,
    "min_child_weight": 5,
    "nthread": 1,
    "seed": 0,
}
ROUNDS = 40
TRAIN = {"missions": 150, "seed": 1}
TEST = {"missions": 60, "seed": 2}


def load(path):
    d = pd.read_csv(path)
    x = d[FEATURES].to_numpy(dtype=np.float32)
    return d, x


def per_bin(d, p, label):
    pred = p.argmax(axis=1)
    conf = p.max(axis=1)
    y = d[label].to_numpy()
    t = d["mission_timer"].to_numpy()
    out = {}
    for lo, hi in BINS:
        m = (t >= lo) & (t < hi)
        counts = np.bincount(y[m], minlength=3)
        out[f"{lo}-{hi}s"] = {
            "rows": int(m.sum()),
            "accuracy": float((pred[m] == y[m]).mean()),
            "mean_confidence": float(conf[m].mean()),
            "majority": float(counts.max() / m.sum()),
        }
    return out


FIXTURE = os.path.join(os.path.dirname(__file__), "..", "fixtures", "triage")
STRIDE = 900


def write_contribs(booster, d, x, label):
    os.makedirs(FIXTURE, exist_ok=True)
    rows = x[::STRIDE]
    d.iloc[::STRIDE][FEATURES].astype(np.float32).to_csv(os.path.join(FIXTURE, "data.csv"), index=False)
    dm = xgb.DMatrix(rows, feature_names=FEATURES)
    contribs = booster.predict(dm, pred_contribs=True)  # rows x classes x (features + bias)
    margin = booster.predict(dm, output_margin=True)
    with open(os.path.join(FIXTURE, f"{label}_contribs.csv"), "w") as f:
        f.write("row,output,base_value,prediction," + ",".join(FEATURES) + "\n")
        for r in range(rows.shape[0]):
            for g in range(contribs.shape[1]):
                c = contribs[r, g]
                vals = ",".join(repr(float(v)) for v in c[:-1])
                f.write(f"{r},{g},{float(c[-1])!r},{float(margin[r, g])!r},{vals}\n")
    with open(os.path.join(FIXTURE, "meta.json"), "w") as f:
        json.dump({"xgboost": xgb.__version__, "numpy": np.__version__, "stride": STRIDE,
                   "source": "test set of models/triage/meta.json, pred_contribs"}, f, indent=2)
        f.write("\n")


def simulate(embex, spec, tmp, name):
    out = os.path.join(tmp, name)
    subprocess.run([embex, "triage", "simulate", "--missions", str(spec["missions"]),
                    "--seed", str(spec["seed"]), "--out", out], check=True)
    return os.path.join(out, "missions.csv")


def main(embex, out):
    with tempfile.TemporaryDirectory() as tmp:
        dtr, xtr = load(simulate(embex, TRAIN, tmp, "train"))
        dte, xte = load(simulate(embex, TEST, tmp, "test"))
    meta = {
        "python": platform.python_version(),
        "xgboost": xgb.__version__,
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "params": PARAMS,
        "rounds": ROUNDS,
        "features": FEATURES,
        "train": dict(TRAIN, rows=len(dtr), command="embex triage simulate"),
        "test": dict(TEST, rows=len(dte), command="embex triage simulate"),
        "labels": {},
    }
    for label in LABELS:
        dtrain = xgb.DMatrix(xtr, label=dtr[label].to_numpy(), feature_names=FEATURES)
        dtest = xgb.DMatrix(xte, label=dte[label].to_numpy(), feature_names=FEATURES)
        booster = xgb.train(PARAMS, dtrain, num_boost_round=ROUNDS)
        os.makedirs(os.path.join(out, label), exist_ok=True)
        booster.save_model(os.path.join(out, label, "model.json"))
        ptr = booster.predict(dtrain)
        pte = booster.predict(dtest)
        meta["labels"][label] = {
            "train_accuracy": float((ptr.argmax(1) == dtr[label].to_numpy()).mean()),
            "test_accuracy": float((pte.argmax(1) == dte[label].to_numpy()).mean()),
            "test_bins": per_bin(dte, pte, label),
        }
        for b, v in meta["labels"][label]["test_bins"].items():
            print(f"accuracy {label} {b}: {100 * v['accuracy']:.1f}% (majority {100 * v['majority']:.1f}%)"
                  f" confidence {v['mean_confidence']:.2f}")
        write_contribs(booster, dte, xte, label)
    with open(os.path.join(out, "meta.json"), "w") as f:
        json.dump(meta, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main(*sys.argv[1:3])
