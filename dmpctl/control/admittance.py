"""Cartesian admittance: the force error moves a virtual mass-spring-damper whose position offsets the tool.

Per axis ``M x'' + D x' + K x = f_ext - f_ref`` (Hogan 1985, in its admittance form), integrated exactly for a
force held over the period (zero-order hold), so it is stable at any loop rate; the rotational admittance
does the same on SO(3). Why these gains and this discretisation: docs/design/execution.md, "Admittance:
discretisation and default gains".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from dmpctl.dmp.lie import so3_exp, so3_log


@dataclass(frozen=True)
class AdmittanceGains:
    """Per-axis gains of ``M x'' + D x' + K x = f_ext - f_ref``; 3 (x, y, z) or 6 (plus rx, ry, rz) axes.

    Units: translational axes kg, N·s/m, N/m, m, N, m/s, m/s²; rotational axes kg·m², N·m·s/rad, N·m/rad,
    rad, N·m, rad/s, rad/s². ``deadband`` is subtracted from |f_ext - f_ref| per axis (soft dead-band) so that
    sensor noise and the tool's own inertial forces in free motion do not make an axis with K = 0 drift.
    ``max_speed`` and ``max_accel`` bound the offset's velocity and its change per period, so that what the
    controller adds to the trajectory is a motion the arm may execute (see :meth:`Admittance.step`).
    """

    mass: tuple[float, ...] = (1.0, 1.0, 1.0)
    damping: tuple[float, ...] = (600.0, 600.0, 600.0)
    stiffness: tuple[float, ...] = (0.0, 0.0, 1000.0)
    max_offset: tuple[float, ...] = (0.004, 0.004, 0.025)
    deadband: tuple[float, ...] = (0.5, 0.5, 0.5)
    max_speed: tuple[float, ...] = (0.1, 0.1, 0.1)
    max_accel: tuple[float, ...] = (2.0, 2.0, 2.0)

    def __post_init__(self) -> None:
        n = len(self.mass)
        if n not in (3, 6):
            raise ValueError(f"admittance needs 3 or 6 axes, got {n}")
        for name in ("damping", "stiffness", "max_offset", "deadband", "max_speed", "max_accel"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"AdmittanceGains.{name} needs {n} values like mass")
        if min(self.mass) <= 0 or min(self.damping) <= 0:
            raise ValueError("mass and damping must be positive on every axis")
        if min(self.stiffness) < 0 or min(self.deadband) < 0:
            raise ValueError("stiffness and dead-band must be >= 0")
        if min(self.max_offset) <= 0 or min(self.max_speed) <= 0 or min(self.max_accel) <= 0:
            raise ValueError("max_offset, max_speed and max_accel must be positive")

    @property
    def n(self) -> int:
        return len(self.mass)

    def as_dict(self) -> dict[str, list[float]]:
        keys = ("mass", "damping", "stiffness", "max_offset", "deadband", "max_speed", "max_accel")
        return {k: list(getattr(self, k)) for k in keys}


def default_gains() -> AdmittanceGains:
    """The gains used by ``execute --strategy hybrid`` (reasons in the module docstring)."""
    return AdmittanceGains()


def discretise(mass: float, damping: float, stiffness: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``M x'' + D x' + K x = u``: (Ad (2, 2), Bd (2,)).

    ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, 1]]`` (Van Loan 1978), A = [[0, 1], [-K/M, -D/M]], B = (0, 1/M).
    """
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -stiffness / mass
    aug[1, 1] = -damping / mass
    aug[1, 2] = 1.0 / mass
    E = expm(aug * dt)
    return E[:2, :2].copy(), E[:2, 2].copy()


