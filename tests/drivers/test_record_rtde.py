"""record --rtde over the real ur_rtde against the emulator: bag contents, Enter, Ctrl-C, sessions."""

from __future__ import annotations

import _thread
import contextlib
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.emulator import emulator
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from dmpctl.errors import DmpctlError
from dmpctl.scenario import UR_JOINTS
from dmpctl.stages.record_rtde import FT300_FRAME, FT300_TOPIC, JOINT_TOPIC, WRENCH_TOPIC, record_rtde
from dmpctl.testing.ft300_pty import FakeFT300

pytest.importorskip("rtde_control")


def _read(bag, wrench_topic=WRENCH_TOPIC):
    out = {JOINT_TOPIC: [], wrench_topic: []}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            out[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    return out


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.realtime
def test_bag_holds_controller_samples_in_the_drivers_conventions(tmp_path):
    with emulator() as emu:
        (bag,) = record_rtde(emu.host, tmp_path, input_fn=lambda _p: "", duration_s=0.5)
    msgs = _read(bag)
    joints, wrenches = msgs[JOINT_TOPIC], msgs[WRENCH_TOPIC]
    # 0.5 s at 125 Hz: 63 packages, every one (the recorder's own RTDE stream, not ur_rtde's latest state)
    assert len(joints) == len(wrenches) == 63
    assert all(list(m.name) == sorted(UR_JOINTS) for m in joints)  # alphabetical, as the UR drivers publish
    stamps = np.array([_stamp(m) for m in joints])
    np.testing.assert_allclose(np.diff(stamps) / 8_000_000, 1.0, atol=1e-6)  # the controller's 8 ms cycles
    np.testing.assert_array_equal(stamps, [_stamp(m) for m in wrenches])
    assert {m.header.frame_id for m in wrenches} == {"base"}
    # free drive: the emulated hand moves the pan joint only
    order = [list(joints[0].name).index(n) for n in UR_JOINTS]
    q = np.array([np.asarray(m.position)[order] for m in joints])
    assert np.ptp(q[:, 0]) > 0.01 and np.ptp(q[:, 1:], axis=0).max() < 1e-12


@pytest.mark.realtime
def test_enter_ends_each_demo_and_a_new_session_appends(tmp_path):
    presses = threading.Semaphore(0)

    def enter_after_a_while(prompt: str) -> str:
        if prompt.startswith("Recording"):
            presses.acquire(timeout=0.4)  # hold the demonstration ~0.4 s, then "press Enter"
        return ""

    with emulator() as emu:
        bags = record_rtde(emu.host, tmp_path, demos=2, input_fn=enter_after_a_while)
        assert bags == [tmp_path / "demo_001", tmp_path / "demo_002"]
        assert all(len(_read(b)[JOINT_TOPIC]) >= 10 for b in bags)  # ~50 each
        more = record_rtde(emu.host, tmp_path, input_fn=lambda _p: "", duration_s=0.1)
    assert more == [tmp_path / "demo_003"]


@pytest.fixture
def sigint_raises():
    """Python's own SIGINT handler for the test: a process started in the background by a non-interactive
    shell (nohup, a CI runner's job) inherits SIGINT ignored, and then interrupt_main does nothing."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


@pytest.mark.realtime
def test_ctrl_c_mid_demo_keeps_a_finalised_bag(tmp_path, sigint_raises):
    def ctrl_c_later(prompt: str) -> str:
        if prompt.startswith("Recording"):
            threading.Timer(0.4, _thread.interrupt_main).start()
            threading.Event().wait(5)
        return ""

    with emulator() as emu:
        bags = record_rtde(emu.host, tmp_path, demos=3, input_fn=ctrl_c_later)
        emu.wait_for("program stopped: stopScript")  # the event line may reach us after record returns
    assert bags == [tmp_path / "demo_001"]  # the session ended with the interrupted demonstration
    assert len(_read(bags[0])[JOINT_TOPIC]) >= 10  # readable: the writer finalised it


def test_record_rejects_bad_arguments(tmp_path):
    with pytest.raises(DmpctlError, match="--demos"):
        record_rtde("127.0.0.1", tmp_path, demos=0)
    with pytest.raises(DmpctlError, match="--duration"):
        record_rtde("127.0.0.1", tmp_path, duration_s=-1.0)
    with pytest.raises(DmpctlError, match=r"--wrench must be rtde or ft300:DEVICE .* got 'ft300:'"):
        record_rtde("127.0.0.1", tmp_path, wrench="ft300:")  # before anything is connected
    from helpers.cli import run_cli

    code, _, err = run_cli("record", "--sim", "--wrench", "ft300:/dev/ttyUSB0", "--out", tmp_path / "x")
    assert code == 2 and "--wrench applies to --rtde" in err


# --- every package, whatever the host's load (issue 21 item 2) ----------------------------------------------
@contextlib.contextmanager
def cpu_load(n: int = 2):
    """``n`` processes spinning on the CPU (the host's two cores busy) for as long as the block runs."""
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        time.sleep(0.2)
        yield
    finally:
        for p in burners:
            p.kill()
            p.wait(10)


@pytest.mark.realtime
@pytest.mark.parametrize("eseries", [False, True], ids=["cb3-125hz", "eseries-500hz"])
def test_every_controller_package_is_recorded_on_a_loaded_host(tmp_path, eseries):
    """Two spinning processes on the host's cores, 2 s demonstrations: the bag holds every package the
    controller sent (consecutive controller cycles, none missing) and convert reports 0 gaps. Polling
    ur_rtde's latest state from Python kept 236 of 250 (CB3) and 579 of 999 (e-series) under this load."""
    from dmpctl.robot.model import RobotModel
    from dmpctl.stages.convert import convert

    period, duration = (0.002, 2.0) if eseries else (0.008, 2.0)
    with emulator(*(["--eseries"] if eseries else [])) as emu, cpu_load():
        (bag,) = record_rtde(emu.host, tmp_path / "bags", input_fn=lambda _p: "", duration_s=duration)
    joints = _read(bag)[JOINT_TOPIC]
    steps = np.diff([_stamp(m) for m in joints]) * 1e-9 / period
    np.testing.assert_allclose(steps, 1.0, atol=1e-6)  # every cycle, none twice, none missing
    assert len(joints) == round(duration / period) + 1
    (row,) = convert([bag], tmp_path / "task", RobotModel.load())
    assert row["gaps"] == 0 and row["joint_rate_hz"] == pytest.approx(1 / period)


# --- the thesis's set-up: the FT300 on USB beside RTDE (issue 21 item 1) ------------------------------------
DMPCTL = str(Path(sys.executable).with_name("dmpctl"))  # the console script of this environment
OFFSET = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])  # the sensor's offset: what the tare takes away


