"""The robot model: a serial chain ``base_frame`` → ``tip_frame`` of a URDF, plus a TCP offset.

Pinocchio (``pin.buildModelFromUrdf``) is the reference for kinematics. Joints off the chain (a second
arm, gripper fingers) are locked at their neutral value with ``pin.buildReducedModel``, so every joint
array in dmpctl has exactly the chain's joints, in chain order.

Two fast paths sit beside Pinocchio and are verified against it in the tests:

* ``fk_batch`` / ``jacobian_batch``: the chain as numpy arrays (each joint's fixed placement, axis and
  type, read from the Pinocchio model), so T configurations cost one vectorised product per joint
  instead of T Pinocchio calls. This is exact for any chain of 1-DOF joints (agrees with Pinocchio to
  ~1e-15), not only for the UR5.
* ``UrGeometry``: the Denavit–Hartenberg description of a UR arm (docs/design/robot.md), which the analytic IK
  (Hawkins 2013) needs. It is *identified* from the URDF, not assumed: the TCP-free tool position is
  linear in the six DH lengths for a fixed configuration, so a least-squares fit over sample
  configurations recovers them, and the model is accepted as UR-type only if DH FK then matches the
  URDF to 1e-9 (m and rad) at other configurations. example-robot-data's UR5 matches to ~1.5e-11.

Recorded chains. :meth:`describe` records the chain's arrays (every float exactly: JSON writes ``repr``)
beside the URDF's sha256, and ``RobotModel.load(..., recorded=description)`` rebuilds the model from them
when the URDF still has that sha256 and the frames and TCP are the same, so a command that reads a fitted
model (``generate``) does not import Pinocchio (0.06 s idle, 0.2 s on a busy 2-core machine, plus building
the model). Pinocchio is loaded when something first needs it (:meth:`fk`, :meth:`jacobian`, the sensor
frames), and the chain it reads from the URDF must then match the recorded one (1e-12).

Limits. Position limits come from the URDF (UR5: ±2π, elbow ±π). Joint speed limits come from the UR
data sheet when the identified geometry is a known UR (UR5: 180 °/s = π rad/s for every joint, not the
URDF's 3.15/3.2); otherwise from the URDF. UR publishes no joint acceleration limit (the controller
limits torque); ur_rtde refuses more than 40 rad/s², and UR's MoveIt configurations plan with 5–10
rad/s². dmpctl uses ``ACCELERATION_LIMIT`` = 15 rad/s²: well under what the controller accepts, and
above anything a smooth 100 Hz DMP trajectory needs, so only genuine jumps in commanded velocity trip it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dmpctl import scenario
from dmpctl.io.files import sha256_file

if TYPE_CHECKING:
    import pinocchio as pin

#: Joint acceleration limit used for every joint [rad/s²] (see module docstring for the reasoning).
ACCELERATION_LIMIT = 15.0
#: Tolerance for accepting a URDF as a UR-type DH chain [m, rad].
_DH_TOL = 1e-9
_TCP_FRAME = "dmpctl_tcp"
#: Version of the recorded chain (``describe()["chain"]``): bump when what :func:`_extract_chain` reads changes.
CHAIN_VERSION = 1
#: A recorded chain and the one Pinocchio reads from the same URDF may differ by this much (Pinocchio's own
#: rounding of a URDF's rpy could change between its versions; anything larger is another robot).
_RECORD_TOL = 1e-12

# DH lengths (d1, a2, a3, d4, d5, d6) [m] and joint speed limits [°/s] of UR CB3 arms (UR data sheets).
# Only used to *name* an identified geometry and pick its speed limits; the kinematics always come from
# the URDF fit. The UR3 / UR10 entries match example-robot-data's ur3_robot / ur10_robot URDFs.
_KNOWN_UR = {
    "UR5": ((0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823), (180, 180, 180, 180, 180, 180)),
    "UR3": ((0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819), (180, 180, 180, 360, 360, 360)),
    "UR10": ((0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922), (120, 120, 180, 180, 180, 180)),
}
#: UR DH twist angles alpha_i (identical for all UR arms).
UR_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


@dataclass(frozen=True)
class UrGeometry:
    """Standard DH parameters of a UR arm: ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, zero offsets."""

    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float
    name: str = "UR-type"

    @property
    def lengths(self) -> np.ndarray:
        return np.array([self.d1, self.a2, self.a3, self.d4, self.d5, self.d6])

    def fk(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """DH forward kinematics of ``tool0`` in ``base``, vectorised: Q (..., 6) → p (..., 3), R (..., 3, 3)."""
        return _dh_fk(self.lengths, np.asarray(Q, dtype=float))

    def tcp_positions(self, Q: np.ndarray, tcp: np.ndarray) -> np.ndarray:
        """Positions (..., 3) of the point ``tcp`` (in tool0) for joint arrays Q (..., 6), base frame.

        The DH chain column by column (``R Rz(q)`` mixes two columns, ``Rx(alpha)`` two others; the origin
        moves by ``a`` along the new first column and ``d`` along the third), without 3x3 products: 6x faster
        than :meth:`RobotModel.fk_batch` for the million samples of a 1000-hole grid, and equal to it within
        the DH identification tolerance (1e-9 m; ~1e-11 m for example-robot-data's UR5).
        """
        Q = np.asarray(Q, dtype=float)
        d = (self.d1, 0.0, 0.0, self.d4, self.d5, self.d6)
        a = (0.0, self.a2, self.a3, 0.0, 0.0, 0.0)
        one, zero = np.ones(Q.shape[:-1]), np.zeros(Q.shape[:-1])
        r0, r1, r2 = (np.stack(v) for v in ((one, zero, zero), (zero, one, zero), (zero, zero, one)))
        p = np.stack([zero, zero, zero])
        for i in range(6):
            c, s = np.cos(Q[..., i]), np.sin(Q[..., i])
            n0, n1 = c * r0 + s * r1, c * r1 - s * r0  # R Rz(q)
            p = p + a[i] * n0 + d[i] * r2
            ca, sa = np.cos(UR_ALPHA[i]), np.sin(UR_ALPHA[i])
            r0, r1, r2 = n0, ca * n1 + sa * r2, ca * r2 - sa * n1  # R Rz(q) Rx(alpha)
        tcp = np.asarray(tcp, dtype=float)
        return np.moveaxis(p + tcp[0] * r0 + tcp[1] * r1 + tcp[2] * r2, 0, -1)


def _dh_fk(lengths: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.array([lengths[0], 0.0, 0.0, lengths[3], lengths[4], lengths[5]])
    a = np.array([0.0, lengths[1], lengths[2], 0.0, 0.0, 0.0])
    shape = Q.shape[:-1]
    R = np.broadcast_to(np.eye(3), shape + (3, 3)).copy()
    p = np.zeros(shape + (3,))
    for i in range(6):
        c, s = np.cos(Q[..., i]), np.sin(Q[..., i])
        ca, sa = np.cos(UR_ALPHA[i]), np.sin(UR_ALPHA[i])
        # Rz(q) Tz(d) Tx(a) Rx(alpha): translation (a c, a s, d), rotation Rz(q) Rx(alpha)
        step = np.zeros(shape + (3, 3))
        step[..., 0, 0], step[..., 0, 1], step[..., 0, 2] = c, -s * ca, s * sa
        step[..., 1, 0], step[..., 1, 1], step[..., 1, 2] = s, c * ca, -c * sa
        step[..., 2, 1], step[..., 2, 2] = sa, ca
        t = np.stack([a[i] * c, a[i] * s, np.full_like(c, d[i])], axis=-1)
        p = p + np.einsum("...ij,...j->...i", R, t)
        R = R @ step
    return p, R


@dataclass(frozen=True)
class _Chain:
    """The kinematic chain as arrays: joint i moves about/along ``axis[i]`` after the fixed ``F_R, F_p``."""

    names: tuple[str, ...]  # the chain's joints, base to tip
    F_R: np.ndarray  # (n, 3, 3) placement of joint i in joint i-1 (joint 0: in the base frame)
    F_p: np.ndarray  # (n, 3)
    axis: np.ndarray  # (n, 3) unit axis in the joint's own frame
    prismatic: np.ndarray  # (n,) bool
    continuous: np.ndarray  # (n,) bool: no position limit
    lower: np.ndarray  # (n,) URDF position limits (-inf, inf for continuous joints)
    upper: np.ndarray
    velocity: np.ndarray  # (n,) URDF velocity limits (0: none given)
    E_R: np.ndarray  # (3, 3) TCP (tip frame + tcp offset) in the last joint's frame
    E_p: np.ndarray  # (3,)

    def record(self) -> dict[str, Any]:
        """JSON form (floats exact; unbounded limits as null)."""

        def limit(v: np.ndarray) -> list[float | None]:
            return [_finite(x) for x in v]

        return {
            "version": CHAIN_VERSION, "joints": list(self.names),
            "joint_rotations": self.F_R.tolist(), "joint_translations": self.F_p.tolist(),
            "axes": self.axis.tolist(), "prismatic": self.prismatic.tolist(),
            "continuous": self.continuous.tolist(), "lower": limit(self.lower), "upper": limit(self.upper),
            "urdf_velocity_limits": limit(self.velocity),
            "tcp_rotation": self.E_R.tolist(), "tcp_translation": self.E_p.tolist(),
        }  # fmt: skip

    @classmethod
    def from_record(cls, d: dict[str, Any]) -> _Chain:
        """Inverse of :meth:`record`; ValueError for arrays of the wrong shapes."""
        names = tuple(str(v) for v in d["joints"])
        n = len(names)

        def arr(
            key: str, shape: tuple[int, ...], dtype: type = float, unbounded: float = np.nan
        ) -> np.ndarray:
            values = d[key] if dtype is bool else [unbounded if v is None else v for v in np.ravel(d[key])]
            a = np.array(values, dtype=dtype)
            if a.size != int(np.prod(shape)) or (dtype is bool and a.shape != shape):
                raise ValueError(f"robot/chain/{key} has {a.size} values, expected shape {shape}")
            if dtype is not bool and not np.all(np.isfinite(a) | np.isinf(unbounded)):
                raise ValueError(f"robot/chain/{key} holds an unbounded value")
            return a.reshape(shape)

        return cls(
            names, arr("joint_rotations", (n, 3, 3)), arr("joint_translations", (n, 3)), arr("axes", (n, 3)),
            arr("prismatic", (n,), bool), arr("continuous", (n,), bool), arr("lower", (n,), unbounded=-np.inf),
            arr("upper", (n,), unbounded=np.inf), arr("urdf_velocity_limits", (n,), unbounded=np.inf),
            arr("tcp_rotation", (3, 3)), arr("tcp_translation", (3,)),
        )  # fmt: skip

    def matches(self, other: _Chain, tol: float = _RECORD_TOL) -> bool:
        """Same joints, types and limits, and placements within ``tol``."""
        if self.names != other.names:
            return False
        exact = ("prismatic", "continuous", "lower", "upper", "velocity")
        close = ("F_R", "F_p", "axis", "E_R", "E_p")
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in exact) and all(
            np.allclose(getattr(self, k), getattr(other, k), rtol=0, atol=tol) for k in close
        )


@dataclass(frozen=True)
class _Pinocchio:
    """The Pinocchio side of a robot: the reduced model with the TCP frame, its data, frame and joint ids."""

    model: Any  # pin.Model
    data: Any
    tcp_frame_id: int
    base_id: int
    joints: list[Any]

    @classmethod
    def of(cls, model: Any, base_frame: str) -> _Pinocchio:
        joints = [model.joints[j] for j in range(1, model.njoints)]
        return cls(
            model, model.createData(), model.getFrameId(_TCP_FRAME), model.getFrameId(base_frame), joints
        )


class RobotModel:
    """A serial robot arm from a URDF, with FK, Jacobian and limits in the ``base_frame``.

    The TCP is the tip frame translated by ``tcp`` (metres, in the tip frame); its orientation is the
    tip frame's. Build with :meth:`load`.
    """

    def __init__(
        self,
        urdf: Path,
        chain: _Chain,
        base_frame: str,
        tip_frame: str,
        tcp: np.ndarray,
        acceleration_limit: float,
        pin_model: pin.Model | None = None,
    ) -> None:
        self.urdf_path = Path(urdf)
        self.base_frame = base_frame
        self.tip_frame = tip_frame
        self.tcp = np.asarray(tcp, dtype=float).copy()
        self._chain = chain
        self._pin = _Pinocchio.of(pin_model, base_frame) if pin_model is not None else None
        self.joint_names: tuple[str, ...] = chain.names
        self.n = len(self.joint_names)
        self._continuous = chain.continuous.copy()
        self.lower, self.upper = chain.lower.copy(), chain.upper.copy()
        self.ur: UrGeometry | None = _identify_ur(self)
        self.velocity_limits = self._velocity_limits()
        self.acceleration_limits = np.full(self.n, float(acceleration_limit))

    # ------------------------------------------------------------------ construction
    @classmethod
    def load(
        cls,
        urdf: str | Path | None = None,
        base_frame: str = "base",
        tip_frame: str = "tool0",
        tcp: tuple[float, float, float] | np.ndarray = scenario.TCP_DEFAULT,
        acceleration_limit: float = ACCELERATION_LIMIT,
        recorded: dict[str, Any] | None = None,
    ) -> RobotModel:
        """Load ``urdf`` (default: example-robot-data's UR5) as the chain ``base_frame`` → ``tip_frame``.

        ``recorded``: a :meth:`describe` of this robot (a fitted model's ``robot``); its chain is used without
        Pinocchio when it was recorded from a URDF with the same sha256, frames and TCP (module docstring),
        else the URDF is read. Raises FileNotFoundError for a missing file and ValueError naming the file and
        frame when a frame does not exist or the frames do not form a chain of supported (1-DOF) joints.
        """
        if urdf is None:
            from dmpctl.robot.urdf import ur5_urdf_path

            urdf = ur5_urdf_path()
        path = Path(urdf)
        if not path.is_file():
            raise FileNotFoundError(f"URDF not found: {path}")
        tcp = np.asarray(tcp, dtype=float)
        if tcp.shape != (3,) or not np.all(np.isfinite(tcp)):
            raise ValueError(f"tcp must be three finite numbers (x, y, z in {tip_frame}), got {tcp.tolist()}")
        if recorded is not None and _same_robot(recorded, path, base_frame, tip_frame, tcp):
            chain = _Chain.from_record(recorded["chain"])
            return cls(path, chain, base_frame, tip_frame, tcp, acceleration_limit)
        model = _pinocchio_model(path, base_frame, tip_frame, tcp)
        chain = _extract_chain(model, model.getFrameId(base_frame), model.getFrameId(_TCP_FRAME))
        return cls(path, chain, base_frame, tip_frame, tcp, acceleration_limit, pin_model=model)

    def _pinocchio(self) -> _Pinocchio:
        """The Pinocchio model, built on first use; a recorded chain must be the one it reads from the URDF."""
        if self._pin is None:
            model = _pinocchio_model(self.urdf_path, self.base_frame, self.tip_frame, self.tcp)
            chain = _extract_chain(model, model.getFrameId(self.base_frame), model.getFrameId(_TCP_FRAME))
            if not chain.matches(self._chain):
                raise ValueError(
                    f"{self.urdf_path}: the recorded kinematic chain differs from this URDF's "
                    f"({self.base_frame} -> {self.tip_frame}); fit the model again"
                )
            self._pin = _Pinocchio.of(model, self.base_frame)
        return self._pin

    @property
    def pin_model(self) -> pin.Model:
        """The reduced Pinocchio model (the chain's joints and the TCP frame ``dmpctl_tcp``)."""
        return self._pinocchio().model

    @property
    def pin_data(self) -> pin.Data:
        return self._pinocchio().data

    @property
    def tcp_frame_id(self) -> int:
        return self._pinocchio().tcp_frame_id

    def _velocity_limits(self) -> np.ndarray:
        if self.ur is not None and self.ur.name in _KNOWN_UR:
            return np.deg2rad(np.array(_KNOWN_UR[self.ur.name][1], dtype=float))
        v = self._chain.velocity.astype(float)
        return np.where(v > 0, v, np.inf)

    @property
    def prismatic(self) -> np.ndarray:
        """(n,) bool: which chain joints are prismatic (the others revolute or continuous)."""
        return self._chain.prismatic.copy()

    # ------------------------------------------------------------------ Pinocchio (reference)
    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """Chain joint values → Pinocchio configuration (continuous joints are stored as cos, sin)."""
        q = np.asarray(q, dtype=float)
        if not self._continuous.any():
            return q.copy()
        pc = self._pinocchio()
        out = np.empty(pc.model.nq)
        for i, jm in enumerate(pc.joints):
            if jm.nq == 2:
                out[jm.idx_q : jm.idx_q + 2] = np.cos(q[i]), np.sin(q[i])
            else:
                out[jm.idx_q] = q[i]
        return out

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(
                f"expected {self.n} joint values ({', '.join(self.joint_names)}), got shape {q.shape}"
            )
        return q

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation (3, 3) in the base frame at joint values ``q`` (Pinocchio)."""
        import pinocchio as pin

        q = self._check_q(q)
        pc = self._pinocchio()
        pin.framesForwardKinematics(pc.model, pc.data, self.to_pinocchio(q))
        M = pc.data.oMf[pc.base_id].inverse() * pc.data.oMf[pc.tcp_frame_id]
        return M.translation.copy(), M.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """TCP Jacobian (6, n) in the base frame: rows (v, ω), v of the TCP point, axes of the base frame.

        Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian, rotated from the root frame into ``base_frame``.
        """
        import pinocchio as pin

        q = self._check_q(q)
        pc = self._pinocchio()
        qp = self.to_pinocchio(q)
        pin.framesForwardKinematics(pc.model, pc.data, qp)
        J = pin.computeFrameJacobian(
            pc.model, pc.data, qp, pc.tcp_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        Rb = pc.data.oMf[pc.base_id].rotation.T
        return np.vstack([Rb @ J[:3], Rb @ J[3:]])

    # ------------------------------------------------------------------ vectorised numpy chain
    def _chain_fk(self, Q: np.ndarray, joints: bool = False):
        c = self._chain
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.n:
            raise ValueError(f"expected joint array of shape (T, {self.n}), got {Q.shape}")
        T = Q.shape[0]

        R = np.broadcast_to(c.F_R[0], (T, 3, 3)).copy()
        p = np.broadcast_to(c.F_p[0], (T, 3)).copy()
        origins, axes = np.empty((T, self.n, 3)), np.empty((T, self.n, 3))
        for i in range(self.n):
            if i > 0:
                p += _rmul(R, c.F_p[i])
                R = _rmul(R, c.F_R[i])
            a = c.axis[i]
            w = _rmul(R, a)
            origins[:, i], axes[:, i] = p, w
            if c.prismatic[i]:
                p += w * Q[:, i, None]
            else:
                # Rodrigues: R Rot(a, q) = R a a^T + cos q (R - R a a^T) + sin q R [a]x
                cq, sq = np.cos(Q[:, i])[:, None, None], np.sin(Q[:, i])[:, None, None]
                K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
                Raa = _rmul(R, np.outer(a, a))
                R = Raa + cq * (R - Raa) + sq * _rmul(R, K)
        p += _rmul(R, c.E_p)
        R = _rmul(R, c.E_R)
        if joints:
            return p, R, origins, axes
        return p, R

    def fk_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP positions (T, 3) and rotations (T, 3, 3) in the base frame for joint arrays Q (T, n).

        Vectorised numpy product of the chain's joint transforms (same numbers as Pinocchio to ~1e-15).
        """
        return self._chain_fk(Q)

    def jacobian_batch(self, Q: np.ndarray) -> np.ndarray:
        """TCP Jacobians (T, 6, n), same convention as :meth:`jacobian`, vectorised."""
        return self.fk_jacobian_batch(Q)[2]

    def fk_jacobian_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """TCP positions (T, 3), rotations (T, 3, 3) and Jacobians (T, 6, n) in one pass over the chain.

        Jacobian column i: revolute ``(w_i × (p − o_i), w_i)``, prismatic ``(w_i, 0)``, with the joint's
        axis w_i through o_i in the base frame.
        """
        p, R, o, w = self._chain_fk(Q, joints=True)
        J = np.empty((p.shape[0], 6, self.n))
        rev = ~self._chain.prismatic
        J[:, :3, rev] = np.cross(w[:, rev], p[:, None, :] - o[:, rev]).transpose(0, 2, 1)
        J[:, 3:, rev] = w[:, rev].transpose(0, 2, 1)
        J[:, :3, ~rev] = w[:, ~rev].transpose(0, 2, 1)
        J[:, 3:, ~rev] = 0.0
        return p, R, J

    def tool_to_tip(self, P: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Tip-frame (e.g. tool0) positions for TCP poses: ``p_tip = p_tcp − R · tcp``."""
        return np.asarray(P, dtype=float) - np.asarray(R, dtype=float) @ self.tcp

    # ------------------------------------------------------------------ provenance
    def describe(self) -> dict:
        """Model provenance for the model/manifest JSON: URDF path and sha256, frames, TCP, joints, limits."""
        return {
            "urdf": str(self.urdf_path),
            "urdf_sha256": sha256_file(self.urdf_path),
            "base_frame": self.base_frame,
            "tip_frame": self.tip_frame,
            "tcp": self.tcp.tolist(),
            "joint_names": list(self.joint_names),
            "kinematics": (
                f"{self.ur.name} analytic IK (Hawkins 2013), DH d1,a2,a3,d4,d5,d6 = "
                + ", ".join(f"{v:.6g}" for v in self.ur.lengths)
                if self.ur is not None
                else "numerical IK (damped least squares, Pinocchio)"
            ),
            # null where a joint has no limit (continuous joints; no URDF velocity): JSON has no infinity
            "position_limits": [
                [_finite(lo), _finite(hi)] for lo, hi in zip(self.lower, self.upper, strict=True)
            ],
            "velocity_limits": [_finite(v) for v in self.velocity_limits],
            "acceleration_limits": self.acceleration_limits.tolist(),
            "chain": self._chain.record(),
        }

    def __repr__(self) -> str:
        kind = self.ur.name if self.ur is not None else "generic"
        return f"RobotModel({self.urdf_path.name}, {self.base_frame}->{self.tip_frame}, {kind}, tcp={self.tcp.tolist()})"


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _rmul(R: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``R @ M`` for a stack R (T, 3, 3) and a constant M (3, 3) or (3,) as one (3T, 3) BLAS product.

    numpy's batched matmul of many 3x3 matrices is several times slower than this single GEMM.
    """
    out = R.reshape(-1, 3) @ M
    return out.reshape(R.shape) if M.ndim == 2 else out.reshape(R.shape[:-1])


def _pinocchio_model(path: Path, base_frame: str, tip_frame: str, tcp: np.ndarray) -> pin.Model:
    """The URDF's chain ``base_frame`` → ``tip_frame`` as a reduced Pinocchio model with the TCP frame."""
    import pinocchio as pin

    try:
        full = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"{path}: Pinocchio cannot parse this URDF: {exc}") from exc
    for role, name in (("base", base_frame), ("tip", tip_frame)):
        if not full.existFrame(name):
            known = ", ".join(sorted({f.name for f in full.frames}))
            raise ValueError(f"{path}: {role} frame {name!r} does not exist; frames are: {known}")
    base_joint = full.frames[full.getFrameId(base_frame)].parentJoint
    tip_joint = full.frames[full.getFrameId(tip_frame)].parentJoint
    support = list(full.supports[tip_joint])  # universe … tip_joint
    if base_joint not in support:
        raise ValueError(
            f"{path}: base frame {base_frame!r} is not on the path from the root to {tip_frame!r}"
        )
    chain = support[support.index(base_joint) + 1 :]
    if not chain:
        raise ValueError(f"{path}: no moving joint between {base_frame!r} and {tip_frame!r}")
    for j in chain:
        jm = full.joints[j]
        if jm.nv != 1:
            raise ValueError(
                f"{path}: joint {full.names[j]!r} ({jm.shortname()}) is not supported: "
                "only 1-DOF revolute, continuous and prismatic joints"
            )
    lock = [j for j in range(1, full.njoints) if j not in chain]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    tip = model.frames[model.getFrameId(tip_frame)]
    placement = tip.placement * pin.SE3(np.eye(3), tcp)
    model.addFrame(pin.Frame(_TCP_FRAME, tip.parentJoint, placement, pin.FrameType.OP_FRAME))
    return model


def _same_robot(
    recorded: dict[str, Any], path: Path, base_frame: str, tip_frame: str, tcp: np.ndarray
) -> bool:
    """Whether ``recorded`` (a :meth:`RobotModel.describe`) holds this URDF's chain for these frames and TCP."""
    chain = recorded.get("chain")
    return (
        isinstance(chain, dict)
        and chain.get("version") == CHAIN_VERSION
        and (recorded.get("base_frame"), recorded.get("tip_frame")) == (base_frame, tip_frame)
        and [float(v) for v in recorded.get("tcp", [])] == tcp.tolist()
        and recorded.get("urdf_sha256") == sha256_file(path)
    )


def _extract_chain(model: pin.Model, base_id: int, tcp_id: int) -> _Chain:
    """Read each joint's fixed placement, axis, type and limits from a serial Pinocchio model."""
    import pinocchio as pin

    data = model.createData()
    q0 = pin.neutral(model)
    pin.computeJointJacobians(model, data, q0)
    pin.framesForwardKinematics(model, data, q0)
    n = model.njoints - 1
    F_R, F_p = np.empty((n, 3, 3)), np.empty((n, 3))
    axis, prismatic = np.empty((n, 3)), np.empty(n, dtype=bool)
    continuous = np.empty(n, dtype=bool)
    lower, upper, velocity = np.empty(n), np.empty(n), np.empty(n)
    base_inv = data.oMf[base_id].inverse()
    for i in range(n):
        j = i + 1
        if model.parents[j] != j - 1:
            raise ValueError(f"joint {model.names[j]!r} is not in a serial chain")
        M = model.jointPlacements[j]
        if i == 0:
            M = base_inv * data.oMi[model.parents[j]] * M
        F_R[i], F_p[i] = M.rotation, M.translation
        jm = model.joints[j]
        # The joint's motion subspace in its own frame: (v, ω) = (0, a) revolute, (a, 0) prismatic.
        S = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL)[:, jm.idx_v]
        v, w = S[:3], S[3:]
        if np.linalg.norm(w) > 0.5 and np.linalg.norm(v) < 1e-12:
            axis[i], prismatic[i] = w / np.linalg.norm(w), False
        elif np.linalg.norm(w) < 1e-12 and np.linalg.norm(v) > 0.5:
            axis[i], prismatic[i] = v / np.linalg.norm(v), True
        else:
            raise ValueError(f"joint {model.names[j]!r} is neither a pure rotation nor a pure translation")
        continuous[i] = jm.nq == 2  # stored as (cos, sin): no position limit
        if continuous[i]:
            lower[i], upper[i] = -np.inf, np.inf
        else:
            lower[i], upper[i] = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
        velocity[i] = model.velocityLimit[jm.idx_v]
    E = model.frames[tcp_id].placement
    names = tuple(model.names[j] for j in range(1, model.njoints))
    return _Chain(names, F_R, F_p, axis, prismatic, continuous, lower, upper, velocity, E.rotation.copy(),
                  E.translation.copy())  # fmt: skip


def _spread_configurations(k: int, n: int) -> np.ndarray:
    """k joint configurations spread over [-pi, pi)^n, always the same: a Kronecker (Weyl) sequence with the
    square roots of the first primes (deterministic without numpy.random, which costs 10 ms to import)."""
    steps = np.sqrt(np.array([2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37][:n], dtype=float)) % 1.0
    return -np.pi + 2 * np.pi * ((np.arange(1, k + 1)[:, None] * steps) % 1.0)


def _identify_ur(robot: RobotModel) -> UrGeometry | None:
    """Fit UR DH lengths to the URDF chain (base → tip, TCP removed); None unless DH FK matches to 1e-9."""
    if robot.n != 6 or robot._chain.prismatic.any():
        return None
    Q = _spread_configurations(16, 6)
    P, R = robot.fk_batch(Q)
    P_tip = robot.tool_to_tip(P, R)
    # Tool position is linear in the lengths for fixed q: column k = DH FK with only length k set to 1.
    fit, check = slice(0, 8), slice(8, 16)
    A = np.stack([_dh_fk(np.eye(6)[k], Q[fit])[0].reshape(-1) for k in range(6)], axis=1)
    lengths, *_ = np.linalg.lstsq(A, P_tip[fit].reshape(-1), rcond=None)
    p_dh, R_dh = _dh_fk(lengths, Q[check])
    if np.abs(p_dh - P_tip[check]).max() > _DH_TOL or np.abs(R_dh - R[check]).max() > _DH_TOL:
        return None
    name = "UR-type"
    for known, (ref, _) in _KNOWN_UR.items():
        if np.abs(lengths - np.array(ref)).max() < _DH_TOL:
            name, lengths = known, np.array(ref)  # snap to the data-sheet numbers the fit reproduced
            break
    return UrGeometry(*(float(v) for v in lengths), name=name)
