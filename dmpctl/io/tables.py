"""CSV tables of the pipeline, read and written under their schemas (``schemas/*.schema.json``).

Every reader reports the first problem as ``FILE[:ROW[:COLUMN]]: message`` (ROW is the line number in the
file, the header being line 1), so a user can open the file at the offending cell.

Writing: every float is written as the shortest decimal that reads back as the same float64 (round-trip
exact; the old ``%.12g`` lost the last 4-5 digits), formatted by orjson's numpy serialiser. Measured for 40
hole files of 904 rows x 13 columns (``make bench``): pandas ``to_csv`` 0.47-0.54 s, Python ``repr`` joined
0.24 s, polars 0.080 s, pyarrow.csv 0.051 s, orjson 0.025 s, with an import of ~0.01 s against pyarrow's
0.1 s and polars' 0.15 s. Reading stays with pandas (imported only by the readers).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dmpctl.errors import DataError
from dmpctl.io.atomic import atomic_write_bytes
from dmpctl.io.schema import load_schema
from dmpctl.scenario import DEGREES_HINT, beyond_joint_range

if TYPE_CHECKING:
    import pandas as pd


def _read_text(path: Path) -> str:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(path, "file not found") from None
    except IsADirectoryError:
        raise DataError(path, "is a directory, expected a CSV file") from None
    except UnicodeDecodeError:
        raise DataError(path, "not a text file (binary data?)") from None
    if not text.strip():
        raise DataError(path, "file is empty")
    return text


def _read_raw(path: Path, text: str) -> pd.DataFrame:
    """Every cell as its text (what the error messages quote)."""
    import pandas as pd

    try:
        df = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, skipinitialspace=True)
    except pd.errors.ParserError as exc:
        raise DataError(path, f"malformed CSV: {exc}".splitlines()[0]) from None
    df.columns = [str(c).strip() for c in df.columns]
    return df


def _read_finite(text: str, integer_columns: Sequence[str]) -> pd.DataFrame | None:
    """The table parsed as floats by pandas' C parser in one pass, or None unless every cell is a finite
    number (and every integer column integral): then :func:`_read_raw` + :func:`_to_numeric` find the first
    bad cell and word its error. The C parser converts a cell with the converter ``pd.to_numeric`` uses
    (after the same stripping of spaces), so the values are the same floats, 4-5x sooner."""
    import pandas as pd

    try:
        df = pd.read_csv(io.StringIO(text), dtype=float, na_filter=False, skipinitialspace=True)
    except (ValueError, pd.errors.ParserError):
        return None
    arrays = {str(c).strip(): df[c].to_numpy() for c in df.columns}
    if len(arrays) != len(df.columns) or not all(np.isfinite(a).all() for a in arrays.values()):
        return None
    for col in integer_columns:
        a = arrays.get(col)
        if a is not None:
            if (a != np.round(a)).any():
                return None
            arrays[col] = a.astype(np.int64)
    return pd.DataFrame(arrays, columns=list(arrays))


def _to_numeric(df: pd.DataFrame, path: Path, integer_columns: Sequence[str] = ()) -> pd.DataFrame:
    import pandas as pd

    out = {}
    for col in df.columns:
        raw = df[col].str.strip()
        values = pd.to_numeric(raw, errors="coerce")
        bad = values.isna().to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            cell = raw.iloc[i]
            what = "empty cell" if cell == "" else f"not a number: {cell!r}"
            if cell.lower() in ("nan", "-nan"):
                what = "NaN value"
            raise DataError(path, what, row=i + 2, column=col)
        arr = values.to_numpy(dtype=float)
        inf = ~np.isfinite(arr)
        if inf.any():
            i = int(np.argmax(inf))
            raise DataError(path, "infinite value", row=i + 2, column=col)
        if col in integer_columns:
            frac = arr != np.round(arr)
            if frac.any():
                i = int(np.argmax(frac))
                raise DataError(path, f"must be an integer, got {raw.iloc[i]!r}", row=i + 2, column=col)
            out[col] = arr.astype(np.int64)
        else:
            out[col] = arr
    return pd.DataFrame(out, columns=df.columns)


def csv_header(path: Path) -> list[str]:
    """The column names on the first line of a CSV (to tell kinds of CSV apart before reading one)."""
    try:
        with path.open(encoding="utf-8") as fh:
            line = fh.readline()
    except UnicodeDecodeError:
        raise DataError(path, "not a text file (binary data?)") from None
    return [c.strip() for c in line.strip().split(",")]


def read_table(path: str | Path, schema_name: str) -> pd.DataFrame:
    """Read a CSV and check it against ``schemas/<schema_name>.schema.json``; return numeric columns.

    Checks: required columns present, no unknown columns (unless the schema allows them), every cell a
    finite number, enough rows, the time column strictly increasing, joint columns in radians.
    """
    path = Path(path)
    schema = load_schema(schema_name)
    rules = schema.get("x-dmpctl", {})
    text = _read_text(path)
    ints = [c for c, p in schema.get("properties", {}).items() if p.get("type") == "integer"]
    num = _read_finite(text, ints)
    df = _read_raw(path, text) if num is None else num
    cols = list(df.columns)
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise DataError(path, f"duplicate column(s): {', '.join(dup)}")
    missing = [c for c in schema.get("required", []) if c not in cols]
    if missing:
        hint = next((f" (the header is {cols[0]!r}: columns must be separated by commas, not {sep!r})"
                     for sep in (";", "\t", "|") if len(cols) == 1 and sep in cols[0]), "")  # fmt: skip
        raise DataError(path, f"missing required column(s): {', '.join(missing)}{hint}")
    groups = alternatives(schema)
    if groups and not any(all(c in cols for c in g) for g in groups):
        needs = " or ".join(", ".join(g) for g in groups)
        raise DataError(path, f"missing column(s): needs {needs}")
    if schema.get("additionalProperties", True) is False:
        known = set(schema.get("properties", {}))
        unknown = [c for c in cols if c not in known]
        if unknown:
            expected = ", ".join(known_order(schema))
            raise DataError(path, f"unknown column(s): {', '.join(unknown)} (expected {expected})")
    if len(cols) < rules.get("min_columns", 0):
        raise DataError(path, f"needs at least {rules['min_columns'] - 1} data column(s) besides t")
    min_rows = rules.get("min_rows", 1)
    if len(df) < min_rows:
        raise DataError(path, f"too few samples: {len(df)} row(s), need at least {min_rows}")
    if num is None:
        num = _to_numeric(df, path, integer_columns=ints)
    tcol = rules.get("strictly_increasing")
    if tcol:
        t = num[tcol].to_numpy()
        step = np.diff(t)
        if (step <= 0).any():
            i = int(np.argmax(step <= 0)) + 1
            msg = f"time not strictly increasing ({t[i - 1]:g} then {t[i]:g})"
            raise DataError(path, msg, row=i + 2, column=tcol)
    for col in rules.get("radians", []):
        if col in num:
            q = num[col].to_numpy()
            big = beyond_joint_range(q)
            if big is not None:
                raise DataError(path, f"joint value {q[big[0]]:g} {DEGREES_HINT}", row=big[0] + 2, column=col)
    return num


def alternatives(schema: dict) -> list[list[str]]:
    """The column groups of the schema's ``anyOf``, of which a table must have one whole (e.g. a task-space
    orientation as a quaternion or as Euler angles)."""
    return [list(alt["required"]) for alt in schema.get("anyOf", []) if "required" in alt]


def known_order(schema: dict) -> list[str]:
    order = schema.get("x-dmpctl", {}).get("column_order", [])
    return order + [c for c in schema.get("properties", {}) if c not in order]


def csv_bytes(names: Sequence[str], columns: Sequence[np.ndarray], schema_name: str) -> bytes:
    """A CSV table of equal-length numeric ``columns`` under schema ``schema_name``, floats round-trip exact.

    Integer columns (numpy integer dtype) are written as integers. Checks (bug guards, not user input): the
    schema's required columns are there, every value is finite.
    """
    import orjson

    schema = load_schema(schema_name)
    missing = [c for c in schema.get("required", []) if c not in names]
    if missing:
        raise ValueError(f"{schema_name} table lacks columns {missing}")
    groups = alternatives(schema)
    if groups and not any(all(c in names for c in g) for g in groups):
        raise ValueError(f"{schema_name} table lacks one of the column groups {groups}")
    if len(names) != len(columns):
        raise ValueError(f"{len(names)} names for {len(columns)} columns")
    cols = [np.asarray(c) for c in columns]
    header = (",".join(names) + "\n").encode()
    if not cols or len(cols[0]) == 0:
        return header
    if any(c.shape != cols[0].shape for c in cols) or cols[0].ndim != 1:
        raise ValueError(f"{schema_name} table: columns of unequal length or not 1-D")
    if all(c.dtype.kind == "f" for c in cols):
        data = np.empty((len(cols[0]), len(cols)))
        for j, c in enumerate(cols):  # one strided copy per column (column_stack copies row by row)
            data[:, j] = c
        if not np.isfinite(data).all():
            raise ValueError(f"{schema_name} table contains NaN/inf")
        # one flat JSON array "[v,v,...]": every separator is a comma; every len(cols)-th becomes the newline
        # (cheaper than replacing the "],[" of a 2-D dump)
        text = np.frombuffer(orjson.dumps(data.ravel(), option=orjson.OPT_SERIALIZE_NUMPY), np.uint8)[
            1:
        ].copy()
        text[np.flatnonzero(text == ord(","))[len(cols) - 1 :: len(cols)]] = ord("\n")
        text[-1] = ord("\n")  # the closing bracket
        return header + text.tobytes()
    else:  # a few small tables (holes) mix integer ids with floats: row lists keep each column's type
        for c in cols:
            if c.dtype.kind == "f" and not np.isfinite(c).all():
                raise ValueError(f"{schema_name} table contains NaN/inf")
        as_lists = [c.astype(np.int64 if c.dtype.kind in "iub" else np.float64).tolist() for c in cols]
        body = orjson.dumps([list(row) for row in zip(*as_lists, strict=True)])
    return header + body[2:-2].replace(b"],[", b"\n") + b"\n"


def table_to_csv(df: pd.DataFrame, schema_name: str) -> str:
    """Serialise a DataFrame after checking it has the schema's required columns (see :func:`csv_bytes`)."""
    return csv_bytes(list(df.columns), [df[c].to_numpy() for c in df.columns], schema_name).decode()


def write_table(path: str | Path, df: pd.DataFrame, schema_name: str) -> None:
    """Write a table atomically (temp file + rename)."""
    atomic_write_bytes(path, table_to_csv(df, schema_name).encode())
