"""Schema-driven CSV reading: each bad-input class is caught with file, row and column."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dmpctl.errors import DataError
from dmpctl.io.tables import read_table, table_to_csv, write_table
from dmpctl.scenario import UR_JOINTS

COLS = ["t", *UR_JOINTS, "fx", "fy", "fz", "tx", "ty", "tz"]


def demo_frame(n: int = 20) -> pd.DataFrame:
    t = np.arange(n) * 0.01
    data = {"t": t}
    for j, name in enumerate(UR_JOINTS):
        data[name] = 0.1 * j + 0.01 * np.sin(t)
    for c in COLS[7:]:
        data[c] = np.cos(t)
    return pd.DataFrame(data)


def write(tmp_path, text: str):
    p = tmp_path / "demo.csv"
    p.write_text(text)
    return p


def test_round_trip_keeps_numbers(tmp_path):
    df = demo_frame()
    p = tmp_path / "d.csv"
    write_table(p, df, "demonstration")
    back = read_table(p, "demonstration")
    assert list(back.columns) == COLS
    np.testing.assert_allclose(back.to_numpy(), df.to_numpy(), rtol=1e-11, atol=1e-13)


def corrupt(df: pd.DataFrame, row: int, col: str, value: str) -> str:
    text = table_to_csv(df, "demonstration").splitlines()
    cells = text[row + 1].split(",")
    cells[list(df.columns).index(col)] = value
    text[row + 1] = ",".join(cells)
    return "\n".join(text) + "\n"


@pytest.mark.parametrize(
    ("value", "message"),
    [("abc", "not a number: 'abc'"), ("", "empty cell"), ("nan", "NaN value"), ("inf", "infinite value")],
)
def test_bad_cells_are_located(tmp_path, value, message):
    p = write(tmp_path, corrupt(demo_frame(), 4, "fz", value))
    with pytest.raises(DataError) as err:
        read_table(p, "demonstration")
    assert str(err.value) == f"{p}:6:fz: {message}"


def test_missing_and_unknown_columns(tmp_path):
    df = demo_frame().drop(columns=["elbow_joint"])
    p = write(tmp_path, df.to_csv(index=False))
    with pytest.raises(DataError, match="missing required column\\(s\\): elbow_joint"):
        read_table(p, "demonstration")
    df = demo_frame().assign(extra=1.0)
    p = write(tmp_path, df.to_csv(index=False))
    with pytest.raises(DataError, match="unknown column\\(s\\): extra"):
        read_table(p, "demonstration")


def test_time_must_increase(tmp_path):
    df = demo_frame()
    df.loc[7, "t"] = df.loc[6, "t"]
    p = write(tmp_path, df.to_csv(index=False))
    with pytest.raises(DataError) as err:
        read_table(p, "demonstration")
    assert ":9:t: time not strictly increasing" in str(err.value)


def test_degrees_are_detected(tmp_path):
    df = demo_frame()
    df["elbow_joint"] = np.degrees(df["elbow_joint"]) + 90.0
    p = write(tmp_path, df.to_csv(index=False))
    with pytest.raises(DataError, match="looks like degrees"):
        read_table(p, "demonstration")


def test_too_few_samples_and_empty_file(tmp_path):
    p = write(tmp_path, demo_frame(3).to_csv(index=False))
    with pytest.raises(DataError, match="too few samples: 3 row"):
        read_table(p, "demonstration")
    p = write(tmp_path, "")
    with pytest.raises(DataError, match="file is empty"):
        read_table(p, "demonstration")


def test_raw_accepts_any_numeric_columns(tmp_path):
    t = np.arange(30) * 0.01
    p = write(tmp_path, pd.DataFrame({"t": t, "a": t**2, "b": -t}).to_csv(index=False))
    back = read_table(p, "raw")
    assert list(back.columns) == ["t", "a", "b"]
    p = write(tmp_path, pd.DataFrame({"t": t}).to_csv(index=False))
    with pytest.raises(DataError, match="data column"):
        read_table(p, "raw")


#: Cells the one-pass float reader and the cell-by-cell reader must turn into the same float64 (spaces,
#: quotes, a tab, the smallest normal, 2**53 + 1, a long decimal, 1e23 (a classic rounding case), near max).
HARD_CELLS = [" 1.5 ", '"2"', "3e-3\t", "2.2250738585072011e-308", "9007199254740993",
              "0.1000000000000000055511151231257827", "1e23", "8.98846567431158e307", "-0"]  # fmt: skip


def test_one_pass_reader_gives_the_cell_readers_floats():
    """read_table parses a clean table in one pass (io/tables.py _read_finite) and only a table with a bad
    cell cell by cell: both must give the same floats, bit for bit (against Python's float as a third)."""
    from pathlib import Path

    from dmpctl.io.tables import _read_finite, _read_raw, _to_numeric

    text = "t,a\n" + "".join(f"{i},{c}\n" for i, c in enumerate(HARD_CELLS))
    fast = _read_finite(text, [])
    slow = _to_numeric(_read_raw(Path("x.csv"), text), Path("x.csv"))
    truth = np.array([float(c.strip().strip('"')) for c in HARD_CELLS])
    assert fast is not None
    assert fast["a"].to_numpy().tobytes() == slow["a"].to_numpy().tobytes() == truth.tobytes()


@pytest.mark.parametrize("cell", ["", "nan", "inf", "abc", "1_000", "2.5"])
def test_one_pass_reader_leaves_bad_cells_to_the_cell_reader(cell):
    """Whatever the one-pass reader cannot take as a finite number (or an integral id) it hands on, so the
    message names the cell as before."""
    from dmpctl.io.tables import _read_finite

    assert _read_finite(f"hole_id,a\n1,{cell}\n", []) is None or cell == "2.5"
    assert _read_finite(f"hole_id,a\n{cell},1\n", ["hole_id"]) is None


def test_a_csv_separated_by_semicolons_is_named_as_such(tmp_path):
    """A European spreadsheet export: one header cell 't;…' — the error says what the separator is."""
    p = write(tmp_path, demo_frame().to_csv(index=False, sep=";"))
    with pytest.raises(DataError, match="columns must be separated by commas, not ';'"):
        read_table(p, "demonstration")
