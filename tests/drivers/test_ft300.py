"""The FT300 over its serial link: frames decoded, corrupt frames rejected, resync, unplug detected."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dmpctl.drivers.ft300 import FT300, FrameDecoder, crc16_modbus, encode_frame, start_stream_request
from dmpctl.drivers.rtde import RobotFault
from dmpctl.testing.ft300_pty import FakeFT300

pytest.importorskip("serial")

W = np.array([12.34, -5.67, 89.01, 0.123, -0.456, 1.789])


def test_crc16_modbus_check_value_and_the_manuals_request():
    assert crc16_modbus(b"123456789") == 0x4B37  # the CRC-16/MODBUS catalogue check value
    # write 0x0200 into register 410 (0x019A) of slave 9 with function 16
    assert start_stream_request()[:9] == bytes.fromhex("0910019a0001020200")


def test_frames_decode_to_the_sensor_resolution_and_split_anywhere():
    frames = b"".join(encode_frame(W * k) for k in (1, -1, 0.5))
    dec = FrameDecoder()
    out = []
    for i in range(0, len(frames), 5):  # bytes arrive in arbitrary pieces
        out += dec.feed(frames[i : i + 5])
    assert len(out) == 3 and dec.rejected == 0
    for k, w in zip((1, -1, 0.5), out, strict=True):
        np.testing.assert_allclose(
            w, np.round(W * k * [100, 100, 100, 1000, 1000, 1000]) / [100, 100, 100, 1000, 1000, 1000]
        )


def test_corrupt_frames_are_rejected_and_garbage_is_skipped():
    good = encode_frame(W)
    bad = bytearray(good)
    bad[5] ^= 0x01  # one bit flipped in Fy: the CRC no longer matches
    junk = b"\x20\x4e\x00\x20\x4e\xff\x13"  # headers inside garbage
    dec = FrameDecoder()
    out = dec.feed(junk + bytes(bad) + good + junk[:3] + good)
    assert len(out) == 2 and dec.rejected >= 1
    np.testing.assert_allclose(out[0], out[1])
    np.testing.assert_allclose(out[0], W, atol=0.006)


class Clock:
    """A clock that moves only when the test says: the driver's idea of "how long ago" without the host's
    scheduling in it."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _until(probe, what: str, timeout: float = 20.0):
    end = time.monotonic() + timeout
    while not (out := probe()):
        assert time.monotonic() < end, f"{what}: not within {timeout} s"
        time.sleep(0.002)
    return out


def test_stream_through_a_pty_with_corruption_and_resync():
    with FakeFT300(lambda t: W) as fake:
        sensor = FT300(fake.path, clock=Clock())
        try:
            assert len(fake.requests) == 1  # the start-stream request arrived, CRC intact
            np.testing.assert_allclose(sensor.latest(), W, atol=0.006)
            frames = sensor.decoder.frames
            fake.corrupt(3)
            fake.garbage(b"\x00\x20\x4e\x99" * 5)
            # the three corrupt frames rejected, and valid frames decoded after them (resynchronised)
            _until(
                lambda: sensor.latest() is not None and sensor.decoder.rejected >= 3, "three rejected frames"
            )
            _until(
                lambda: sensor.latest() is not None and sensor.decoder.frames >= frames + 3,
                "frames after them",
            )
            np.testing.assert_allclose(sensor.latest(), W, atol=0.006)
            assert sensor.decoder.rejected >= 3
        finally:
            sensor.close()


def test_unplugged_sensor_is_detected_at_the_next_read():
    with FakeFT300(lambda t: W) as fake:
        sensor = FT300(fake.path, clock=Clock())
        sensor.latest()
        fake.unplug()
        with pytest.raises(RobotFault, match="FT300 .* stopped answering"):
            sensor.latest()  # the first read after the unplug: within the tick of the loop that reads it
        sensor.close()


def test_a_stream_that_stops_ages_and_the_backstop_raises():
    """A paused stream (the cable pulled, the port still there): the reading stays the last frame's and its
    age grows with the clock (the executor stops the robot on that age); past STALE_S latest() raises."""
    from dmpctl.drivers.ft300 import STALE_S

    clock = Clock()
    with FakeFT300(lambda t: W) as fake:
        sensor = FT300(fake.path, clock=clock)
        try:
            fake.pause()  # returns once no further frame will be sent
            time.sleep(0.05)  # frames already written reach the pty
            sensor.latest()  # takes them, at clock time 100
            assert sensor.age() == 0.0
            clock.now += 0.05
            np.testing.assert_allclose(sensor.latest(), W, atol=0.006)  # nothing new: the last frame
            assert sensor.age() == pytest.approx(0.05)
            clock.now += STALE_S
            with pytest.raises(RobotFault, match="no valid frame"):
                sensor.latest()
        finally:
            sensor.close()


def test_no_stream_is_a_clear_error(tmp_path):
    from dmpctl.errors import DmpctlError

    with pytest.raises(DmpctlError, match="cannot open"):
        FT300(str(tmp_path / "ttyUSB9"))


def test_take_keeps_every_frame_stamped_a_period_apart():
    """record's read: every frame since the last take, none twice; frames that a late read brings together
    are stamped one stream period apart, the newest its time on the line before the read."""
    from dmpctl.drivers.ft300 import PERIOD_S, TRANSMIT_S

    clock = Clock()
    with FakeFT300(lambda t: W) as fake:
        sensor = FT300(fake.path, clock=clock)
        try:
            t0, w0 = sensor.take()  # starts keeping: nothing kept before this call
            assert w0.shape[1] == 6
            time.sleep(0.1)  # ~10 frames wait in the pty, as for a host that reads late
            fake.pause()
            time.sleep(0.05)
            clock.now += 1.0
            stamps, frames = sensor.take()
            assert 6 <= len(frames) <= 20
            np.testing.assert_allclose(frames, np.tile(W, (len(frames), 1)), atol=0.006)
            np.testing.assert_allclose(np.diff(stamps), PERIOD_S, atol=1e-12)
            assert stamps[-1] == pytest.approx(clock.now - TRANSMIT_S)
            again, rest = sensor.take()
            assert len(again) == len(rest) == 0  # none twice
        finally:
            sensor.close()