def _sensor(t: float) -> np.ndarray:
    """The FT300's reading: its offset plus a 1 Hz, 4 N swing in z (the only thing the bag must show)."""
    return OFFSET + np.array([0.0, 0.0, 4.0 * np.sin(2 * np.pi * t), 0.0, 0.0, 0.0])


def _record_cli(*args: object) -> subprocess.Popen:
    return subprocess.Popen([DMPCTL, "record", *map(str, args)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def _one_second_into_the_first_demo(proc: subprocess.Popen) -> list[str]:
    """Read ``proc``'s stderr until the first demonstration starts recording, then wait 1 s; the lines read."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if "Recording demonstration 1/2" in line:
            break
    time.sleep(1.0)
    return lines


@pytest.mark.realtime
@pytest.mark.parametrize("eseries", [False, True], ids=["cb3-125hz", "eseries-500hz-loaded"])
def test_record_with_the_ft300_two_demos_on_one_clock(tmp_path, eseries):
    """The issue's goal: record --rtde HOST --wrench ft300:PTY --demos 2 --duration 3, the arm still at each
    start: two bags with the FT300's tared wrench in its own frame at 100 Hz beside every joint package,
    on one clock, and convert reads them with 0 gaps; at 500 Hz with the host's two cores loaded too."""
    from dmpctl.robot.model import RobotModel
    from dmpctl.stages.convert import convert

    pytest.importorskip("serial")
    period = 0.002 if eseries else 0.008
    load = cpu_load() if eseries else contextlib.nullcontext()
    with (
        FakeFT300(_sensor) as ft,
        emulator("--hand-amplitude", "0", *(["--eseries"] if eseries else [])) as emu,
        load,
    ):
        proc = _record_cli("--rtde", emu.host, "--wrench", f"ft300:{ft.path}", "--demos", 2, "--duration", 3,
                           "--out", tmp_path / "bags")  # fmt: skip
        out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "warning" not in err and "RTDE" not in err, err  # still arm: no tare warning; no library lines
    bags = sorted((tmp_path / "bags").glob("demo_*"))
    assert [b.name for b in bags] == ["demo_001", "demo_002"]
    for bag in bags:
        msgs = _read(bag, FT300_TOPIC)
        joints, wrenches = msgs[JOINT_TOPIC], msgs[FT300_TOPIC]
        assert len(joints) == round(3 / period) + 1  # every controller package
        assert 290 <= len(wrenches) <= 310  # the FT300's 100 Hz
        assert {m.header.frame_id for m in wrenches} == {FT300_FRAME}
        w = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x,
                       m.wrench.torque.y, m.wrench.torque.z] for m in wrenches])  # fmt: skip
        np.testing.assert_allclose(w[:, [0, 1, 3, 4, 5]], 0.0, atol=1e-9)  # the offset tared away
        assert 7.5 <= np.ptp(w[:, 2]) <= 8.05  # the swing, as the sensor sent it
        # one clock: the wrench's stamps lie within the joints' span, a frame period from each end at most
        tj = np.array([_stamp(m) for m in joints]) * 1e-9
        tw = np.array([_stamp(m) for m in wrenches]) * 1e-9
        assert tj[0] - 0.02 <= tw[0] <= tj[0] + 0.02 and tj[-1] - 0.02 <= tw[-1] <= tj[-1] + 0.02
        assert np.all(np.diff(tw) > 0)
    rows = convert(bags, tmp_path / "task", RobotModel.load())
    assert [(r["force"], r["wrench_frame"], r["gaps"]) for r in rows] == [(True, FT300_FRAME, 0)] * 2


