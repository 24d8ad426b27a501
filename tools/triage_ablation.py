"""Why knowledge accuracy now rises with mission time: an ablation of the feature encodings.

Run (from the repository root, after `cargo build -p embex-host-sim`):
    python tools/triage_ablation.py target/debug/embex

Simulates the training (150 missions, seed 1) and test (60 missions, seed 2) sets of
tools/triage_train.py and trains its XGBoost knowledge model (same parameters) on four
encodings of the same rows, printing the test accuracy per mission-time bin of each:

* ``merged ratio, area id``: the earlier 15 features: one `saved_per_door` (both kinds of
  victim triaged per door opened) and the area as one integer;
* ``merged ratio, area one-hot``;
* ``two ratios, area id``;
* ``two ratios, area one-hot``: Table A.7's 16 features, what models/triage ships.

Then it evaluates the shipped XGBoost knowledge model (models/triage/knowledge/xgboost) on
six further test sets of 60 missions (seeds 3-8) and prints each bin's accuracy as mean
(min-max) over the sets: how far a bin's figure moves with the missions drawn.

Nothing is written; the printed tables are what docs/demos.md's triage section quotes.
"""

import os
import sys
import tempfile

import numpy as np
import xgboost as xgb

from triage_train import BINS, COLUMNS, ROUNDS, TEST, TRAIN, XGB, load, simulate

AREA = [c for c in COLUMNS if c.startswith("area_present_in_")]
RATIOS = ["green_saved_per_door", "yellow_saved_per_door"]


def encode(d, merged, onehot):
    cols = [c for c in COLUMNS if c not in AREA and c not in RATIOS]
    x = [d[cols].to_numpy(dtype=np.float64)]
    if onehot:
        x.append(d[AREA].to_numpy(dtype=np.float64))
    else:
        x.append(np.argmax(d[AREA].to_numpy(), axis=1)[:, None].astype(np.float64))
    if merged:
        saved = d["green_triaged"].to_numpy() + d["yellow_triaged"].to_numpy()
        doors = d["doors_opened"].to_numpy()
        x.append(np.where(doors == 0, 0.0, saved / np.maximum(doors, 1))[:, None])
    else:
        x.append(d[RATIOS].to_numpy(dtype=np.float64))
    return np.hstack(x).astype(np.float32)


def main(embex):
    with tempfile.TemporaryDirectory() as tmp:
        dtr = load(simulate(embex, TRAIN, tmp, "train"))
        dte = load(simulate(embex, TEST, tmp, "test"))
    t = dte["mission_timer"].to_numpy()
    params = {"objective": "multi:softprob", "num_class": 3, **XGB}
    print("| encoding | " + " | ".join(f"{lo}-{hi} s" for lo, hi in BINS) + " |")
    print("|---|" + "---:|" * len(BINS))
    for merged in (True, False):
        for onehot in (False, True):
            xtr, xte = encode(dtr, merged, onehot), encode(dte, merged, onehot)
            booster = xgb.train(params, xgb.DMatrix(xtr, label=dtr["knowledge"].to_numpy()), ROUNDS)
            pred = booster.predict(xgb.DMatrix(xte)).argmax(axis=1)
            y = dte["knowledge"].to_numpy()
            accs = [100 * (pred[(t >= lo) & (t < hi)] == y[(t >= lo) & (t < hi)]).mean() for lo, hi in BINS]
            name = f"{'merged ratio' if merged else 'two ratios'}, area {'one-hot' if onehot else 'id'}"
            print(f"| {name} | " + " | ".join(f"{a:.1f}%" for a in accs) + " |", flush=True)
    shipped = xgb.Booster()
    shipped.load_model(os.path.join(os.path.dirname(__file__), "..", "models", "triage", "knowledge", "xgboost", "model.json"))
    per_bin = [[] for _ in BINS]
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(3, 9):
            d = load(simulate(embex, {"missions": TEST["missions"], "seed": seed}, tmp, f"s{seed}"))
            pred = shipped.predict(xgb.DMatrix(d[COLUMNS].to_numpy(dtype=np.float32))).argmax(axis=1)
            y, t = d["knowledge"].to_numpy(), d["mission_timer"].to_numpy()
            for b, (lo, hi) in enumerate(BINS):
                m = (t >= lo) & (t < hi)
                per_bin[b].append(100 * (pred[m] == y[m]).mean())
    print()
    print("| shipped knowledge model, 6 test sets of 60 missions | " + " | ".join(f"{lo}-{hi} s" for lo, hi in BINS) + " |")
    print("|---|" + "---:|" * len(BINS))
    cells = [f"{np.mean(a):.1f}% ({min(a):.1f}-{max(a):.1f})" for a in per_bin]
    print("| accuracy, mean (min-max) | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
