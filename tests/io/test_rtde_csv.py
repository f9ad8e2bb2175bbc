"""RTDE CSV recordings: both writers' formats, the pose conversion, and each malformed input."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from dmpctl.errors import DataError
from dmpctl.io.resample import resample
from dmpctl.io.rtde_csv import read_rtde_csv

ROOT = Path(__file__).resolve().parents[2]
CSV = ROOT / "fixtures" / "bags" / "demo_rtde.csv"


def _load_make_bags():
    spec = importlib.util.spec_from_file_location("make_bags_rtde", ROOT / "fixtures" / "make_bags.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


make_bags = _load_make_bags()


def _quat_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Rodrigues, written out: (w, x, y, z) of a rotation vector (an independent check of scipy's)."""
    angle = np.linalg.norm(rv, axis=1, keepdims=True)
    axis = np.divide(rv, angle, out=np.zeros_like(rv), where=angle > 0)
    return np.hstack([np.cos(angle / 2), np.sin(angle / 2) * axis])


def test_fixture_csv_is_the_generated_demo() -> None:
    rec = read_rtde_csv(CSV)
    assert rec.wrench_frame == "base" and rec.wrench_time_source == "controller"
    assert rec.message_counts == {"rows": 626}
    np.testing.assert_allclose(np.diff(rec.joint_t), 0.008, atol=1e-9)  # 125 Hz controller clock
    p_true, v_true = make_bags.tip_path(rec.joint_t)
    for i in range(0, len(rec.joint_t), 7):
        p, rot, J = make_bags.tip_jacobian(rec.q[i])
        np.testing.assert_allclose(p, p_true[i], atol=1e-12)  # repr() floats: exact round trip
        np.testing.assert_allclose(J @ rec.qd[i], np.concatenate([v_true[i], np.zeros(3)]), atol=1e-10)
        np.testing.assert_allclose(rec.pose[i, :3], p, atol=1e-15)
        # quaternion of actual_TCP_pose (rotation vector) is tool0's rotation, up to sign
        x, y, z, w = rec.pose[i, 4], rec.pose[i, 5], rec.pose[i, 6], rec.pose[i, 3]
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])  # fmt: skip
        np.testing.assert_allclose(r, rot, atol=1e-12)
    f = make_bags.contact_force_base(rec.wrench_t)
    np.testing.assert_allclose(rec.wrench[:, :3], f, atol=0.3)  # base frame, noise sigma 0.05 N
    res = resample(rec)
    assert res.summary["gaps"] == [] and res.wrench_frame == "base"


def _write(path: Path, header: list[str], rows: np.ndarray, sep: str = " ", trailing: str = "") -> Path:
    lines = [sep.join(header) + trailing] + [sep.join(repr(float(v)) for v in r) + trailing for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _columns(with_qd: bool = True, with_pose: bool = False) -> list[str]:
    groups = ["actual_q", "actual_qd"] if with_qd else ["actual_q"]
    groups += ["actual_TCP_force"] + (["actual_TCP_pose"] if with_pose else [])
    return ["timestamp", "target_q_0"] + [f"{g}_{i}" for g in groups for i in range(6)]


def _data(n: int = 50, width: int = 20) -> np.ndarray:
    rng = np.random.default_rng(5)
    data = rng.normal(size=(n, width))
    data[:, 0] = 100.0 + np.arange(n) * 0.008
    return data


def test_space_and_comma_separated_give_the_same_recording(tmp_path: Path) -> None:
    header, data = _columns(), _data()
    a = read_rtde_csv(_write(tmp_path / "record_py.csv", header, data))
    b = read_rtde_csv(_write(tmp_path / "ur_rtde.csv", header, data, sep=",", trailing=","))
    for rec in (a, b):
        np.testing.assert_array_equal(rec.q, data[:, 2:8])
        np.testing.assert_array_equal(rec.qd, data[:, 8:14])
        np.testing.assert_array_equal(rec.wrench, data[:, 14:20])
        np.testing.assert_allclose(rec.joint_t, data[:, 0] - 100.0, atol=1e-12)
        assert rec.t0_ns == 100_000_000_000 and rec.pose is None


def test_optional_columns_and_rotvec_conversion(tmp_path: Path) -> None:
    header, data = _columns(with_qd=False, with_pose=True), _data(40, 2 + 18)
    data[:, -3:] *= 1.5  # rotation vectors up to ~5 rad
    data[0, -3:] = 0.0  # the identity
    rec = read_rtde_csv(_write(tmp_path / "p.csv", header, data))
    assert rec.qd is None
    mine = _quat_from_rotvec(data[:, -3:])
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", rec.pose[:, 3:], mine)), 1.0, atol=1e-12)
    np.testing.assert_array_equal(rec.pose[:, :3], data[:, -6:-3])


def test_missing_columns_are_all_named(tmp_path: Path) -> None:
    header = [c for c in _columns() if c not in ("actual_q_3", "actual_TCP_force_5")]
    path = _write(tmp_path / "m.csv", header, _data(5, len(header)))
    with pytest.raises(DataError, match="missing column\\(s\\): actual_q_3, actual_TCP_force_5") as info:
        read_rtde_csv(path)
    assert info.value.path == str(path) and info.value.row == 1


def test_bad_value_reports_line_and_column(tmp_path: Path) -> None:
    path = _write(tmp_path / "v.csv", _columns(), _data())
    lines = path.read_text().splitlines()
    cells = lines[4].split(" ")
    cells[5] = "oops"  # column index 5 is actual_q_3
    lines[4] = " ".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match="not a number: 'oops'") as info:
        read_rtde_csv(path)
    assert (info.value.row, info.value.column) == (5, "actual_q_3")
    assert str(info.value).startswith(f"{path}:5:actual_q_3: ")