@pytest.mark.realtime
def test_the_tare_says_when_the_arm_was_not_still(tmp_path):
    pytest.importorskip("serial")
    with FakeFT300(_sensor) as ft, emulator("--hand-amplitude", "1.0") as emu:
        # the emulated hand starts swinging the pan joint as free drive begins: the arm moves during the tare
        paths = record_rtde(emu.host, tmp_path, wrench=f"ft300:{ft.path}", input_fn=lambda _p: "", duration_s=0.5,
                            log=(said := []).append)  # fmt: skip
    assert len(paths) == 1
    assert any(m.startswith("warning: the arm moved during the FT300's tare") for m in said), said


@pytest.mark.realtime
@pytest.mark.parametrize("fault", ["unplug", "pause"])
def test_an_ft300_lost_mid_demo_ends_it_in_one_line_and_keeps_what_was_recorded(tmp_path, fault):
    """USB unplugged, or the stream silent (the RS-485 cable pulled): exit 1, one line naming the FT300, and
    the demonstration's bag up to the loss is kept, finalised and readable."""
    pytest.importorskip("serial")
    with FakeFT300(_sensor) as ft, emulator("--hand-amplitude", "0") as emu:
        proc = _record_cli("--rtde", emu.host, "--wrench", f"ft300:{ft.path}", "--demos", 2, "--duration", 3,
                           "--out", tmp_path / "bags")  # fmt: skip
        lines = _one_second_into_the_first_demo(proc)
        ft.unplug() if fault == "unplug" else ft.pause()
        _, rest = proc.communicate(timeout=60)
        err = "".join(lines) + rest
    assert proc.returncode == 1
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in err, err
    why = "stopped answering" if fault == "unplug" else "sent no frame for"
    assert "FT300" in errors[0] and why in errors[0] and "kept" in errors[0], errors[0]
    assert str(tmp_path / "bags" / "demo_001") in errors[0]
    assert not (tmp_path / "bags" / "demo_002").exists()
    msgs = _read(tmp_path / "bags" / "demo_001", FT300_TOPIC)
    seconds = len(msgs[JOINT_TOPIC]) * 0.008
    assert 0.7 <= seconds <= 2.0, seconds  # up to the loss, ~1 s in
    assert len(msgs[FT300_TOPIC]) >= 60


@pytest.mark.realtime
def test_a_controller_lost_mid_demo_ends_it_in_one_line_and_keeps_the_bag(tmp_path):
    """The controller killed while a demonstration records: exit 1, one dmpctl line naming the loss and the
    bag kept (finalised, readable); ur_rtde's own lines are in the log, not on the console."""
    with emulator() as emu:
        proc = _record_cli("--rtde", emu.host, "--demos", 2, "--duration", 3, "--out", tmp_path / "bags")
        lines = _one_second_into_the_first_demo(proc)
        emu.kill()
        out, rest = proc.communicate(timeout=60)
    err = "".join(lines) + rest
    assert proc.returncode == 1 and out == ""
    shown = [line for line in err.splitlines() if line.strip()]
    assert all(line.startswith(("error: ", "warning: ", "Demonstration 1/2")) for line in shown), err
    (error,) = [line for line in shown if line.startswith("error: ")]
    # which side notices first is a race (measured on a loaded host: either): ur_rtde's receive interface, or
    # the recorder's own RTDE stream; each names the cause
    lost = f"recording from the UR at {emu.host} stopped: lost the connection"
    closed = (
        f"recording from the UR at {emu.host} stopped: the controller at {emu.host} closed the RTDE stream"
    )
    assert lost in error or closed in error, error
    assert "kept" in error, error
    log = tmp_path / "bags" / "ur_rtde.log"
    if lost in error:  # ur_rtde noticed: its reason is in the line and its own lines are in the log
        assert "(ur_rtde: End of file)" in error and f"ur_rtde's messages in {log}" in error, error
    if f"ur_rtde's messages in {log}" in error:
        assert "RTDE" in log.read_text()
    assert str(tmp_path / "bags" / "demo_001") in error
    assert 0.7 <= len(_read(tmp_path / "bags" / "demo_001")[JOINT_TOPIC]) * 0.008 <= 2.0
