"""record --rtde over the real ur_rtde against the emulator: bag contents, Enter, Ctrl-C, sessions."""

from __future__ import annotations

import _thread
import signal
import threading

import numpy as np
import pytest
from helpers.emulator import emulator
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from dmpctl.errors import DmpctlError
from dmpctl.scenario import UR_JOINTS
from dmpctl.stages.record_rtde import JOINT_TOPIC, WRENCH_TOPIC, record_rtde

pytest.importorskip("rtde_control")


def _read(bag):
    out = {JOINT_TOPIC: [], WRENCH_TOPIC: []}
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
    # 0.5 s at 125 Hz is 63 packages; record polls the latest from Python, and a busy host makes it miss
    # some (48 of 64 measured with both cores loaded): what it took are distinct controller cycles spanning
    # the duration by the controller's clock
    assert len(joints) == len(wrenches) >= 20
    assert all(list(m.name) == sorted(UR_JOINTS) for m in joints)  # alphabetical, as the UR drivers publish
    stamps = np.array([_stamp(m) for m in joints])
    assert 0.5 - 1e-6 <= (stamps[-1] - stamps[0]) * 1e-9 < 1.0  # ended by the clock, not much later
    steps = np.diff(stamps) / 8_000_000  # the controller's clock: whole 8 ms cycles
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
    assert steps.min() >= 1 - 1e-3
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
        assert all(
            len(_read(b)[JOINT_TOPIC]) >= 10 for b in bags
        )  # of ~50 (polling on a busy host misses some)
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
