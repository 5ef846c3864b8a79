"""Tables of many runs: one row per run, the scalar summary keys as columns, written as CSV,
Parquet or JSON. Used by ``hexlab sweep`` and by the REST job results."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from hexlab.errors import InputError, require
from hexlab.results import FORMATS, json_safe


def flatten_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The scalar summary keys; nested dicts of scalars flattened to ``key_sub`` (``sum_fz_N_min``;
    every key of a virtual-prototype report ``vp`` becomes ``vp_KEY``, so its own ``vp_mass_kg`` reads
    ``vp_vp_mass_kg`` beside hexlab's ``vp_mass_kg``);
    lists of strings (``warnings``) joined by ``"; "``; other lists left out."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                if v is None or isinstance(v, (bool, int, float, str)):
                    out[f"{key}_{sub}"] = v
        elif isinstance(value, list):
            if all(isinstance(v, str) for v in value):
                out[key] = "; ".join(value)
        elif value is None or isinstance(value, (bool, int, float, str)):
            out[key] = value
    return out


def table_csv(columns: list[str], rows: list[dict[str, Any]]) -> str:
    """CSV text with a header row; missing and non-finite values are empty cells."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in columns])
    return buf.getvalue()


def table_parquet(columns: list[str], rows: list[dict[str, Any]]) -> bytes:
    """A Parquet file of the table; a column of mixed types is kept as JSON strings."""
    pa = require("pyarrow", "Parquet tables", "parquet")
    pq = require("pyarrow.parquet", "Parquet tables", "parquet")

    arrays = {}
    for c in columns:
        values = [row.get(c) for row in rows]
        if all(v is None for v in values):
            arrays[c] = pa.array(values, type=pa.string() if c == "error" else pa.float64())
            continue
        try:
            arrays[c] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):  # mixed types: keep them readable
            arrays[c] = pa.array([None if v is None else v if isinstance(v, str) else json.dumps(v) for v in values],
                                 type=pa.string())
    sink = io.BytesIO()
    pq.write_table(pa.table(arrays) if arrays else pa.table({}), sink)
    return sink.getvalue()


def table_json(columns: list[str], rows: list[dict[str, Any]]) -> str:
    """``{"columns": [...], "rows": [{column: value}]}`` with non-finite numbers as null."""
    return json.dumps(json_safe({"columns": columns, "rows": [{c: row.get(c) for c in columns} for row in rows]}))


def write_table(path: Path, columns: list[str], rows: list[dict[str, Any]]) -> Path:
    """Write the table to ``path``; the format follows its extension (.csv, .parquet, .json)."""
    suffix = path.suffix.lower()
    if suffix == ".csv":
        path.write_text(table_csv(columns, rows))
    elif suffix == ".parquet":
        path.write_bytes(table_parquet(columns, rows))
    elif suffix == ".json":
        path.write_text(table_json(columns, rows) + "\n")
    else:
        raise InputError(f"{path}: the extension must be one of {', '.join('.' + f for f in FORMATS)}")
    return path


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)
