"""The firmware's and the demo's record frames as a ``pyarrow.Table``."""

import json
import os
import warnings

import numpy as np

from . import _embex


def read_records(path, feature_names=None, output_names=None, strict=False):
    """Decode a file of record frames (COBS, sequence number, CRC-32; what the firmware logs and
    ``embex demo`` writes) to a ``pyarrow.Table``, one row per record in stream order.

    Columns: ``seq``, ``step``, ``method``, ``action``, one ``output_<j>`` per model output (or
    ``output_names``), ``base_value``, ``prediction`` (base value plus the attributions),
    one column per feature (``feature_names``, default ``phi_<i>``) holding its attribution,
    and the fault flags ``missing_before`` (sequence numbers lost just before this record)
    and ``duplicate`` (a sequence number seen before). The stream's report (missing sequence
    numbers, damaged frames, trailing bytes) is in the schema metadata under ``embex.missing``,
    ``embex.duplicates``, ``embex.damaged`` and ``embex.trailing`` (JSON), and in ``warnings``;
    with ``strict=True`` a damaged stream raises ``ValueError`` with the line ``embex decode``
    prints.
    """
    import pyarrow as pa

    path = os.fspath(path)
    cols, report = _embex.decode_records(path)
    missing = list(report["missing"])
    damaged = list(report["damaged"])
    problem = None
    if missing or damaged or report["trailing"]:
        shown = ", ".join(str(m) for m in missing[:20]) + (", ..." if len(missing) > 20 else "")
        problem = (
            f"{path}: {len(damaged)} damaged frames, {report['trailing']} trailing bytes; "
            f"missing sequence numbers: [{shown}]"
        )
        if strict:
            raise ValueError(problem)
        warnings.warn(problem, stacklevel=2)
    seq = np.asarray(cols["seq"], dtype=np.uint32)
    n = seq.shape[0]
    outputs, k = cols["outputs"]
    phi, f = cols["attributions"]
    outputs = np.asarray(outputs).reshape(n, k)
    phi = np.asarray(phi).reshape(n, f)
    onames = list(output_names) if output_names is not None else [f"output_{j}" for j in range(k)]
    fnames = list(feature_names) if feature_names is not None else [f"phi_{i}" for i in range(f)]
    if len(onames) != k:
        raise ValueError(f"{path}: output_names has {len(onames)} names, the records have {k} outputs")
    if len(fnames) != f:
        raise ValueError(f"{path}: feature_names has {len(fnames)} names, the records have {f} features")
    # Fault flags: lost sequence numbers between this record and the one before it; repeats.
    miss = np.asarray(sorted(missing), dtype=np.int64)
    prev = np.concatenate([[-1], seq[:-1].astype(np.int64)]) if n else np.zeros(0, dtype=np.int64)
    cur = seq.astype(np.int64)
    lo, hi = np.minimum(prev, cur), np.maximum(prev, cur)
    missing_before = (np.searchsorted(miss, hi, side="left") - np.searchsorted(miss, lo, side="right")).astype(np.uint32)
    seen, duplicate = set(), np.zeros(n, dtype=bool)
    for i, s in enumerate(seq.tolist()):
        duplicate[i] = s in seen
        seen.add(s)
    arrays = {
        "seq": pa.array(seq),
        "step": pa.array(np.asarray(cols["step"], dtype=np.uint32)),
        "method": pa.array(cols["method"], type=pa.string()),
        "action": pa.array(np.asarray(cols["action"], dtype=np.uint16)),
    }
    for j, name in enumerate(onames):
        arrays[name] = pa.array(outputs[:, j], type=pa.float32())
    arrays["base_value"] = pa.array(np.asarray(cols["base_value"], dtype=np.float32))
    arrays["prediction"] = pa.array(np.asarray(cols["prediction"], dtype=np.float32))
    for i, name in enumerate(fnames):
        arrays[name] = pa.array(phi[:, i], type=pa.float32())
    arrays["missing_before"] = pa.array(missing_before)
    arrays["duplicate"] = pa.array(duplicate)
    meta = {
        "embex.missing": json.dumps(missing),
        "embex.duplicates": json.dumps(list(report["duplicates"])),
        "embex.damaged": json.dumps([{"offset": o, "len": ln, "error": e} for o, ln, e in damaged]),
        "embex.trailing": json.dumps(report["trailing"]),
        "embex.source": path,
    }
    return pa.table(arrays, metadata=meta)
