"""generate's outputs: round-trip exact CSVs, the columnar trajectories.npz read through the same reader as
the CSVs (by execute, the ROS export and RTDE), and the fast paths of generate checked against the slow ones."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from dmpctl.cli import cli
from dmpctl.io.generated import read_manifest, read_plans
from dmpctl.io.tables import csv_bytes
from dmpctl.models.base import GenerateOptions
from dmpctl.robot.limits import check_trajectory, passes_limits
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def awkward_floats(rng: np.random.Generator, shape) -> np.ndarray:
    """Values whose shortest decimal form is long or odd: 17 digits, tiny, huge, subnormal, -0.0, integers."""
    x = rng.normal(size=shape) * 10.0 ** rng.integers(-300, 300, size=shape)
    x.flat[:8] = [0.1 + 0.2, -0.0, 5e-324, 1.7976931348623157e308, 1e16, 123456789.0, 1.0, 2.0**-1074 * 3]
    return x


def test_csv_floats_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(7)
    data = awkward_floats(rng, (500, 5))
    names = ["t", "a", "b", "c", "d"]
    data[:, 0] = np.arange(500) * 0.01
    text = csv_bytes(names, list(data.T), "raw")
    back_np = np.loadtxt(io.BytesIO(text), delimiter=",", skiprows=1)
    back_pd = pd.read_csv(io.BytesIO(text)).to_numpy()
    for back in (back_np, back_pd):
        assert back.view(np.int64).tolist() == data.view(np.int64).tolist()  # bit for bit, -0.0 included
    assert text.splitlines()[0] == b"t,a,b,c,d" and text.endswith(b"\n") and text.count(b"\n") == 501


def test_csv_with_integer_ids_and_guards():
    text = csv_bytes(["hole_id", "radius_mm", "angle_deg", "x", "y", "z"],
                     [np.array([1, 2]), *np.ones((5, 2)) * 0.5], "holes").decode()  # fmt: skip
    assert text.splitlines()[1:] == ["1,0.5,0.5,0.5,0.5,0.5", "2,0.5,0.5,0.5,0.5,0.5"]
    with pytest.raises(ValueError, match="NaN"):
        csv_bytes(["t", "a"], [np.arange(3.0), np.array([0.0, np.nan, 1.0])], "raw")
    with pytest.raises(ValueError, match="lacks columns"):
        csv_bytes(["t"], [np.arange(3.0)], "force")


def test_npz_holds_the_same_trajectories_as_the_csvs(tmp_path, pipeline):
    args = ("generate", pipeline["model"], "--radii", "30,150", "--per-circle", "5", "--no-plots")
    assert invoke(*args, "--out", tmp_path / "csv").exit_code == 0
    r = invoke(*args, "--out", tmp_path / "npz", "--format", "npz")
    assert r.exit_code == 0, r.stderr
    assert not list((tmp_path / "npz").glob("hole_*.csv"))
    manifest = read_manifest(tmp_path / "npz")
    assert manifest["trajectory_format"] == "npz"
    assert {e["file"] for e in manifest["trajectories"]} == {"trajectories.npz"}
    a, b = read_plans(tmp_path / "csv"), read_plans(tmp_path / "npz")
    assert [p.hole_id for p in a] == [p.hole_id for p in b] and len(a) == 10
    for pa, pb in zip(a, b, strict=True):
        for x, y in ((pa.t, pb.t), (pa.Q, pb.Q), (pa.Qd, pb.Qd)):
            assert np.array_equal(x, y)  # the CSV is round-trip exact, so both hold the same float64 values
    # a plain numpy user reads it without dmpctl, and its layout is the schema's
    with np.load(tmp_path / "npz" / "trajectories.npz", allow_pickle=False) as z:
        assert sorted(z.files) == ["columns", "hole_id", "t", "trajectory"]
        cols = list(z["columns"])
        assert cols == [*UR_JOINTS, *[f"{j}_vel" for j in UR_JOINTS]]
        k = list(z["hole_id"]).index(a[3].hole_id)
        assert np.array_equal(z["trajectory"][k][:, :6], a[3].Q)
    with zipfile.ZipFile(tmp_path / "npz" / "trajectories.npz") as zf:
        assert all(i.compress_type == zipfile.ZIP_STORED for i in zf.infolist())


def test_execute_and_export_read_the_npz(tmp_path, pipeline):
    args = ("generate", pipeline["model"], "--radii", "30", "--per-circle", "2", "--no-plots")
    assert invoke(*args, "--out", tmp_path / "csv").exit_code == 0
    assert invoke(*args, "--out", tmp_path / "npz", "--format", "npz").exit_code == 0
    for fmt in ("csv", "npz"):
        r = invoke("execute", tmp_path / fmt, "--driver", "ros", "--out", tmp_path / f"ros_{fmt}")
        assert r.exit_code == 0, r.stderr
    for name in ("hole_1.goal.yaml", "hole_2.goal.yaml"):
        assert (tmp_path / "ros_csv" / name).read_text() == (tmp_path / "ros_npz" / name).read_text()
    logs = {}
    for fmt in ("csv", "npz"):
        # the fixtures were taught at the nominal hole, not in the simulated cell: run them where they were taught
        r = invoke("execute", tmp_path / fmt, "--driver", "sim", "--strategy", "positional", "--holes", "1",
                   "--workers", "1", "--hole-at-taught", "--out", tmp_path / f"run_{fmt}", "--json")  # fmt: skip
        assert r.exit_code == 0, r.stderr
        logs[fmt] = pd.read_csv(next((tmp_path / f"run_{fmt}" / "positional").glob("hole_1*.csv")))
    pd.testing.assert_frame_equal(logs["csv"], logs["npz"])  # the same episode, bit for bit


def test_damaged_npz_is_one_line(tmp_path, pipeline):
    out = tmp_path / "npz"
    assert invoke("generate", pipeline["model"], "--radii", "30", "--per-circle", "2", "--no-plots",
                  "--out", out, "--format", "npz").exit_code == 0  # fmt: skip
    data = (out / "trajectories.npz").read_bytes()
    (out / "trajectories.npz").write_bytes(data[: len(data) // 2])
    r = invoke("execute", out, "--driver", "ros", "--out", tmp_path / "ros")
    assert r.exit_code == 1 and "trajectories.npz" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_limit_screen_agrees_with_check_trajectory():
    robot = RobotModel.load()
    rng = np.random.default_rng(3)
    t = np.arange(300) * 0.01
    base = 0.3 * np.sin(np.outer(t, rng.uniform(0.2, 1.0, 6)))
    Q = np.repeat(base[None], 60, 0) + rng.normal(0, 0.01, (60, 1, 6))
    Qd = np.gradient(Q, t, axis=1)
    for k in range(0, 60, 6):  # each kind of violation on some trajectories
        kind = (k // 6) % 5
        if kind == 0:
            Q[k, 100:, 2] += 3.5  # elbow beyond its limits
        elif kind == 1:
            Qd[k, 50, 1] = 4.0  # commanded speed
        elif kind == 2:
            Q[k, 150:, 0] += 0.05  # a position step: implied speed 5 rad/s
        elif kind == 3:
            Qd[k, 200:, 4] += 0.2  # a velocity step: acceleration 20 rad/s^2
        else:
            Q[k, 10, 3] = np.nan
    ok = passes_limits(t, Q, Qd, robot)
    expected = [not check_trajectory(t, Q[k], Qd[k], robot) for k in range(len(Q))]
    assert ok.tolist() == expected and 0 < sum(expected) < len(expected)


def test_fast_final_approach_equals_the_whole_path(pipeline):
    from dmpctl.models.file import load_model
    from dmpctl.stages.generate import axis_deviation, final_approach
    from dmpctl.stages.holes import hole_grid

    model = load_model(pipeline["model"])
    robot = model.robot.load(pipeline["model"])
    holes = hole_grid(model.taught.hole, (0.0, 60.0, 150.0), 4)
    plan = model.plan_holes(holes, robot, GenerateOptions(), pipeline["model"])
    for idx, Q, _ in plan.chunks():
        end, dev = final_approach(robot, Q, holes.positions[idx])
        for k, i in enumerate(idx):
            path = robot.fk_batch(Q[k])[0]  # the general chain, every sample
            assert np.linalg.norm(end[k] - path[-1]) < 1e-9
            assert abs(dev[k] - axis_deviation(path, holes.positions[i])) < 1e-9
    Q = np.random.default_rng(0).uniform(-np.pi, np.pi, (2000, 6))
    assert np.abs(robot.ur.tcp_positions(Q, robot.tcp) - robot.fk_batch(Q)[0]).max() < 1e-9


def test_format_applies_to_hole_grids_only(tmp_path):
    t = np.arange(0, 1.0001, 0.01)
    pd.DataFrame({"t": t, "a": t**2}).to_csv(tmp_path / "s.csv", index=False)
    assert invoke("fit", tmp_path / "s.csv", "--out", tmp_path / "m.json", "--space", "raw").exit_code == 0
    r = invoke("generate", tmp_path / "m.json", "--out", tmp_path / "o", "--format", "npz")
    assert r.exit_code == 1 and "applies to hole grids" in r.stderr and not (tmp_path / "o").exists()


@pytest.mark.parametrize("fmt", ["csv", "npz"])
def test_a_grid_where_every_hole_is_refused_is_an_error(tmp_path, pipeline, fmt):
    # 0.3 s for the thesis's ~10 s movement: every joint trajectory breaks the speed limit. It used to exit 0
    # with "0 trajectories" (and an empty NPZ), which a batch job takes for success.
    out = tmp_path / "holes"
    r = invoke("generate", pipeline["model"], "--out", out, "--tau", "0.3", "--format", fmt, "--no-plots")
    line = r.stderr.strip()
    assert r.exit_code == 1 and "\n" not in line, r.stderr
    assert line.startswith(
        f"error: {pipeline['model']}: no trajectory made: all 40 holes refused (40 speed); hole "
    )
    assert not out.exists()


def test_a_radius_without_trajectories_shows_no_numbers(tmp_path, pipeline):
    out = tmp_path / "holes"
    r = invoke("generate", pipeline["model"], "--out", out, "--radii", "30,2000", "--per-circle", "2",
               "--skip-unreachable", "--no-plots")  # fmt: skip
    assert r.exit_code == 0, r.stderr
    rows = {
        line.split()[0]: line.split()
        for line in r.stderr.splitlines()
        if line.split()[:1] in (["30"], ["2000"])
    }
    assert rows["2000"] == [
        "2000",
        "2",
        "0",
        "0",
        "2",
        "–",
        "–",
        "–",
        "–",
        "–",
    ]  # not 0.0 (a perfect trajectory)
    assert "–" not in rows["30"]
