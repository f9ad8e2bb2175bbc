"""The RTDE wire format (UR's "Real-Time Data Exchange (RTDE) Guide", protocol version 2), both sides of it:
the controller emulator's (:mod:`dmpctl.testing.ur_emulator`) and the recorder's own output stream
(:mod:`dmpctl.drivers.rtde_stream`).

Every message is ``uint16 size`` (header included) ``uint8 type`` then the payload, big-endian. The types:
``V`` request protocol version (payload uint16; answer uint8 accepted), ``v`` get controller version
(answer 4 × uint32 major minor bugfix build), ``O`` set up outputs (payload double frequency + comma-separated
names; answer uint8 recipe id + comma-separated types, ``NOT_FOUND`` for unknown names), ``I`` set up inputs
(names; answer id + types, ``IN_USE`` for a register another client writes), ``S``/``P`` start/pause (answer
uint8 success), ``U`` a data package (uint8 recipe id + the recipe's fields in order), ``M`` a text message.

:data:`VARIABLE_TYPES` lists the fields the emulator serves with the types the guide gives them.
"""

from __future__ import annotations

import socket
import struct
from collections.abc import Sequence
from typing import Any

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

PROTOCOL_VERSION = 2
HEADER = struct.Struct(">HB")

#: struct format per RTDE type (VECTOR6D is 6 doubles, …).
TYPE_FORMAT = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}

_V6 = "VECTOR6D"
#: Output fields (controller → client) and their RTDE types, as in UR's RTDE guide.
OUTPUT_TYPES: dict[str, str] = {
    "timestamp": "DOUBLE",
    **{
        name: _V6
        for name in (
            "target_q",
            "target_qd",
            "target_qdd",
            "target_current",
            "target_moment",
            "actual_q",
            "actual_qd",
            "actual_current",
            "joint_control_output",
            "actual_TCP_pose",
            "actual_TCP_speed",
            "actual_TCP_force",
            "target_TCP_pose",
            "target_TCP_speed",
            "joint_temperatures",
            "actual_joint_voltage",
            "ft_raw_wrench",
        )
    },  # fmt: skip
    "actual_digital_input_bits": "UINT64",
    "actual_digital_output_bits": "UINT64",
    "actual_execution_time": "DOUBLE",
    "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32",
    "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D",
    "speed_scaling": "DOUBLE",
    "target_speed_fraction": "DOUBLE",
    "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE",
    "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE",
    "runtime_state": "UINT32",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "output_bit_registers0_to_31": "UINT32",
    "output_bit_registers32_to_63": "UINT32",
    **{f"output_int_register_{i}": "INT32" for i in range(48)},
    **{f"output_double_register_{i}": "DOUBLE" for i in range(48)},
}
#: Input fields (client → controller).
INPUT_TYPES: dict[str, str] = {
    **{f"input_int_register_{i}": "INT32" for i in range(48)},
    **{f"input_double_register_{i}": "DOUBLE" for i in range(48)},
    "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8",
    "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
    "external_force_torque": _V6,
}


class ConnectionClosed(Exception):
    """The peer closed the connection (or it broke)."""


def recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionClosed
        buf += chunk
    return bytes(buf)


def read_message(sock: socket.socket) -> tuple[int, bytes]:
    """(type, payload) of the next message."""
    size, kind = HEADER.unpack(recv_exact(sock, HEADER.size))
    if size < HEADER.size:
        raise ConnectionClosed
    return kind, recv_exact(sock, size - HEADER.size)


def message(kind: int, payload: bytes = b"") -> bytes:
    return HEADER.pack(HEADER.size + len(payload), kind) + payload


def names_of(payload: bytes) -> list[str]:
    """The comma-separated names of a setup payload (ur_rtde ends the list with a comma)."""
    return [n.strip() for n in payload.decode("ascii", "replace").split(",") if n.strip()]


def recipe_struct(types: Sequence[str]) -> struct.Struct:
    """The layout of a data package's fields (recipe id first)."""
    return struct.Struct(">B" + "".join(TYPE_FORMAT[t] for t in types))


def pack_fields(recipe_id: int, types: Sequence[str], values: Sequence[Any]) -> bytes:
    flat: list[Any] = [recipe_id]
    for t, v in zip(types, values, strict=True):
        if t.startswith("VECTOR"):
            flat.extend(v)
        else:
            flat.append(v)
    return message(DATA_PACKAGE, recipe_struct(types).pack(*flat))


def unpack_fields(types: Sequence[str], payload: bytes) -> list[Any]:
    """The field values of a data package (without its recipe id)."""
    flat = list(recipe_struct(types).unpack(payload))[1:]
    out: list[Any] = []
    for t in types:
        width = 6 if t.startswith("VECTOR6") else 3 if t.startswith("VECTOR3") else 1
        out.append(flat[:width] if width > 1 else flat[0])
        flat = flat[width:]
    return out


def text_message(text: str, source: str = "ur_emulator", level: int = 3) -> bytes:
    """An ``M`` message (protocol 2: length-prefixed message and source, then the warning level)."""
    msg, src = text.encode()[:255], source.encode()[:255]
    return message(TEXT_MESSAGE, bytes([len(msg)]) + msg + bytes([len(src)]) + src + bytes([level]))
