"""Hybrid position/force control: the trajectory plus a Cartesian admittance on the force error.

Every tick the measured base-frame force (tared by the executor, low-pass filtered here) is compared with
the learned force profile; the Cartesian admittance (:mod:`dmpctl.control.admittance`) turns the difference
into a tool offset, which :class:`CartesianMap` maps to joints through the TCP Jacobian at the trajectory's
waypoint by damped least squares, refined by one Newton step on the exact FK, and adds to that waypoint.
x, y have no stiffness (the chamfer guides the peg into the hole), z follows the force profile with a
spring back to the learned depth.

Rotational admittance (``rotational``, off by default: the thesis's hybrid controller is translational). The
torque about the tool point (the sensor's torque shifted by the lever to the TCP) drives an angular velocity
on SO(3) (:class:`dmpctl.control.admittance.RotationalAdmittance`), whose offset rotation turns the planned
tool orientation about the TCP: a peg pressed against the walls of a tight hole turns the way the contact
pushes it instead of jamming.

Phase stopping (``phase_stop=True``). Ijspeert et al. 2013, eq. 2.15 slow the canonical system,
``tau x' = -alpha_x x / (1 + alpha_px ||y_actual - y||)``, when the robot cannot follow. The loop does not
integrate a DMP: it replays a trajectory generated beforehand. With ``x = exp(-alpha_x s / tau)`` for a time
index ``s``, eq. 2.15 is exactly ``ds/dt = 1 / (1 + alpha_px e)``: the trajectory's *time index* advances
slower, and the waypoint and its velocity (scaled by ds/dt) are read at ``s``. This is exact for the phase;
for the DMP state it equals slowing the whole DMP down (a temporal scaling), not only its forcing term,
which keeps the replayed velocities consistent with the positions. ``e`` is the distance between the
measured tool point (FK of the measured joints) and the tool point of the last command, less a dead-band
that absorbs the normal tracking lag.

:class:`CartesianMap` and :class:`ForceLoop` are the building blocks the search and ILC strategies reuse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmpctl import scenario
from dmpctl.control.admittance import (
    Admittance,
    AdmittanceGains,
    RotationalAdmittance,
    RotationalGains,
    default_gains,
    torque_about,
)
from dmpctl.control.filters import DEFAULT_CUTOFF_HZ, LowPass
from dmpctl.control.loop import (
    DEFAULT_SETTLE_S,
    PHASE_SETTLE,
    PHASE_TRACK,
    STOP_TIMEOUT,
    Command,
    End,
    Kinematics,
    Tick,
    TickLimits,
)
from dmpctl.control.plan import ForceProfile, JointTrajectory, Plan

ORDER = 1
NEEDS_WRENCH = True
ITERATIVE = False


#: How the learned normal force meets the z spring's (:class:`HybridSettings` ``press``).
PRESS_MODES = ("max", "add")
#: Largest friction allowance accepted: beyond μ = 1 a lateral force as large as the press would be ignored,
#: which no chamfer (45°: lateral = normal) could overcome.
MAX_FRICTION = 1.0
#: The default friction allowance μ: dry steel on aluminium slides at 0.3–0.6 (handbook values; the simulated
#: cell's contact friction is 0.3), and the allowance has to stay below what a 45° chamfer produces laterally
#: per newton of normal force, (1 − μ)/(1 + μ) = 0.54 at μ = 0.3, so the chamfer still moves the tool to the hole.
#: Chosen by study (BENCHMARKS.md, "Defaults decided by study") against 0 together with ``press="max"``.
DEFAULT_FRICTION = 0.3


@dataclass(frozen=True)
class HybridSettings:
    """Everything of the hybrid controller besides the admittance gains, with the reasons for the defaults.

    * ``filter_hz``: force low-pass cut-off (:mod:`dmpctl.control.filters`).
    * ``dls_damping``: lambda of ``dq = J^T (J J^T + lambda^2 I)^-1 dx``; 5e-3 is far below the UR5's smallest
      singular values at the insertion poses (~0.25), so it changes the step by < 0.1 %, while a pose near a
      singularity cannot turn a millimetre into a joint jump.
    * ``refine``: one Newton correction of that step on the exact FK (same inverse): the linear step alone
      misses a 4 mm offset by ~45 µm (1 %, the chain's curvature), the corrected one by < 1 µm, for two more
      FK evaluations (~35 µs) per tick.
    * ``track_lateral``: use the profile's fx, fy as references too. Off: the demonstrated lateral forces are
      the teacher's own lean against one side of the hole, which does not transfer to another hole; with
      K = 0 they would only push the tool sideways.
    * ``phase_stop``: slow the time index when tracking lags (module docstring); ``phase_alpha`` [1/m],
      ``phase_deadband`` [m]: ``ds/dt = 1/(1 + alpha max(0, e - band))``; 1 mm of error beyond the band halves
      the speed at alpha = 1000/m. The band (1 mm) lies above the arm's normal tracking lag (0.2 mm with
      velocity feed-forward) and its deflection under insertion forces.
    * ``max_time_factor``: with phase stopping the run ends (stop "timeout") after this many trajectory
      durations even if the time index has not reached the end.
    * ``settle_s``: hold after the end of the trajectory.
    * ``force_reference``: ``"learned"`` tracks the plan's force profile; ``"zero"`` tracks 0 N whatever the
      profile says (pure compliance: the ablation that shows what the learned force adds).
    * ``rotational``: the rotational part of the admittance (None: off, the thesis's controller; gains and
      their reasons: :func:`dmpctl.control.admittance.default_rotational_gains`).
    * ``turning_rad_s``, ``turn_wait_s``: with the rotational admittance, the settle at the plan's end waits
      while the admittance still turns the tool faster than 0.002 rad/s, for at most 10 s. Phase stopping
      measures the error to the compliant command, so it does not hold back a plan whose offset the admittance
      absorbs: a peg jammed in a misaligned tight bore, which the walls were still turning at 0.3–0.5°/s, was
      ended shallow by the settle; a seated peg turns at under 0.05°/s.
    * ``press``: how the learned normal force meets the z spring's. ``"max"``: the tool presses with the larger
      of the two — the learned press is tracked only as far as the spring, held up by a surface the plan runs
      below, does not press already (the plan's own press and the learned one are not counted twice);
      ``"add"``: the learned press on top of the spring's (the controller before issue 18). Default ``"max"``
      (BENCHMARKS.md, "Defaults decided by study").
    * ``friction``: lateral friction allowance μ: a lateral force up to μ times the normal force (the filtered
      fz pressing the tool up) is taken for the friction of a surface the tool slides on and does not move
      the tool; 0: none. Without it, sliding friction drags the laterally compliant tool backwards along its
      path, past what the chamfer catches. Default :data:`DEFAULT_FRICTION` (0.3, its reason there).
    """

    gains: AdmittanceGains = field(default_factory=default_gains)
    filter_hz: float = DEFAULT_CUTOFF_HZ
    dls_damping: float = 5e-3
    refine: bool = True
    track_lateral: bool = False
    phase_stop: bool = False
    phase_alpha: float = 1000.0
    phase_deadband: float = 0.001
    max_time_factor: float = 3.0
    settle_s: float = DEFAULT_SETTLE_S
    force_reference: str = "learned"
    rotational: RotationalGains | None = None
    turning_rad_s: float = 0.002
    turn_wait_s: float = 10.0
    press: str = "max"
    friction: float = DEFAULT_FRICTION

    def __post_init__(self) -> None:
        if self.force_reference not in ("learned", "zero"):
            raise ValueError(f"force_reference must be 'learned' or 'zero', not {self.force_reference!r}")
        if self.press not in PRESS_MODES:
            raise ValueError(f"press must be one of {', '.join(PRESS_MODES)}, not {self.press!r}")
        if not 0.0 <= self.friction <= MAX_FRICTION:  # NaN too
            raise ValueError(
                f"friction allowance must be within 0 to {MAX_FRICTION:g}, got {self.friction!r}"
            )

    def as_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__ if k not in ("gains", "rotational")}
        rot = None if self.rotational is None else self.rotational.as_dict()
        return {"gains": self.gains.as_dict(), **out, "rotational": rot}


def _small_rotation(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector w with exp([w]x) R ≈ R_target, for the micro-radian errors of one Newton step."""
    E = R_target @ R.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


class CartesianMap:
    """Joints for "the trajectory's tool pose at time index s, moved by a Cartesian offset".

    The nominal tool poses and the damped-least-squares inverse of the TCP Jacobian (Nakamura & Hanafusa
    1986) are evaluated at every trajectory sample in one batch (``fk_batch``, ``jacobian_batch``) and
    interpolated at the time index, so a tick costs one FK (the Newton correction) instead of a Jacobian,
    an inverse and two FKs.
    """

    def __init__(
        self,
        robot: Kinematics,
        traj: JointTrajectory,
        dls_damping: float,
        refine: bool,
        frame: np.ndarray | None = None,
    ) -> None:
        self.robot, self.traj, self.refine = robot, traj, refine
        #: the hole's frame (:attr:`dmpctl.control.plan.Plan.hole_frame`): offsets' x, y, z are given in it
        self.frame = frame
        self.P, self.R = robot.fk_batch(traj.q)
        #: the plan's tool point along the hole's axis at every sample [m] (its height for an upright hole)
        self.axial = self.P[:, 2] if frame is None else self.P @ frame[:, 2]
        J = robot.jacobian_batch(traj.q)
        JT = np.transpose(J, (0, 2, 1))
        lam2 = dls_damping**2 * np.eye(J.shape[1])
        self.Jinv = JT @ np.linalg.inv(J @ JT + lam2)  # (T, n, 6)
        self.target = self.P[0].copy()  # tool point of the last command

    def _lerp(self, a: np.ndarray, i: int, w: float) -> np.ndarray:
        return a[i] if w == 0.0 else a[i] + w * (a[i + 1] - a[i])

    def joints(self, s: float, dx: np.ndarray, dv: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) for the plan at ``s`` moved by ``dx`` (6: x, y, z in the hole's frame, rotation vector in the
        base frame) at velocity ``dv``; the plan's velocity is scaled by ``rate`` (ds/dt)."""
        if self.frame is not None:
            dx, dv = dx.copy(), dv.copy()
            dx[:3], dv[:3] = self.frame @ dx[:3], self.frame @ dv[:3]
        q_nom, qd_nom = self.traj.at(s)
        i, a = self.traj.locate(s)
        Jinv = self._lerp(self.Jinv, i, a)
        q_cmd = q_nom + Jinv @ dx
        p_goal = self._lerp(self.P, i, a) + dx[:3]
        if self.refine:
            # one Newton correction on the exact FK: the linear step misses by the chain's curvature
            R_goal = self._lerp(self.R, i, a)
            th = float(np.sqrt(dx[3:] @ dx[3:]))
            if th > 0.0:  # rotational axes: target exp([w]x) R_nom (Rodrigues)
                k = np.array([[0.0, -dx[5], dx[4]], [dx[5], 0.0, -dx[3]], [-dx[4], dx[3], 0.0]]) / th
                R_goal = (np.eye(3) + np.sin(th) * k + (1.0 - np.cos(th)) * (k @ k)) @ R_goal
            p1, R1 = self.robot.fk(q_cmd)
            err = np.concatenate([p_goal - p1, _small_rotation(R_goal, R1)])
            q_cmd = q_cmd + Jinv @ err
            self.target = p_goal
        else:
            self.target = self.robot.fk(q_cmd)[0]
        return q_cmd, qd_nom * rate + Jinv @ dv

    def moved(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Q, Qd) of the whole trajectory moved by the tool offset ``c`` (T, 3) [m] at each of its samples; the
        offset's rate (finite differences) is added to the velocities, which are 0 at both ends."""
        t = self.traj.t
        dc = np.gradient(c, t, axis=0)
        Q, Qd = np.empty_like(self.traj.q), np.empty_like(self.traj.qd)
        dx, dv = np.zeros(6), np.zeros(6)
        for i, s in enumerate(t):
            dx[:3], dv[:3] = c[i], dc[i]
            Q[i], Qd[i] = self.joints(float(s), dx, dv, 1.0)
        Qd[0] = Qd[-1] = 0.0
        return Q, Qd


class VelocityStepLimit:
    """Keeps the change of the commanded joint velocity per tick within the executor's acceleration limits.

    The admittance limits each Cartesian axis's acceleration, but a peg that jams in a tight bore (a force
    changing by 40 N from one tick to the next) drives two or three axes at their limit at once, in
    alternating directions; when the search then stopped the plan's own velocity in the same tick, the sum
    mapped to the wrist through the Jacobian asked for more than the wrist's 15 rad/s², and the executor
    refused the command and stopped the robot. Only such a step, one the executor would refuse, is scaled down
    (to 99 % of the limit, in its own direction); every other command is sent as it was computed. The
    positions are not touched (they follow the admittance's acceleration-limited offset and the plan): a
    position step the executor would refuse is still refused.
    """

    def __init__(self, amax: np.ndarray, dt: float) -> None:
        self.step_max = np.asarray(amax, dtype=float) * dt
        # the velocity of the previous command: the executor holds the start at rest before the first one
        self.last = np.zeros_like(self.step_max)

    def __call__(self, qd: np.ndarray) -> np.ndarray:
        change = qd - self.last
        over = float(np.max(np.abs(change) / self.step_max))
        if over > 1.0:
            qd = self.last + change * (0.99 / over)
        self.last = qd
        return qd


class ForceLoop:
    """Filtered force against a reference → admittance offset (the force half of hybrid control)."""

    def __init__(self, gains: AdmittanceGains, filter_hz: float, dt: float) -> None:
        self.adm = Admittance(gains, dt)
        self.lowpass = LowPass(filter_hz, dt, 6)
        self.n = gains.n

    def step(
        self, w: np.ndarray, f_ref: np.ndarray, friction: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offset (6,), offset velocity (6,), filtered wrench (6,)) for tared wrench ``w`` and ``f_ref`` (6,);
        ``friction``: lateral allowance μ (:class:`HybridSettings`): the x, y dead-band is at least μ times the
        normal force."""
        wf = self.lowpass(w)
        band = None
        if friction > 0.0:
            band = np.array(self.adm.gains.deadband, dtype=float)
            band[:2] = np.maximum(band[:2], friction * max(0.0, float(wf[2])))
        x, xv = self.adm.step(wf[: self.n], f_ref[: self.n], band)
        dx, dv = np.zeros(6), np.zeros(6)
        dx[: self.n], dv[: self.n] = x, xv
        return dx, dv, wf


class Hybrid:
    """Tracks the plan with a Cartesian admittance on the force error (see the module docstring).

    Per tick: filtered base-frame force; reference = the learned profile at the time index (fz only unless
    ``settings.track_lateral``); admittance step → offset (saturated, clipped); joints = waypoint +
    DLS(J(waypoint)) · offset. A plan without a force profile tracks zero force (pure compliance).
    """

    name = "hybrid"
    needs_wrench = NEEDS_WRENCH

    def __init__(self, settings: HybridSettings | None = None) -> None:
        self.settings = settings or HybridSettings()

    def begin(self, plan: Plan, robot: Kinematics | None, dt: float) -> None:
        if robot is None:
            raise ValueError(f"{self.name} control needs the robot's kinematics")
        st = self.settings
        self.traj, self.dt = plan.trajectory, dt
        learned = plan.force if st.force_reference == "learned" else None
        self.profile = learned or ForceProfile.zero()
        self.frame = plan.hole_frame  # None: an upright hole, whose frame is the base frame
        self.map = CartesianMap(robot, self.traj, st.dls_damping, st.refine, self.frame)
        self.force = ForceLoop(st.gains, st.filter_hz, dt)
        self.robot = robot
        self.ref_mask = np.ones(3) if st.track_lateral else np.array([0.0, 0.0, 1.0])
        self.s = 0.0
        self.settle_left = int(round(st.settle_s / dt))
        self.max_ticks = int(np.ceil(st.max_time_factor * self.traj.duration / dt)) + self.settle_left
        self.done = False
        self.rot = None if st.rotational is None else RotationalAdmittance(st.rotational, dt)
        self.velocity_step = VelocityStepLimit(TickLimits.of(robot).amax, dt)
        self.turn_wait = 0  # ticks the settle waited for the rotational admittance's turn
        # from the sensor origin to the tool point, in tool0 axes (the TCP frame has tool0's axes)
        tcp = np.asarray(getattr(robot, "tcp", scenario.TCP_DEFAULT), dtype=float)
        self.sensor_to_tcp = tcp - np.array([0.0, 0.0, scenario.FT_OFFSET_Z])

    def wrench(self, tick: Tick) -> np.ndarray:
        """The tick's tared wrench in the hole's frame (z along its axis): what the force loops compare."""
        w = tick.wrench
        if self.frame is None:
            return w
        return np.concatenate([self.frame.T @ w[:3], self.frame.T @ w[3:6]])

    def to_base(self, w: np.ndarray) -> np.ndarray:
        """A hole-frame wrench back in the base frame."""
        if self.frame is None:
            return w
        return np.concatenate([self.frame @ w[:3], self.frame @ w[3:6]])

    def tool_axial(self, q: np.ndarray) -> float:
        """The tool point of measured joints ``q`` along the hole's axis [m] (its height for an upright hole)."""
        p = self.robot.fk(q)[0]
        return float(p[2]) if self.frame is None else float(p @ self.frame[:, 2])

    def tcp_torque(self, q: np.ndarray, wf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(torque about the tool point [N·m], tool rotation) for the measured joints and filtered wrench
        (hole frame)."""
        wf = self.to_base(wf)
        R = self.robot.fk(q)[1]
        return torque_about(wf, R @ self.sensor_to_tcp), R

    def rotate(self, q: np.ndarray, wf: np.ndarray, dx: np.ndarray, dv: np.ndarray) -> None:
        """Put the rotational admittance's offset (rotation vector) and angular velocity into ``dx``, ``dv``."""
        if self.rot is not None:
            tau, _ = self.tcp_torque(q, wf)
            dx[3:], dv[3:] = self.rot.step(tau)

    def rate(self, q_meas: np.ndarray) -> float:
        """ds/dt of phase stopping for the measured joints (1 without it)."""
        st = self.settings
        if not st.phase_stop:
            return 1.0
        d = self.robot.fk(q_meas)[0] - self.map.target
        err = math.sqrt(d @ d)
        return 1.0 / (1.0 + st.phase_alpha * max(0.0, err - st.phase_deadband))

    def reference(self, s: float) -> np.ndarray:
        f_ref = np.zeros(6)
        f_ref[:3] = self.profile.at(s) * self.ref_mask
        return f_ref

    def pressing_reference(self, s: float) -> np.ndarray:
        """:meth:`reference`, its learned press less what the z spring already presses (``press="max"``).

        Held ``x_z`` above the plan by a surface, the spring presses ``K_z x_z``; tracking the learned press
        ``f`` on top would press ``f + K_z x_z``. Tracking ``max(0, f - K_z x_z)`` presses ``max(f, K_z x_z)``.
        """
        f_ref = self.reference(s)
        if self.settings.press == "max" and f_ref[2] > 0.0:
            spring = self.settings.gains.stiffness[2] * max(0.0, float(self.force.adm.x[2]))
            f_ref[2] = max(0.0, f_ref[2] - spring)
        return f_ref

    def advance(self, rate: float) -> None:
        """Move the time index on by one tick (then count the settle down)."""
        T = self.traj.duration
        if self.s >= T:
            self.settle_left -= 1
            self.done = self.settle_left < 0
        else:
            self.s = min(T, self.s + self.dt * rate)

    def advance_or_wait(self, rate: float) -> None:
        """:meth:`advance`, unless the plan is at its end and the rotational admittance still turns the tool
        (``turning_rad_s``, within ``turn_wait_s``): then the settle waits for the turn."""
        st = self.settings
        if (
            self.rot is not None
            and self.s >= self.traj.duration
            and self.turn_wait * self.dt < st.turn_wait_s
            and float(np.linalg.norm(self.rot.w)) > st.turning_rad_s
        ):
            self.turn_wait += 1
        else:
            self.advance(rate)

    def step(self, tick: Tick) -> Command | End:
        if self.done:
            return End()
        if self.settings.phase_stop and tick.k >= self.max_ticks:
            T = self.traj.duration
            return End(STOP_TIMEOUT, f"time index {self.s:.2f} s of {T:.2f} s after {tick.t:.2f} s")
        rate = self.rate(tick.q)
        dx, dv, wf = self.force.step(
            self.wrench(tick), self.pressing_reference(self.s), self.settings.friction
        )
        self.rotate(tick.q, wf, dx, dv)
        q, qd = self.map.joints(self.s, dx, dv, rate)
        phase = PHASE_SETTLE if self.s >= self.traj.duration else PHASE_TRACK
        cmd = Command(q, self.velocity_step(qd), self.s, rate, dx[:3].copy(), phase)
        self.advance_or_wait(rate)
        return cmd

    def result(self) -> dict[str, Any]:
        return {} if self.rot is None else {"turn_wait_s": self.turn_wait * self.dt}


def make(settings: dict[str, Any]) -> Hybrid:
    return Hybrid(settings.get("hybrid"))
