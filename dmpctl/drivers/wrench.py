"""Wrench sources of a real robot, chosen with ``--wrench rtde|ft300:DEVICE``: one reading, base frame.

* :class:`RtdeWrench`: ``getActualTCPForce`` of the receive interface, already in base axes. On an e-series
  it is the built-in flange sensor; on a CB3 it is the controller's estimate from the joint currents, which
  also sees friction and the arm's own dynamics — not a force/torque sensor.
* :class:`FT300Wrench`: the Robotiq FT300 on the flange, read over its own USB/RS-485 link
  (:class:`dmpctl.drivers.ft300.FT300`), rotated from the sensor frame into the base frame with the
  current joints (the FT300 mount of :mod:`dmpctl.robot.sensor`). A sensor that vanishes (USB unplugged)
  raises :class:`~dmpctl.drivers.rtde.RobotFault` at the next read; one whose stream stops reports a
  reading that ages (:meth:`age`), and the executor's sensor watch stops the robot.

``age()``: how old the last reading is [s] (the driver stamps the wrench with it: ``DriverState.wrench_t``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from dmpctl.errors import DmpctlError

CB3_WARNING = (
    "warning: --wrench rtde on a CB3 reads the controller's estimate from the joint currents, not a "
    "force/torque sensor: expect several newtons of error; use --wrench ft300:DEVICE for the FT300"
)


class RtdeWrench:
    """``getActualTCPForce()`` (base axes, at the TCP)."""

    def __init__(self, rcv: Any, *, eseries: bool, warn: Callable[[str], None]) -> None:
        self.rcv = rcv
        if not eseries:
            warn(CB3_WARNING)

    def read(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.rcv.getActualTCPForce(), dtype=float)

    def age(self) -> float:
        return 0.0  # a field of the RTDE package the joints come from (the stream's freshness: RTDEDriver)

    def close(self) -> None:
        pass


class FT300Wrench:
    """An FT300 reading rotated into the base frame at the current joints."""

    def __init__(self, sensor: Any, robot: Any) -> None:
        self.sensor = sensor
        self.robot = robot

    def read(self, q: np.ndarray) -> np.ndarray:
        from dmpctl.robot.sensor import tool0_pose, wrench_sensor_to_base

        w = self.sensor.latest()  # raises RobotFault if the device vanished
        _, R = tool0_pose(self.robot, q)
        return wrench_sensor_to_base(R[0], w)

    def age(self) -> float:
        return self.sensor.age()

    def close(self) -> None:
        self.sensor.close()


def parse_wrench_option(text: str) -> tuple[str, str | None]:
    """``rtde`` or ``ft300:DEVICE`` → (kind, device)."""
    if text == "rtde":
        return "rtde", None
    if text.startswith("ft300:") and len(text) > len("ft300:"):
        return "ft300", text[len("ft300:") :]
    raise DmpctlError(f"--wrench must be rtde or ft300:DEVICE (e.g. ft300:/dev/ttyUSB0), got {text!r}")
