"""RTDE driver, execute and record over the real ur_rtde 1.6.5 against the UR controller emulator.

Each test starts its own emulator on its own loopback address (tests/emulator.py). The trajectories are a
short straight insertion (tool down, 10 mm above the rim to 20 mm below it, the tare clear of the block), so
each run takes a few seconds of real time: the emulator's clock is the wall clock, as a controller's is.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from helpers.emulator import emulator, opt
from helpers.gendirs import write_generate_dir

from dmpctl.control.loop import Safety, execute
from dmpctl.control.plan import JointTrajectory, Plan
from dmpctl.control.strategies.positional import Positional
from dmpctl.drivers.rtde import RobotConnectionError, RTDEDriver
from dmpctl.drivers.wrench import CB3_WARNING
from dmpctl.errors import DmpctlError
from dmpctl.robot.ik import ik, ik_path
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import TOOL_DOWN
from dmpctl.sim.scene import Q_REF
from dmpctl.stages.execute_rtde import execute_rtde

pytest.importorskip("rtde_control")

RIM = np.array([0.0, -0.45, 0.05])
#: the test trajectories end 20 mm below the rim: the task's insertion depth (execute --insert-depth)
DEPTH = 0.02


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


#: The insertion's duration [s]: 30 mm in 1.2 s, 33 mm/s where the peg meets the rim (smoothstep in time).
T_INSERT = 1.2


def insertion(
    robot: RobotModel, rim: np.ndarray, z_from=0.01, z_to=-0.02, T=T_INSERT
) -> tuple[np.ndarray, ...]:
    """(t, Q, Qd) at 100 Hz: the peg tip straight down over ``rim``, smoothstep in time."""
    t = np.arange(int(round(T / 0.01)) + 1) * 0.01
    s = t / T
    s = 3 * s**2 - 2 * s**3
    P = rim + np.outer(z_from + (z_to - z_from) * s, [0.0, 0.0, 1.0])
    Q = ik_path(robot, P, TOOL_DOWN, ik(robot, P[0], TOOL_DOWN, Q_REF))  # on Q_REF's branch
    return t, Q, np.gradient(Q, t, axis=0)


@pytest.fixture(scope="module")
def gen_dir(tmp_path_factory, robot):
    t, Q, Qd = insertion(robot, RIM)
    path = write_generate_dir(tmp_path_factory.mktemp("gen"), {1: (t, Q, Qd), 2: (t, Q, Qd)})
    # the holes' planned positions, as generate writes them
    m = json.loads((path / "manifest.json").read_text())
    for e in m["trajectories"]:
        e.update(
            {
                "x": float(RIM[0]),
                "y": float(RIM[1]),
                "z": float(RIM[2] - 0.02),
                "radius_mm": 0.0,
                "angle_deg": 0.0,
            }
        )
    (path / "manifest.json").write_text(json.dumps(m))
    return path


@pytest.mark.realtime
@pytest.mark.parametrize("eseries", [False, True], ids=["cb3", "e-series"])
def test_driver_connects_reads_and_streams_at_the_controller_rate(robot, eseries):
    """The CB3 with its receive stream 0.1 s behind (a busy host): the loop's tare, right after the driver's
    zeroFtSensor at connect, must not take the offset the controller has just removed for the sensor's."""
    t, Q, Qd = insertion(robot, RIM)
    warnings: list[str] = []
    faults = ["--eseries"] if eseries else ["--receive-lag", "0.1"]
    with (
        emulator(opt("q0", Q[0]), opt("hole", RIM), "--force-noise", "0", *faults) as emu,
        RTDEDriver(emu.host, warn=warnings.append) as drv,
    ):
        # the PolyScope version names the controller: 5.x a 500 Hz e-series, 3.x a 125 Hz CB3
        assert drv.period == pytest.approx(0.002 if eseries else 0.008)
        assert drv.info.version.startswith("5." if eseries else "3.")
        assert warnings == ([] if eseries else [CB3_WARNING])  # rtde on a CB3 is the joint-current estimate
        np.testing.assert_allclose(drv.joint_positions(), Q[0], atol=1e-12)

        def depth(state):  # FK against the rim: the emulator's arm follows the nominal kinematics
            return float(RIM[2] - robot.fk(state.q)[0][2]), 0.0, 0.0

        # a noise-free emulated sensor repeats itself: the freeze detector needs a live sensor's noise
        log = execute(
            drv, Plan(1, JointTrajectory(t, Q, Qd)), Positional(), robot, Safety(freeze_samples=0), depth
        )
        assert log.outcome == "completed", log.reason
        # one servoJ per controller cycle under the 100 Hz loop: the arm ends at the goal (the lag settled)
        np.testing.assert_allclose(drv.joint_positions(), Q[-1], atol=1e-5)
        # the peg went 20 mm into the hole (FK depth against the rim) and never touched: no force
        assert log.depth[-1] == pytest.approx(0.02, abs=1e-4)
        assert log.peak_force < 0.01


