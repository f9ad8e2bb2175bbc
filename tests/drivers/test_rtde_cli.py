"""The robot path as a user runs it: dmpctl record/execute over the real ur_rtde against the UR emulator.

Section 3 of the issue: a controller killed mid-run, a stalled RTDE stream, a protective stop, a robot not
in remote control: exit 1, one ``error:`` line naming the cause, no traceback, the finished holes' logs kept,
``execute --resume`` continues after them.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers.emulator import emulator, opt
from helpers.gendirs import write_generate_dir

from dmpctl.robot.ik import ik, ik_path
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import TOOL_DOWN
from dmpctl.sim.scene import Q_REF

pytest.importorskip("rtde_control")

RIM = np.array([0.02, -0.45, 0.05])
#: the test trajectories end 20 mm below the rim: the task's insertion depth
DEPTH = ("--insert-depth", "20")
DMPCTL = str(Path(sys.executable).with_name("dmpctl"))  # the console script of this environment


def run(*args: object) -> tuple[int, str, str]:
    """dmpctl as a user runs it: its own process (a controller that vanished can leave ur_rtde threads
    waiting inside the library; they end with the process, as they do for a user)."""
    # faulthandler: a crash in the C++ library prints every thread's Python stack to the captured stderr
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}
    proc = subprocess.run([DMPCTL, *map(str, args)], capture_output=True, text=True, timeout=180,
                          stdin=subprocess.DEVNULL, env=env)  # fmt: skip
    return proc.returncode, proc.stdout, proc.stderr


#: What dmpctl itself prints on stderr during a run; anything else on the console is a library's (ur_rtde's
#: C++ lines go to the run's ur_rtde.log, dmpctl.drivers.console).
DMPCTL_LINE = re.compile(
    r"^(error: |warning: |hole \d+ \((positional|hybrid|search|ilc)\)|hybrid: |interrupted)"
)


def one_error_line(err: str, *needles: str) -> str:
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, err
    assert all(DMPCTL_LINE.match(line) for line in err.splitlines()), err
    # a stop the controller did not confirm is said in the fault's line (or, the connection gone, not at all)
    assert not re.search(r"^warning: (servoStop|stopScript)", err, re.M), err
    for needle in needles:
        assert needle in errors[0], errors[0]
    return errors[0]


@pytest.fixture(scope="module")
def gen(tmp_path_factory) -> Path:
    """Two holes, each a 0.9 s straight insertion (10 mm above the rim to 20 mm below)."""
    robot = RobotModel.load()
    t = np.arange(91) * 0.01
    s = t / t[-1]
    s = 3 * s**2 - 2 * s**3
    P = RIM + np.outer(0.01 - 0.03 * s, [0.0, 0.0, 1.0])
    Q = ik_path(robot, P, TOOL_DOWN, ik(robot, P[0], TOOL_DOWN, Q_REF))  # on Q_REF's branch
    path = write_generate_dir(tmp_path_factory.mktemp("gen"), {1: (t, Q, np.gradient(Q, t, axis=0))} | {
        2: (t, Q, np.gradient(Q, t, axis=0))})  # fmt: skip
    m = json.loads((path / "manifest.json").read_text())
    for e in m["trajectories"]:
        e.update({"x": float(RIM[0]), "y": float(RIM[1]), "z": float(RIM[2] - 0.02)})
    (path / "manifest.json").write_text(json.dumps(m))
    return path


def start_q(gen: Path) -> np.ndarray:
    df = pd.read_csv(gen / "hole_1.csv")
    return df.iloc[0, 1:7].to_numpy(dtype=float)


@pytest.mark.realtime
def test_record_duration_then_convert_reads_the_emulated_motion(tmp_path):
    bags, task = tmp_path / "bags", tmp_path / "task"
    q0 = np.array([0.3, -1.4, 1.5, -1.67, -1.5708, 0.2])
    with emulator(opt("q0", q0)) as emu:
        code, out, err = run("record", "--rtde", emu.host, "--demos", "1", "--duration", "2", "--out", bags)
    assert code == 0, err
    # every controller package is in the bag (record's own RTDE stream), so convert's default gap limit holds
    code, _, err = run("convert", bags / "demo_001", "--out", task)
    assert code == 0, err
    (csv,) = sorted(task.glob("*.csv"))
    df = pd.read_csv(csv)
    assert df["t"].iloc[-1] == pytest.approx(2.0, abs=0.15)  # ≈ 2 s of motion, idle trimmed
    # the emulated hand swings only the pan joint: the tool point turns about the base z axis
    r = np.hypot(df["x"], df["y"])
    assert np.ptp(r) < 1e-6 and np.ptp(df["z"]) < 1e-6
    # the angle about base z from the emulator's start pose follows the hand's law
    # q_pan = q0 + A/2 (1 - cos 2 pi (t + t_start) / P), A = 0.2 rad, P = 4 s, for one unknown t_start (the
    # recording begins a little after free drive does)
    p0 = RobotModel.load().fk(q0)[0]
    angle = np.unwrap(np.arctan2(df["y"], df["x"]) - np.arctan2(p0[1], p0[0]))
    t = df["t"].to_numpy()
    starts = np.linspace(0.0, 1.0, 2001)
    law = 0.1 * (1.0 - np.cos(2 * np.pi * (t[None, :] + starts[:, None]) / 4.0))
    residual = np.abs(law - angle[None, :]).max(axis=1)
    assert residual.min() < 1e-4, residual.min()


@pytest.mark.realtime
@pytest.mark.parametrize("strategy", ["hybrid"])
def test_execute_cli_runs_a_strategy_and_logs_it(gen, tmp_path, strategy):
    runs = tmp_path / "runs"
    away = start_q(gen) + np.array([0.03, -0.03, 0.03, 0.0, 0.0, 0.05])
    with emulator(opt("q0", away), opt("hole", RIM)) as emu:
        code, out, err = run("execute", gen, "--driver", "rtde", "--host", emu.host, "--strategy", strategy,
                             "--holes", "1", "--approach", "--out", runs, "--json", *DEPTH)  # fmt: skip
    assert code == 0, err
    doc = json.loads((runs / strategy / "hole_1.json").read_text())
    assert doc["strategy"] == strategy and doc["outcome"] == "completed"
    assert json.loads(out)["results"][0]["strategy"] == strategy
    # the rim estimated --insert-depth above the planned goal; inserted = the tip >= 11 mm below it (by FK)
    assert (
        doc["hole"]["rim_nominal"][2] == pytest.approx(RIM[2]) and doc["settings"]["insert_depth_m"] == 0.02
    )
    assert doc["criteria"]["min_depth_m"] == pytest.approx(0.011) and doc["criteria"]["max_lateral_m"] is None
    assert doc["success"] and doc["final_depth_m"] == pytest.approx(0.02, abs=5e-4)
    log = np.loadtxt(runs / strategy / "hole_1.csv", delimiter=",", skiprows=1)
    assert log.shape[0] > 10 + 90 + 140  # tare + the 0.9 s trajectory + the 1.5 s settle at 100 Hz


def test_the_insertion_depth_default_and_a_task_too_shallow_to_judge(gen):
    from dmpctl.commands.run import TASK_DEPTH_MM
    from dmpctl.scenario import DEFAULT_TASK_DEPTH

    assert 1000 * DEFAULT_TASK_DEPTH == TASK_DEPTH_MM  # --help's number is the scenario's (30 mm)
    code, _, err = run("execute", gen, "--driver", "rtde", "--dry-run", "--insert-depth", "8")
    assert code == 1
    one_error_line(err, "--insert-depth 8 mm", "11 mm below the rim")


def _execute_in_thread(gen: Path, host: str, runs: Path, *extra: str) -> dict:
    box: dict = {}

    def target() -> None:
        box["result"] = run("execute", gen, "--driver", "rtde", "--host", host, "--holes", "1,2", "--out", runs,
                            "--strategy", "positional", *DEPTH, *extra)  # fmt: skip

    th = threading.Thread(target=target, daemon=True)
    th.start()
    box["thread"] = th
    return box


@pytest.mark.realtime
def test_controller_killed_mid_run_then_resume(gen, tmp_path):
    runs = tmp_path / "runs"
    host = None
    with emulator(opt("q0", start_q(gen)), opt("hole", RIM)) as emu:
        host = emu.host
        box = _execute_in_thread(gen, host, runs)
        for _ in range(2):  # servo mode entered by hole 1 (and its way back out), then by hole 2
            emu.wait_for("servoj streaming", 30)
        assert (runs / "positional" / "hole_1.json").exists()
        time.sleep(0.3)
        emu.kill()
        box["thread"].join(60)
    code, out, err = box["result"]
    assert code == 1 and out == ""  # ur_rtde's "Reconnecting..." (its stdout) included
    one_error_line(err, "hole 2", "lost the connection", "(ur_rtde: End of file)", "1 log(s) kept", "--resume",
                   f"ur_rtde's messages in {runs / 'ur_rtde.log'}")  # fmt: skip
    library = (runs / "ur_rtde.log").read_text()
    # its "Reconnecting..." (stdout) comes a moment later than the disconnect; on a loaded host the run may end
    # first, so either of its reconnect lines counts
    assert "RTDEControlInterface" in library and "reconnecting..." in library.lower(), library
    assert (runs / "positional" / "hole_1.json").exists()
    assert not (runs / "positional" / "hole_2.json").exists()
    first = (runs / "positional" / "hole_1.json").read_bytes()
    # a new controller at the same address: --resume runs hole 2 only
    with emulator(opt("q0", start_q(gen)), opt("hole", RIM), host=host):
        code, _, err = run("execute", gen, "--driver", "rtde", "--host", host, "--holes", "1,2", "--out", runs,
                           "--strategy", "positional", "--resume", *DEPTH)  # fmt: skip
    assert code == 0, err
    assert (runs / "positional" / "hole_1.json").read_bytes() == first
    assert "hole 1 (positional): already logged" in err
    assert (runs / "positional" / "hole_2.json").exists()


@pytest.mark.realtime
def test_debug_shows_the_library_lines_on_the_console(gen, tmp_path):
    """dmpctl --debug: ur_rtde's own lines on stderr (prefixed), as well as in the run's log."""
    runs = tmp_path / "runs"
    with emulator(opt("q0", start_q(gen)), opt("hole", RIM)) as emu:
        box = {}

        def target() -> None:
            box["result"] = run("--debug", "execute", gen, "--driver", "rtde", "--host", emu.host, "--holes", "1",
                                "--out", runs, "--strategy", "positional", *DEPTH)  # fmt: skip

        th = threading.Thread(target=target, daemon=True)
        th.start()
        emu.wait_for("servoj streaming", 30)
        time.sleep(0.3)
        emu.kill()
        th.join(60)
    code, _, err = box["result"]
    assert code == 1
    shown = [line for line in err.splitlines() if line.startswith("ur_rtde: ")]
    assert any("RTDEControlInterface" in line for line in shown), err
    assert all(line.removeprefix("ur_rtde: ") in (runs / "ur_rtde.log").read_text() for line in shown)


@pytest.mark.realtime
def test_stalled_stream_stops_and_exits_1(gen, tmp_path):
    runs = tmp_path / "runs"
    with emulator(opt("q0", start_q(gen)), opt("hole", RIM), "--stall-after", "0.5") as emu:
        code, _, err = run(
            "execute", gen, "--driver", "rtde", "--host", emu.host, "--holes", "1", "--out", runs
        )
        emu.wait_for("event stall")
    assert code == 1
    one_error_line(err, "hole 1", "stalled")
    assert not (runs / "positional" / "hole_1.json").exists()  # unfinished: no log, --resume will redo it


@pytest.mark.realtime
@pytest.mark.parametrize("receive_lag", ["0", "0.1"])
def test_protective_stop_raised_by_the_controller(gen, tmp_path, receive_lag):
    """Also when the receive interface sees the stop 0.1 s after the control interface sees its script
    stopped (a busy host): the cause is the protective stop, not "the control script stopped"."""
    runs = tmp_path / "runs"
    with emulator(opt("q0", start_q(gen)), opt("hole", RIM), "--protective-stop-after", "0.5",
                  "--receive-lag", receive_lag) as emu:  # fmt: skip
        code, _, err = run(
            "execute", gen, "--driver", "rtde", "--host", emu.host, "--holes", "1,2", "--out", runs
        )
        emu.wait_for("protective stop: fault injection")
    assert code == 1
    one_error_line(err, "hole 1", "protective stop")
    doc = json.loads((runs / "positional" / "hole_1.json").read_text())  # the stop is this hole's result
    assert doc["reason"] == "protective_stop" and not doc["success"]
    assert not (runs / "positional" / "hole_2.json").exists()


@pytest.mark.realtime
def test_robot_not_in_remote_control(gen, tmp_path):
    with emulator("--eseries", "--local-control", opt("q0", start_q(gen))) as emu:
        code, _, err = run("execute", gen, "--driver", "rtde", "--host", emu.host, "--holes", "1", "--out",
                           tmp_path / "runs")  # fmt: skip
    assert code == 1
    one_error_line(err, "not in remote control")


@pytest.mark.realtime
@pytest.mark.parametrize("fault", ["unplug", "pause"])
def test_ft300_unplugged_or_silent_mid_run_stops_the_robot(gen, tmp_path, fault):
    """The USB adapter unplugged: the read fails, the robot stops in that tick, no log (a driver fault). The
    stream stopping with the port still there (the RS-485 cable pulled): the reading ages, and the loop's
    sensor watch stops the robot once it is older than five periods; the episode's log says so."""
    from dmpctl.control.loop import DEFAULT_MAX_WRENCH_AGE_S, STOP_DROPOUT
    from dmpctl.testing.ft300_pty import FakeFT300

    pytest.importorskip("serial")
    rng = np.random.default_rng(3)
    noise = np.array([0.1, 0.1, 0.1, 0.005, 0.005, 0.005])  # a live sensor's noise (N, N·m)
    runs = tmp_path / "runs"
    with (
        FakeFT300(lambda t: rng.normal(0.0, 1.0, 6) * noise) as ft,
        emulator(opt("q0", start_q(gen)), opt("hole", RIM)) as emu,
    ):
        box = {}

        def target() -> None:
            box["result"] = run("execute", gen, "--driver", "rtde", "--host", emu.host, "--holes", "1",
                                "--strategy", "hybrid", "--wrench", f"ft300:{ft.path}", "--out", runs)  # fmt: skip

        th = threading.Thread(target=target, daemon=True)
        th.start()
        emu.wait_for("servoj streaming", 30)
        time.sleep(0.3)
        ft.unplug() if fault == "unplug" else ft.pause()
        th.join(60)
        emu.wait_for("program stopped: stopScript", 10)  # servoStop, then stopScript reached the controller
    code, _, err = box["result"]
    assert code == 1
    if fault == "unplug":
        one_error_line(err, "hole 1 (hybrid)", "FT300", "stopped answering")
        assert not (runs / "hybrid" / "hole_1.json").exists()
    else:
        one_error_line(err, "hole 1 (hybrid)", "the force sensor stopped sending")
        doc = json.loads((runs / "hybrid" / "hole_1.json").read_text())
        assert doc["stop"] == STOP_DROPOUT and not doc["success"]
        assert f"allowed {1000 * DEFAULT_MAX_WRENCH_AGE_S:.0f} ms" in doc["detail"]


def test_dry_run_connects_nothing_and_writes_nothing(gen, tmp_path):
    code, out, err = run("execute", gen, "--driver", "rtde", "--dry-run", "--strategy", "hybrid", "--json")
    assert code == 0, err
    rows = json.loads(out)["results"]
    assert [(r["hole_id"], r["status"]) for r in rows] == [(1, "dry-run"), (2, "dry-run")]
    assert not list(tmp_path.iterdir())
