#!/usr/bin/env python3
"""Small pickles for embex-io's pickle reader tests (fixtures/pickle/).

Run as: /opt/refvenv/bin/python tools/pickle_fixtures.py
Made with Python 3.11 pickle and numpy==2.4.6; the expected values are in meta.json,
written by Python from the same objects.
"""
import collections
import json
import pickle
import platform
from pathlib import Path

import numpy as np

out = Path("fixtures/pickle")
out.mkdir(parents=True, exist_ok=True)
obj = {
    "mean": np.array([[1.5, 2.0], [3.0, -4.25]], dtype=np.float64),
    "fortran": np.asfortranarray(np.arange(6, dtype=np.float32).reshape(2, 3)),
    "big_endian": np.array([1.0, -2.5], dtype=">f4"),
    "ints": np.array([1, -2, 3], dtype=np.int64),
    "count": np.float64(3.25),
    "od": collections.OrderedDict(a=1, b=[1.0, None, True]),
    "huge": 2**70,
    "neg": -5,
    "text": "h\u00e9llo",
    "raw": b"\x00\x01",
}
for proto in (2, 4, 5):
    (out / f"mixed_p{proto}.pkl").write_bytes(pickle.dumps(obj, protocol=proto))
meta = {
    "files": [f"mixed_p{p}.pkl" for p in (2, 4, 5)],
    "arrays": {k: {"dtype": v.dtype.str, "shape": list(v.shape), "c_order_values": v.ravel(order="C").tolist()}
               for k, v in obj.items() if isinstance(v, np.ndarray)},
    "count": float(obj["count"]),
    "versions": {"python": platform.python_version(), "numpy": np.__version__},
}
(out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