def test_unreachable_controller_is_one_line():
    with pytest.raises(RobotConnectionError) as info:
        RTDEDriver("127.3.2.1")
    msg = str(info.value)
    assert "\n" not in msg and "127.3.2.1" in msg


@pytest.mark.realtime
def test_not_in_remote_control_is_refused_before_anything_moves():
    with emulator("--eseries", "--local-control") as emu, pytest.raises(RobotConnectionError) as info:
        RTDEDriver(emu.host)
    assert "not in remote control" in str(info.value)
    assert not any("program started" in line for line in emu.lines)


@pytest.mark.realtime
@pytest.mark.parametrize("strategy", ["positional"])  # hybrid: test_rtde_cli.py, through the CLI
def test_execute_with_approach_logs_each_hole(gen_dir, tmp_path, robot, strategy):
    """With the receive interface's stream 0.1 s behind the control interface's (a busy host): after the
    approach's moveJ the loop starts from the joints at the start, not from the move's end."""
    q_away = insertion(robot, RIM)[1][0] + np.array([0.05, -0.05, 0.05, 0.05, 0.0, 0.1])
    out = tmp_path / "runs"
    with emulator(opt("q0", q_away), opt("hole", RIM), "--receive-lag", "0.1") as emu:
        rows = execute_rtde(
            gen_dir, emu.host, out, strategy=strategy, approach=True, holes=[1], task_depth_m=DEPTH
        )
    (row,) = rows
    assert row["outcome"] == "completed"
    doc = json.loads((out / strategy / "hole_1.json").read_text())
    assert doc["strategy"] == strategy and doc["settings"]["driver"] == "rtde"
    assert doc["success"] and doc["final_depth_m"] == pytest.approx(0.02, abs=5e-4)
    log = np.loadtxt(out / strategy / "hole_1.csv", delimiter=",", skiprows=1)
    assert log.shape[0] > 10 + 100 * T_INSERT + 140  # tare + the insertion + the 1.5 s settle at 100 Hz


@pytest.mark.realtime
def test_execute_refuses_a_start_off_the_trajectory_without_approach(gen_dir, tmp_path, robot):
    q_away = insertion(robot, RIM)[1][0] + np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    with emulator(opt("q0", q_away)) as emu, pytest.raises(DmpctlError, match="start"):
        execute_rtde(gen_dir, emu.host, tmp_path / "runs", holes=[1], task_depth_m=DEPTH)
    doc = json.loads((tmp_path / "runs" / "positional" / "hole_1.json").read_text())
    assert doc["stop"] == "start_pose" and not doc["success"]