@dataclass
class Admittance:
    """The per-axis admittance, stepped once per control period; output offset clipped to ``max_offset``.

    Saturation, in this order, only on the axes that need it (elsewhere the step is the exact one):

    1. acceleration: the velocity changes by at most ``max_accel * dt`` per period, and by at most
       ``max_speed`` in size; the position then follows the trapezoid rule ``x + (v_old + v_new) dt / 2`` of
       that constant-acceleration step. Why: the admittance acts as a damper (M/D << dt), so a force step
       (the peg touching the block) would become a velocity step, i.e. a joint acceleration of hundreds of
       rad/s² that the arm cannot and must not execute (the loop's limit check would stop the robot).
    2. offset: clipped to ``max_offset`` with anti-windup (an axis at its limit keeps no velocity pointing
       further out, so it leaves the limit as soon as the force error reverses).
    """

    gains: AdmittanceGains
    dt: float
    x: np.ndarray = field(init=False)
    v: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if self.dt <= 0:
            raise ValueError("dt must be positive")
        g = self.gains
        pairs = [discretise(m, d, k, self.dt) for m, d, k in zip(g.mass, g.damping, g.stiffness, strict=True)]
        self._Ad = np.stack([p[0] for p in pairs])  # (n, 2, 2)
        self._Bd = np.stack([p[1] for p in pairs])  # (n, 2)
        self._limit = np.asarray(g.max_offset, dtype=float)
        self._band = np.asarray(g.deadband, dtype=float)
        self._vmax = np.asarray(g.max_speed, dtype=float)
        self._dvmax = np.asarray(g.max_accel, dtype=float) * self.dt
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(self.gains.n)
        self.v = np.zeros(self.gains.n)

    def spectral_radius(self) -> np.ndarray:
        """Largest |eigenvalue| of each axis's Ad (< 1 means the discrete axis is asymptotically stable)."""
        return np.array([np.abs(np.linalg.eigvals(A)).max() for A in self._Ad])

    def step(
        self, f_ext: np.ndarray, f_ref: np.ndarray | None = None, band: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance one period with the force error ``f_ext - f_ref`` held; return (offset, offset velocity).

        ``band``: this period's dead-band per axis instead of the gains' (a friction allowance widens the
        lateral one under a normal force).
        """
        e = np.asarray(f_ext, dtype=float)[: self.gains.n]
        if f_ref is not None:
            e = e - np.asarray(f_ref, dtype=float)[: self.gains.n]
        u = np.sign(e) * np.maximum(np.abs(e) - (self._band if band is None else band), 0.0)
        Ad, Bd = self._Ad, self._Bd
        x = Ad[:, 0, 0] * self.x + Ad[:, 0, 1] * self.v + Bd[:, 0] * u
        v = Ad[:, 1, 0] * self.x + Ad[:, 1, 1] * self.v + Bd[:, 1] * u
        v_sat = np.clip(np.clip(v, self.v - self._dvmax, self.v + self._dvmax), -self._vmax, self._vmax)
        sat = v_sat != v
        if sat.any():
            x = np.where(sat, self.x + 0.5 * (self.v + v_sat) * self.dt, x)
            v = v_sat
        over = np.abs(x) > self._limit
        if over.any():
            x = np.clip(x, -self._limit, self._limit)
            v = np.where(over & (np.sign(v) == np.sign(x)), 0.0, v)
        self.x, self.v = x, v
        return x.copy(), v.copy()


# ------------------------------------------------------------------------------------------ rotation
@dataclass(frozen=True)
class RotationalGains:
    """Gains of the rotational admittance ``J ω' + D ω + K log(R) = τ − τ_ref`` on SO(3), the same about every
    axis (an isotropic law does not depend on the frame it is written in, so it needs no Euler angles).

    Units: ``inertia`` kg·m², ``damping`` N·m·s/rad, ``stiffness`` N·m/rad, ``deadband`` N·m (subtracted from
    the torque's size), ``max_angle`` rad (of the offset rotation), ``max_rate`` rad/s, ``max_accel`` rad/s².
    Defaults (:func:`default_rotational_gains`) and their reasons there.
    """

    inertia: float = 0.01
    damping: float = 40.0
    stiffness: float = 0.0
    deadband: float = 0.02
    max_angle: float = float(np.deg2rad(3.0))
    max_rate: float = 0.05
    max_accel: float = 1.0

    def __post_init__(self) -> None:
        if not (self.inertia > 0 and self.damping > 0):
            raise ValueError("rotational inertia and damping must be positive")
        if self.stiffness < 0 or self.deadband < 0:
            raise ValueError("rotational stiffness and dead-band must be >= 0")
        if not (self.max_angle > 0 and self.max_rate > 0 and self.max_accel > 0):
            raise ValueError("max_angle, max_rate and max_accel must be positive")

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


def default_rotational_gains() -> RotationalGains:
    """The rotational part of the hybrid controller's admittance (``HybridSettings.rotational``), and why:

    * **D = 40 N·m·s/rad**: what resists a commanded rotation once the peg touches a wall is the arm's own
      stiffness about the tool point (wrist servo 1500 N·m/rad, plus the arm's ~1e4–1e5 N/m at the 0.15 m
      lever: ~2000–4000 N·m/rad); the sampled loop is stable while ``k dt / D < 2``, so D ≥ 20 at 100 Hz, and
      twice that for margin. 1 N·m (a peg jammed by a 10 N side force 0.1 m up) then turns it at 1.4 °/s.
    * **J = 0.01 kg·m²**: J/D = 0.25 ms, far below the period: the law acts as the damper ``ω = τ / D``.
    * **K = 0**: no spring back to the planned orientation, which is wrong by the calibration error.
    * **dead-band 0.02 N·m**: four times the FT300's 5 mN·m torque noise per sample.
    * **±3°**, **0.05 rad/s**, **1 rad/s²**: a peg that fits the bore needs less than its jamming angle
      (2 × 0.4 mm clearance over 20 mm of depth: 2.3°), and 1 rad/s² keeps the wrist far below the loop's
      15 rad/s² joint limit.
    """
    return RotationalGains()


def torque_about(wrench: np.ndarray, lever: np.ndarray) -> np.ndarray:
    """The torque of ``wrench`` (6: force, torque about the sensor origin) about the point ``lever`` [m] away
    from the sensor origin (both in the same axes): ``τ_p = τ − lever × F``."""
    f, t = np.asarray(wrench[:3], dtype=float), np.asarray(wrench[3:6], dtype=float)
    r = np.asarray(lever, dtype=float)
    return t - np.array([r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]])


class RotationalAdmittance:
    """``J ω' + D ω + K log(R) = τ − τ_ref`` on SO(3): the torque drives an angular velocity ω (base axes),
    which turns an offset rotation ``R`` (applied on the left of the planned tool orientation) by the
    exponential map, ``R ← exp([ω dt]×) R``, each period. Rotations compose on the group: nothing is summed
    as angles, so the offset means the same whatever the order of the turns that made it.

    Per period, the torque and ``K log R`` held (zero-order hold): ω relaxes exactly towards ``(τ − K log R)/D``
    with ``a = exp(−D dt / J)``; its size is limited to ``max_rate`` and then its change to ``max_accel dt``
    (so a lower rate limit after :meth:`retune` is reached at ``max_accel``), and the offset angle to
    ``max_angle``: the outward part of ω brakes in time at ``max_accel`` so that the turn stops at the limit
    (anti-windup: there the outward part is dropped).
    :meth:`step` with an ``axis`` turns about that axis only, driven by the torque about it (the align
    phases); :meth:`retune` changes the gains and keeps the offset.
    """

    def __init__(self, gains: RotationalGains, dt: float) -> None:
        if dt <= 0:
            raise ValueError("dt must be positive")
        self.dt = float(dt)
        self.retune(gains)
        self.reset()

    def retune(self, gains: RotationalGains) -> None:
        self.gains = gains
        self._a = float(np.exp(-gains.damping * self.dt / gains.inertia))

    def reset(self) -> None:
        self.R = np.eye(3)
        self.w = np.zeros(3)

    @property
    def rotvec(self) -> np.ndarray:
        """The offset rotation as a rotation vector [rad] (base axes)."""
        return so3_log(self.R)

    def step(
        self, torque: np.ndarray, axis: np.ndarray | None = None, torque_ref: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance one period with ``torque`` [N·m] (base axes, about the point the offset turns about);
        return (offset rotation vector, angular velocity) [rad, rad/s]."""
        g = self.gains
        e = np.asarray(torque, dtype=float)[:3] - (0.0 if torque_ref is None else np.asarray(torque_ref)[:3])
        if axis is not None:
            u = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
            e = u * float(u @ e)
        size = float(np.linalg.norm(e))
        u_eff = e * (max(size - g.deadband, 0.0) / size) if size > 0 else e
        rv = self.rotvec
        w = self._a * self.w + (1.0 - self._a) * (u_eff - g.stiffness * rv) / g.damping
        if axis is not None:
            w = u * float(u @ w)
        speed = float(np.linalg.norm(w))
        if speed > g.max_rate:
            w = w * (g.max_rate / speed)
        # the change last, so that new gains with a lower rate limit (retune) slow the turn down gradually
        dw = w - self.w
        step = float(np.linalg.norm(dw))
        if step > g.max_accel * self.dt:
            w = self.w + dw * (g.max_accel * self.dt / step)
        # brake before the angle limit, so the turn stops at the limit at max_accel instead of being cut
        # there (a step of ω the wrist could not follow): outwards at most the speed v whose braking steps
        # v, v − a dt, … cover what is left, v²/(2a) + v dt/2 = room
        angle = float(np.linalg.norm(rv))
        if angle > 0.0:
            n = rv / angle
            out, room = float(n @ w), max(g.max_angle - angle, 0.0)
            a, h = g.max_accel, self.dt
            allowed = a * (np.sqrt(h * h / 4.0 + 2.0 * room / a) - h / 2.0)
            if out > allowed:
                w = w - n * (out - allowed)
        R = so3_exp(w * self.dt) @ self.R
        rv_new = so3_log(R)
        angle = float(np.linalg.norm(rv_new))
        if angle > g.max_angle:
            n = rv_new / angle
            R = so3_exp(n * g.max_angle)
            w = w - n * max(float(n @ w), 0.0)
            rv_new = n * g.max_angle
        self.R, self.w = R, w
        return rv_new, w.copy()