def test_cut_last_line_is_dropped_but_a_cut_middle_line_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path / "c.csv", _columns(), _data())
    text = path.read_text().rstrip("\n")
    path.write_text(text[: len(text) - 40])  # Ctrl-C mid-row
    rec = read_rtde_csv(path)
    assert rec.message_counts["rows"] == 49 and "cut short" in rec.notes[0]
    lines = path.read_text().splitlines()
    lines[10] = " ".join(lines[10].split(" ")[:7])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match="7 fields, header has 20") as info:
        read_rtde_csv(path)
    assert info.value.row == 11


def test_timestamps_must_increase_and_other_refusals(tmp_path: Path) -> None:
    data = _data()
    data[20, 0] = data[19, 0]
    with pytest.raises(DataError, match="timestamp does not increase") as info:
        read_rtde_csv(_write(tmp_path / "t.csv", _columns(), data))
    assert info.value.row == 22  # header is line 1, data row 20 (0-based) is line 22
    (tmp_path / "bin.csv").write_bytes(b"\x00\x01\x02binary rtde")
    with pytest.raises(DataError, match="binary"):
        read_rtde_csv(tmp_path / "bin.csv")
    (tmp_path / "empty.csv").write_text("\n\n")
    with pytest.raises(DataError, match="empty file"):
        read_rtde_csv(tmp_path / "empty.csv")
    with pytest.raises(DataError, match="cannot read"):
        read_rtde_csv(tmp_path / "absent.csv")
    data = _data()
    data[3, 9] = np.inf
    with pytest.raises(DataError, match="non-finite") as info:
        read_rtde_csv(_write(tmp_path / "inf.csv", _columns(), data))
    assert (info.value.row, info.value.column) == (5, "actual_qd_1")


def test_exact_repeated_rows_are_dropped_but_a_repeated_timestamp_with_other_values_is_not(
    tmp_path: Path,
) -> None:
    """A logger that polled one controller cycle twice writes the same row twice: dropped, with a note."""
    data = _data()
    twice = np.insert(data, [10, 30, 30], data[[9, 29, 29]], axis=0)  # row 9 twice, row 29 three times
    for sep in (" ", ","):
        rec = read_rtde_csv(_write(tmp_path / "dup.csv", _columns(), twice, sep=sep))
        np.testing.assert_array_equal(rec.q, data[:, 2:8])
        np.testing.assert_allclose(rec.joint_t, data[:, 0] - 100.0, atol=1e-12)
        assert "dropped 3 row(s) repeating the previous row exactly (first: line 12)" in rec.notes
    other = twice.copy()
    other[31, 5] += 1e-9  # the first repeat of row 29 differs in one joint (line 33)
    with pytest.raises(DataError, match=r"timestamp does not increase \(.*; the rows differ\)") as info:
        read_rtde_csv(_write(tmp_path / "other.csv", _columns(), other))
    assert info.value.row == 33
    with pytest.raises(DataError, match="only 1 distinct data row"):
        read_rtde_csv(_write(tmp_path / "one.csv", _columns(), data[[0, 0, 0]]))


def test_joints_in_degrees_are_refused_and_a_bom_is_read(tmp_path: Path) -> None:
    header = ["timestamp", *(f"actual_q_{i}" for i in range(6))]
    t = 100.0 + np.arange(50) * 0.008
    q = np.column_stack([np.linspace(0.1, 0.5, 50) + k for k in range(6)]) * 0.5
    deg = _write(tmp_path / "deg.csv", header, np.column_stack([t, np.degrees(q)]), sep=",")
    with pytest.raises(DataError, match="exceeds 2\\*pi: looks like degrees") as info:
        read_rtde_csv(deg)
    assert info.value.row == 2 and info.value.column == "actual_q_1"  # q_0 starts at 2.9°, q_1 at 31.5°
    bom = tmp_path / "bom.csv"
    bom.write_bytes(
        b"\xef\xbb\xbf" + _write(tmp_path / "rad.csv", header, np.column_stack([t, q]), ",").read_bytes()
    )
    np.testing.assert_array_equal(read_rtde_csv(bom).q, q)  # Excel's UTF-8 BOM before "timestamp"