@pytest.mark.realtime
def test_hybrid_inserts_where_positional_stops_at_the_force_limit(gen_dir, tmp_path, robot):
    """The hole 1.3 mm off the plan (beyond the 0.9 mm clearance, on the 1 mm chamfer): position control
    presses on the chamfer until the loop's force guard stops it; hybrid control slides along the chamfer's
    push into the hole. The emulator's contact model and the real ur_rtde are between them and the loop."""
    from dmpctl.drivers.rtde import RobotFault

    true_rim = RIM + np.array([0.0013 / np.sqrt(2), 0.0013 / np.sqrt(2), 0.0])
    start = insertion(robot, RIM)[1][0]
    with emulator(opt("q0", start), opt("hole", true_rim)) as emu, pytest.raises(RobotFault, match="force"):
        execute_rtde(
            gen_dir, emu.host, tmp_path / "pos", strategy="positional", holes=[1], task_depth_m=DEPTH
        )
    doc = json.loads((tmp_path / "pos" / "positional" / "hole_1.json").read_text())
    assert doc["reason"] == "force_limit"
    with emulator(opt("q0", start), opt("hole", true_rim)) as emu:
        (row,) = execute_rtde(
            gen_dir, emu.host, tmp_path / "hyb", strategy="hybrid", holes=[1], task_depth_m=DEPTH
        )
    assert row["outcome"] == "completed"
    tip_log = np.loadtxt(tmp_path / "hyb" / "hybrid" / "hole_1.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "hyb" / "hybrid" / "hole_1.csv").read_text().splitlines()[0].split(",")
    q_end = tip_log[-1, [header.index(f"q_meas_{j}") for j in robot.joint_names]]
    tip = robot.fk(q_end)[0]
    # the peg ended in the true hole (within the clearance of its axis), 20 mm below the rim
    assert np.hypot(*(tip[:2] - true_rim[:2])) <= 0.0009 + 1e-6
    assert true_rim[2] - tip[2] == pytest.approx(0.02, abs=1e-3)


@pytest.mark.realtime
def test_search_finds_a_hole_beyond_the_chamfer_over_rtde(tmp_path, robot):
    """3 mm off the plan (beyond clearance + chamfer, 1.9 mm): the peg lands on the flat top, where no force
    points to the hole. Position control presses until the force guard stops it; the search strategy
    detects the contact, spirals over the surface, drops into the hole and inserts, and then leaves it
    straight up. A slower descent (17 mm/s where the search's slow-down begins, 4 mm above the rim, against
    the other tests' 30 mm/s): contact detection stops the trajectory's time index, and at their speed that
    step would exceed the joint acceleration limit the loop enforces."""
    from dmpctl.drivers.rtde import RobotFault

    t, Q, Qd = insertion(robot, RIM, T=2.2)
    gen = (
        write_generate_dir(tmp_path / "gen", {1: (t, Q, Qd)}) if (tmp_path / "gen").mkdir() is None else None
    )
    m = json.loads((gen / "manifest.json").read_text())
    m["trajectories"][0].update({"x": float(RIM[0]), "y": float(RIM[1]), "z": float(RIM[2] - 0.02)})
    (gen / "manifest.json").write_text(json.dumps(m))
    true_rim = RIM + np.array([0.003, 0.0, 0.0])
    with emulator(opt("q0", Q[0]), opt("hole", true_rim)) as emu, pytest.raises(RobotFault, match="force"):
        execute_rtde(gen, emu.host, tmp_path / "pos", strategy="positional", holes=[1], task_depth_m=DEPTH)
    with emulator(opt("q0", Q[0]), opt("hole", true_rim)) as emu:
        (row,) = execute_rtde(
            gen, emu.host, tmp_path / "search", strategy="search", holes=[1], task_depth_m=DEPTH
        )
    assert row["outcome"] == "completed" and row["success"]
    csv = tmp_path / "search" / "search" / "hole_1.csv"
    header = csv.read_text().splitlines()[0].split(",")
    last = np.loadtxt(csv, delimiter=",", skiprows=1)[-1]
    tip = robot.fk(last[[header.index(f"q_meas_{j}") for j in robot.joint_names]])[0]
    assert np.hypot(*(tip[:2] - true_rim[:2])) <= 0.0009 + 1e-6  # in the true hole
    assert true_rim[2] - tip[2] > 0.018


def _tip_at_end(csv, robot: RobotModel) -> np.ndarray:
    header = csv.read_text().splitlines()[0].split(",")
    last = np.loadtxt(csv, delimiter=",", skiprows=1)[-1]
    return robot.fk(last[[header.index(f"q_meas_{j}") for j in robot.joint_names]])[0]


@pytest.mark.realtime
def test_ilc_learns_the_hole_and_position_control_replays_what_it_learned(gen_dir, tmp_path, robot):
    """The hole 1.5 mm off the plan, on the chamfer, where position control stops at the force limit (as in the
    test above, at 1.3 mm). ILC over RTDE: three attempts, the robot back at the start between them (straight
    up, moveJ), one log each; every attempt inserts and the learning error falls. The learned trajectory, a
    generate directory, replayed by position control goes into the true hole without pressing on the chamfer.
    (The learning gives up the rest of the offset once an attempt meets no chamfer any more: the learned end
    lies inside the clearance, not on the axis.)"""
    from dmpctl.io.generated import read_manifest
    from dmpctl.stages.evaluate import evaluate

    true_rim = RIM + np.array([0.0015 / np.sqrt(2), 0.0015 / np.sqrt(2), 0.0])
    start = insertion(robot, RIM)[1][0]
    out = tmp_path / "ilc"
    with emulator(opt("q0", start), opt("hole", true_rim)) as emu:
        rows = execute_rtde(
            gen_dir, emu.host, out, strategy="ilc", holes=[1], iterations=3, task_depth_m=DEPTH
        )
        # the learned trajectory replayed on the same controller, where the last retreat left the robot
        learned = out / "ilc" / "learned"
        (replayed,) = execute_rtde(
            learned, emu.host, tmp_path / "replay", strategy="positional", task_depth_m=DEPTH
        )
    assert [(r["strategy"], r["success"]) for r in rows] == [("ilc", True)] * 3
    docs = [json.loads((out / "ilc" / f"hole_1_it{k}.json").read_text()) for k in (1, 2, 3)]
    assert [d["iteration"] for d in docs] == [1, 2, 3]
    for k in (1, 2, 3):  # every attempt began at the trajectory's start, where the retreat left the robot
        first = np.loadtxt(out / "ilc" / f"hole_1_it{k}.csv", delimiter=",", skiprows=1, max_rows=1)
        header = (out / "ilc" / f"hole_1_it{k}.csv").read_text().splitlines()[0].split(",")
        np.testing.assert_allclose(
            first[[header.index(f"q_meas_{j}") for j in robot.joint_names]], start, atol=1e-3
        )
    errors = [d["strategy_result"]["learning"]["error_mm"] for d in docs]
    assert errors[-1] < 0.5 * errors[0], errors  # convergence, measured
    assert docs[0]["criteria"]["demonstrated_depth_m"] == DEPTH and docs[0]["settings"]["iterations"] == 3
    summary = evaluate([out], tmp_path / "report", plots=False)
    assert [c["iteration"] for c in summary["convergence"]["ilc"]] == [1, 2, 3]

    assert [e["hole_id"] for e in read_manifest(learned)["trajectories"]] == [1]
    assert replayed["success"] and replayed["peak_force_n"] < 5.0, (
        replayed
    )  # in without pressing on the chamfer
    tip = _tip_at_end(tmp_path / "replay" / "positional" / "hole_1.csv", robot)
    assert np.hypot(*(tip[:2] - true_rim[:2])) <= 0.0009  # in the true hole, within its clearance


# A command whose ur_rtde call was abandoned after its timeout (the controller died and servoStop waits for it)
# must end without finalizing the interpreter, which would destroy the interfaces under the running C++ call:
# a fresh-clone CI run saw exit -11 (SIGSEGV) after test_rtde_cli's controller kill. A sleeping call stands
# in for the stuck one; an atexit handler shows whether the interpreter was finalized.
_ABANDONED = (
    "import atexit, sys, time\n"
    "import dmpctl.drivers.rtde as rtde\n"
    "import dmpctl.stages.generate as stage\n"
    "from dmpctl.cli import main\n"
    "from dmpctl.errors import DmpctlError\n"
    "atexit.register(lambda: print('finalized', file=sys.stderr))\n"
    "call_s = float(sys.argv[1])\n"
    "def lost(*args, **kwargs):\n"
    "    rtde._bounded(lambda: time.sleep(call_s), 0.05)\n"
    "    raise DmpctlError('lost the connection to the UR')\n"
    "stage.generate = lost\n"
    "sys.argv = ['dmpctl', 'generate', sys.argv[2], '--out', sys.argv[3]]\n"
    "main()\n"
)


@pytest.mark.parametrize(("call_s", "finalized"), [(60.0, False), (0.0, True)])
def test_an_abandoned_ur_rtde_call_ends_the_process_without_finalizing(tmp_path, call_s, finalized):
    model = tmp_path / "model.json"
    model.write_text("{}")
    proc = subprocess.run([sys.executable, "-c", _ABANDONED, str(call_s), str(model), str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=30)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and lines[0] == "error: lost the connection to the UR", proc.stderr
    assert ("finalized" in lines) is finalized  # a finished call: the ordinary exit
