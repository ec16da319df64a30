"""Writing results: CSV columns with a header line, JSON without NaN."""

import json
from pathlib import Path

import numpy as np

__all__ = ["write_columns", "write_table", "write_json", "json_safe"]


def write_columns(path, columns):
    """CSV of ``{name: 1-D array}``: a header of names, then one row per sample, exact floats."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def write_table(path, table):
    """CSV of a structured array (a :class:`harness.master.Result` table), columns in order."""
    write_columns(path, {n: table[n] for n in table.dtype.names})


def json_safe(value):
    """The value with NaN and infinities as null and numpy scalars as Python ones."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_json(path, data):
    """JSON, indented; NaN ('never settled') is written as null, never as NaN."""
    Path(path).write_text(json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")
