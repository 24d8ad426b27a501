"""The firmware's and the demo's record frames as a ``pyarrow.Table``."""

import json
import os
import warnings

from . import _embex


def read_records(path, feature_names=None, output_names=None, strict=False):
    """Decode a file of record frames (COBS, sequence number, CRC-32; what the firmware logs and
    ``embex demo`` writes) to a ``pyarrow.Table``, one row per intact record in stream order:
    the columns of ``embex decode --out records.parquet`` (embex-io's ``RecordColumns``).

    Columns: ``seq``, ``step``, ``method``, ``action``, one ``output_<j>`` per model output (or
    ``output_names``), ``base_value``, ``prediction`` (the explained output), one attribution
    column per feature (``feature_names``, default ``phi_<i>``), ``top_<i>_feature`` and
    ``top_<i>_value`` (the largest attributions), and the fault flags ``missing_before``
    (sequence numbers lost just before this record) and ``duplicate`` (further copies of this
    sequence number were dropped). A record with fewer outputs or attributions than the widest
    has nulls there. The stream's report (missing sequence numbers, damaged frames, trailing
    bytes) is in the schema metadata under ``embex.missing``, ``embex.duplicates``,
    ``embex.damaged`` and ``embex.trailing`` (JSON) and in a warning; with ``strict=True`` a
    damaged stream raises ``ValueError`` with the line ``embex decode`` prints.
    """
    import pyarrow as pa

    path = os.fspath(path)
    names = None if feature_names is None else [str(n) for n in feature_names]
    columns, report = _embex.decode_records(path, names)
    missing = list(report["missing"])
    damaged = list(report["damaged"])
    if missing or damaged or report["trailing"]:
        shown = ", ".join(str(m) for m in missing[:20]) + (", ..." if len(missing) > 20 else "")
        problem = (
            f"{path}: {len(damaged)} damaged frames, {report['trailing']} trailing bytes; "
            f"missing sequence numbers: [{shown}]"
        )
        if strict:
            raise ValueError(problem)
        warnings.warn(problem, stacklevel=2)
    types = {
        "int64": pa.int64(),
        "uint32": pa.uint32(),
        "uint16": pa.uint16(),
        "uint8": pa.uint8(),
        "float32": pa.float32(),
        "string": pa.string(),
        "bool": pa.bool_(),
    }
    outputs = [c for c in columns if c[0].startswith("output_")]
    if output_names is not None and len(output_names) != len(outputs):
        raise ValueError(f"{path}: output_names has {len(output_names)} names, the records have {len(outputs)} outputs")
    rename = dict(zip((c[0] for c in outputs), output_names or ()))
    arrays, fields = [], []
    for name, kind, values, mask in columns:
        arrays.append(pa.array(values, type=types[kind], mask=mask))
        # Columns without nulls are declared not null, as in the Parquet file.
        fields.append(pa.field(rename.get(name, name), types[kind], nullable=mask is not None))
    meta = {
        "embex.missing": json.dumps(missing),
        "embex.duplicates": json.dumps(list(report["duplicates"])),
        "embex.damaged": json.dumps([{"offset": o, "len": ln, "error": e} for o, ln, e in damaged]),
        "embex.trailing": json.dumps(report["trailing"]),
        "embex.source": path,
    }
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
