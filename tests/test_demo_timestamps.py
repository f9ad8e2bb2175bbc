"""Demonstrations stamped as users' recorders stamp them (issue 8, section 2): a UR's 125 Hz, a jittery clock,
or nanoseconds. Before, a task-space CSV not sampled at 100 Hz ended in a traceback ("assignment destination
is read-only": pandas 3 hands out read-only arrays), and nanosecond timestamps asked numpy for terabytes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from helpers.cli import DEMOS
from scipy.spatial.transform import Rotation

from dmpctl.cli import cli

START = Rotation.from_euler("xyz", [np.pi, 0.0, 0.3])
TURN = 1.0 * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])  # rotation vector, tool frame


def min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def geodesic(t: np.ndarray, duration: float) -> Rotation:
    """The analytic demonstration: a minimum-jerk turn along the geodesic from START by TURN."""
    return START * Rotation.from_rotvec(np.outer(min_jerk(t / duration), TURN))


def task_demo(t: np.ndarray, duration: float) -> pd.DataFrame:
    rot = geodesic(t, duration)
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    euler = np.unwrap(rot.as_euler("xyz"), axis=0)
    s = min_jerk(t / duration)
    cols = {"x": 0.4 + 0.05 * s, "y": np.full_like(t, -0.1), "z": 0.3 - 0.05 * s}
    cols |= {k: q[:, i] for i, k in enumerate(("qw", "qx", "qy", "qz"))}
    cols |= {k: euler[:, i] for i, k in enumerate(("rx", "ry", "rz"))}
    return pd.DataFrame({"t": t, **cols})


@pytest.mark.parametrize("clock", ["125 Hz", "jitter"])
def test_task_demo_at_another_rate_reproduces(tmp_path, clock):
    duration = 2.0
    t = np.arange(0.0, duration + 1e-9, 0.008)
    if clock == "jitter":  # a 100 Hz clock with +-3 ms jitter
        t = np.arange(0.0, duration + 1e-9, 0.01)
        t[1:-1] += np.random.default_rng(0).uniform(-0.003, 0.003, len(t) - 2)
    demo = task_demo(t, duration)
    demo.to_csv(tmp_path / "demo.csv", index=False, float_format="%.17g")
    run = CliRunner().invoke
    args = [
        "fit",
        "--space",
        "task",
        str(tmp_path / "demo.csv"),
        "--out",
        str(tmp_path / "m.json"),
        "--no-plots",
    ]
    r = run(cli, args, catch_exceptions=False)
    assert r.exit_code == 0, r.stderr
    end = demo.iloc[-1]
    goal = ",".join(repr(float(end[c])) for c in ("x", "y", "z", "qw", "qx", "qy", "qz"))
    args = ["generate", str(tmp_path / "m.json"), "--goal", goal, "--out", str(tmp_path / "g"), "--no-plots"]
    r = run(cli, args, catch_exceptions=False)
    assert r.exit_code == 0, r.stderr
    out = pd.read_csv(tmp_path / "g" / "trajectory.csv")
    assert out["t"].iloc[-1] <= 1.1 * duration
    inside = out["t"].to_numpy() <= duration
    got = Rotation.from_quat(out.loc[inside, ["qx", "qy", "qz", "qw"]].to_numpy())
    error = (geodesic(out.loc[inside, "t"].to_numpy(), duration).inv() * got).magnitude()
    assert error.max() <= 1e-4  # measured 1.2e-5 (125 Hz) and 1.7e-5 rad (jitter)


@pytest.mark.parametrize("space", ["raw", "task", "joint"])
def test_nanosecond_timestamps_are_refused_in_one_line(tmp_path, space):
    if space == "joint":
        demo = pd.read_csv(DEMOS[0])
    else:
        demo = task_demo(np.arange(0.0, 2.0 + 1e-9, 0.01), 2.0)
        if space == "raw":
            demo = demo[["t", "x", "y"]]
    demo["t"] = (demo["t"] * 1e9).round().astype("int64")
    bad = tmp_path / "demo_ns.csv"
    demo.to_csv(bad, index=False, float_format="%.17g")
    args = ["fit", "--space", space, str(bad), "--out", str(tmp_path / "m.json"), "--no-plots"]
    r = CliRunner().invoke(cli, args, catch_exceptions=False)
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == 1 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: {bad}:t: ") and "nanoseconds" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo_ns.csv"]


@pytest.mark.parametrize("space", ["task", "joint"])
def test_millisecond_timestamps_of_a_short_robot_demo_are_refused(tmp_path, space):
    # 3 s in ms spans 3000 "s", under the hour: what gives it away is one sample every 8 or 10 "s"
    demo = pd.read_csv(DEMOS[0]) if space == "joint" else task_demo(np.arange(0.0, 3.0 + 1e-9, 0.01), 3.0)
    demo = demo[demo["t"] <= 3.0].copy()
    demo["t"] = demo["t"] * 1e3
    bad = tmp_path / "demo_ms.csv"
    demo.to_csv(bad, index=False, float_format="%.17g")
    args = ["fit", "--space", space, str(bad), "--out", str(tmp_path / "m.json"), "--no-plots"]
    r = CliRunner().invoke(cli, args, catch_exceptions=False)
    step = {"joint": 8, "task": 10}[space]  # the fixtures' 125 Hz, the task demo's 100 Hz
    assert r.exit_code == 1, r.stderr
    assert r.stderr.strip().startswith(f"error: {bad}:t: one sample every {step} s")
    assert "milliseconds? divide by 1e3" in r.stderr
