"""The lecture's engineering solution for peg-in-hole: approach, contact detection, search, insertion.

The approach runs under the hybrid controller until a sustained axial force says the peg touches the
surface; a constant press then holds it on the surface while a DMP without forcing term follows a spiral
(or random goals) until the tip drops into the hole, confirmed by the chamfer carrying it past the chamfer;
then the insertion. Each phase's criteria and why each number is what it is: docs/design/execution.md,
"The search strategy: phases, criteria, numbers".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dmpctl import pegs, scenario
from dmpctl.control.admittance import Admittance, AdmittanceGains
from dmpctl.control.loop import (
    PHASE_APPROACH,
    PHASE_INSERT,
    PHASE_SEARCH,
    PHASE_SETTLE,
    STOP_SEARCH,
    Command,
    End,
    Kinematics,
    Tick,
)
from dmpctl.control.plan import Plan
from dmpctl.control.strategies.hybrid import Hybrid, HybridSettings
from dmpctl.dmp.integrate import advance, step_matrices

ORDER = 2
NEEDS_WRENCH = True
ITERATIVE = False

#: DMP gains of the point attractor (Ijspeert et al. 2013: alpha_z = 25, beta_z = alpha_z / 4, critically damped).
ALPHA_Z = 25.0
BETA_Z = ALPHA_Z / 4.0


def default_pitch(peg: str | None = None) -> float:
    """Spiral pitch [m] from the scene's geometry: radial clearance + chamfer (half the capture width); a
    square peg: clearance + both chamfers (:attr:`dmpctl.pegs.Peg.capture_m`, 1.9 mm for both pegs)."""
    return pegs.peg(peg).capture_m


@dataclass(frozen=True)
class SearchSettings:
    """The search's parameters (reasons in the module docstring); lengths [m], forces [N], times [s]."""

    pattern: str = "spiral"
    radius_m: float = 0.010
    pitch_m: float = field(default_factory=default_pitch)
    speed_m_s: float = 0.005
    max_turn_hz: float = 1.0
    attractor_tau_s: float = 0.5
    touch_speed_m_s: float = 0.01
    seat_speed_m_s: float = 0.004
    touch_above_m: float = 0.004
    contact_n: float = 2.0
    contact_ticks: int = 3
    rim_band_m: float = 0.003
    flat_s: float = 0.2
    press_n: float = 7.0
    press_damping: float = 2000.0
    lateral_k: float = 2000.0
    drop_m: float = 0.0005
    confirm_m: float = 0.0015
    confirm_s: float = 0.6
    time_limit_s: float = 30.0
    depth_m: float | None = None
    max_depth_shift_m: float = 0.0
    gate_m: float = 0.005
    seed: int = 0
    hybrid: HybridSettings = field(default_factory=HybridSettings)

    def __post_init__(self) -> None:
        if self.pattern not in ("spiral", "random"):
            raise ValueError(f"search pattern must be spiral or random, got {self.pattern!r}")
        for name in ("radius_m", "pitch_m", "speed_m_s", "attractor_tau_s", "press_n", "time_limit_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SearchSettings.{name} must be > 0")

    def with_(self, **changes: Any) -> SearchSettings:
        return replace(self, **changes)

    @classmethod
    def for_peg(cls, peg: str | None, **settings: Any) -> SearchSettings:
        """The defaults for a peg (:mod:`dmpctl.pegs`): the pitch of its capture width, and the confirm depth
        0.5 mm past where its end can get without being in the bore (round: the 1 mm chamfer, 1.5 mm; square:
        both chamfers, 2.0 mm)."""
        p = pegs.peg(peg)
        return cls(**{"pitch_m": p.capture_m, "confirm_m": p.chamfer_depth_m + 0.0005, **settings})

    def as_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "hybrid"}
        return {**out, "hybrid": self.hybrid.as_dict()}


class PointAttractor:
    """A DMP without forcing term in x, y: ``tau z' = alpha_z (beta_z (g - y) - z)``, ``tau y' = z``.

    Integrated exactly per step (:func:`dmpctl.dmp.integrate.step_matrices`); the goal may move every step
    (the state y, z is kept, the error e = y - g recomputed), so a goal sliding along a path is followed with
    a smooth, critically damped lag of ``2 v / omega``, ``omega = sqrt(alpha_z beta_z) / tau``.
    """

    def __init__(self, tau: float, dt: float, y0: np.ndarray) -> None:
        self.tau = float(tau)
        self.m = step_matrices(float(dt), self.tau, ALPHA_Z, BETA_Z)
        self.y = np.asarray(y0, dtype=float).copy()
        self.z = np.zeros_like(self.y)
        self.g = self.y.copy()
        self._zero = np.zeros_like(self.y)

    @property
    def velocity(self) -> np.ndarray:
        return self.z / self.tau

    def step(self, goal: np.ndarray) -> np.ndarray:
        self.g = np.asarray(goal, dtype=float)
        s = advance(np.stack([self.y - self.g, self.z]), self._zero, self._zero, self.m)
        self.y, self.z = s[0] + self.g, s[1]
        return self.y.copy()

    def stop_here(self) -> None:
        """Hold: goal = current position, at rest."""
        self.g = self.y.copy()
        self.z = np.zeros_like(self.y)


class Spiral:
    """Goal positions along the Archimedean spiral ``r = b phi`` at tangential speed ``v`` (angular rate at
    most ``max_turn_hz`` turns per second near the centre, where ``v / r`` would spin the tool)."""

    def __init__(self, settings: SearchSettings) -> None:
        self.b = settings.pitch_m / (2.0 * math.pi)
        self.v, self.w_max, self.R = (
            settings.speed_m_s,
            2.0 * math.pi * settings.max_turn_hz,
            settings.radius_m,
        )
        self.phi = 0.0

    def _rate(self, phi: float) -> float:
        return min(self.w_max, self.v / math.hypot(self.b * phi, self.b))

    def next(self, dt: float) -> np.ndarray | None:
        """The goal after ``dt`` more (None once the spiral leaves the search radius)."""
        # the arc length of r = b phi is ds = sqrt(r^2 + b^2) dphi; the rate at the step's midpoint (2nd order)
        half = self.phi + 0.5 * dt * self._rate(self.phi)
        self.phi += dt * self._rate(half)
        r = self.b * self.phi
        if r > self.R:
            return None
        return np.array([r * math.cos(self.phi), r * math.sin(self.phi)])


class RandomGoals:
    """The lecture's stochastic search: x, y ← x0, y0 + eps, eps uniform in the disc of the search radius,
    a new goal once the attractor has reached the last (within 0.1 mm, nearly at rest)."""

    def __init__(self, settings: SearchSettings) -> None:
        self.rng = np.random.default_rng(settings.seed)
        self.R = settings.radius_m
        self.goal = np.zeros(2)

    def next(self, y: np.ndarray, speed: float) -> np.ndarray:
        if np.hypot(*(y - self.goal)) < 1e-4 and speed < 1e-3:
            r, a = self.R * math.sqrt(self.rng.uniform()), self.rng.uniform(0.0, 2.0 * math.pi)
            self.goal = np.array([r * math.cos(a), r * math.sin(a)])
        return self.goal


def _gains(base: AdmittanceGains, stiffness: tuple[float, float, float], damping_z: float) -> AdmittanceGains:
    damping = (*base.damping[:2], damping_z, *base.damping[3:])
    return replace(base, stiffness=stiffness + tuple(base.stiffness[3:]), damping=damping)


class Search(Hybrid):
    """Approach, contact detection, spiral/random search, insertion (see the module docstring)."""

    name = "search"
    needs_wrench = NEEDS_WRENCH

    def __init__(self, settings: SearchSettings | None = None) -> None:
        self.search = settings or SearchSettings()
        super().__init__(self.search.hybrid)

    # --- episode ---------------------------------------------------------------------------------------
    def begin(self, plan: Plan, robot: Kinematics | None, dt: float) -> None:
        super().begin(plan, robot, dt)
        st, base = self.search, self.settings.gains
        # search: a spring in x, y to the attractor; confirm: compliant in x, y; both force-controlled in z
        self.press_adm = Admittance(_gains(base, (st.lateral_k, st.lateral_k, 0.0), st.press_damping), dt)
        self.confirm_adm = Admittance(_gains(base, (0.0, 0.0, 0.0), st.press_damping), dt)
        self.phase = PHASE_APPROACH
        self.rim_nominal = float(self.map.axial[-1] + st.depth_m) if st.depth_m is not None else None
        # the plan's vertical speed per unit of time index, for the slow touch-down near the rim
        self.vz = np.gradient(self.map.axial, self.traj.t)
        self.above = 0
        self.entered = False
        self.s_contact: float | None = None
        self.s_entry: float | None = None  # time index at which the peg entered the bore
        self.entry_push = np.zeros(2)
        self.x_at_drop = np.zeros(2)
        self.flat: bool | None = None  # was the contact on the flat top (True) or on the chamfer (False)?
        self.rim_measured: float | None = None
        self.disp = np.zeros(2)  # search displacement of the tool from the contact point (attractor)
        self.z_shift = 0.0
        self.t_contact: float | None = None
        self.z_surface: float | None = None
        self.t_found: float | None = None
        self.t_phase = 0.0
        self.path_m = 0.0
        self.rejected = 0
        self.rejected_at: np.ndarray | None = None  # where the attractor was at the last rejected candidate
        self.found_xy: list[float] | None = None
        self.lateral_at_drop: list[float] | None = None
        self.outcome = "no contact"

    def _tool_z(self, q: np.ndarray) -> float:
        return self.tool_axial(q)

    def _press_reference(self) -> np.ndarray:
        f = np.zeros(6)
        f[2] = self.search.press_n
        return f

    def _command(self, dx: np.ndarray, dv: np.ndarray, rate: float, phase: int) -> Command:
        dx, dv = dx.copy(), dv.copy()
        dx[:2] += self.disp
        if self.phase in (PHASE_SEARCH,):
            dv[:2] += self.attractor.velocity
        dx[2] += self.z_shift
        q, qd = self.map.joints(self.s, dx, dv, rate)
        return Command(q, self.velocity_step(qd), self.s, rate, dx[:3].copy(), phase)

    def step(self, tick: Tick) -> Command | End:
        if self.phase == PHASE_APPROACH:
            return self._approach(tick)
        if self.phase == PHASE_SEARCH:
            return self._search(tick)
        return self._insert(tick)

    # --- phases --------------------------------------------------------------------------------------------
    def _approach(self, tick: Tick) -> Command | End:
        st = self.search
        f_ref = self.reference(self.s)
        dx, dv, wf = self.force.step(self.wrench(tick), f_ref)
        self.rotate(tick.q, wf, dx, dv)
        z = self._tool_z(tick.q)
        if self.rim_nominal is not None:
            over_rim = z > self.rim_nominal + self.goal_offset_z() - st.rim_band_m
        else:  # no rim height: a contact is the surface's while the plan still has far to descend
            over_rim = float(np.interp(self.s, self.traj.t, self.map.axial)) - self.map.axial[-1] > st.gate_m
        self.above = self.above + 1 if (wf[2] - f_ref[2] > st.contact_n and over_rim) else 0
        ended = self.s >= self.traj.duration
        if self.above >= st.contact_ticks or (ended and over_rim and self.rim_nominal is not None):
            return self._start_search(tick, dx, dv, z, touched=self.above >= st.contact_ticks)
        if ended and self.done:
            return End()
        rate = min(self.rate(tick.q), self._touch_rate(z))
        cmd = self._command(dx, dv, rate, PHASE_SETTLE if ended else PHASE_APPROACH)
        self.advance(rate)
        if not self.entered and not over_rim:  # in the bore without a contact on the surface
            self.entered = True
            self.s_entry = self.s
        if self.done:
            self.outcome = "inserted without contact"
        return cmd

    def _touch_rate(self, z: float) -> float:
        """ds/dt that keeps the descent slow where the peg may meet something: at ``touch_speed_m_s`` from
        ``touch_above_m`` above the rim to ``rim_band_m`` below it (the surface or the chamfer), at
        ``seat_speed_m_s`` over the last ``touch_above_m`` above the bottom (``depth_m`` below the rim: the
        seat), widened by ``rim_band_m`` while the rim is only the nominal model's; 1 elsewhere and without a
        depth."""
        st = self.search
        if self.rim_nominal is None:
            return 1.0
        measured = self.rim_measured is not None
        rim = self.rim_measured if measured else self.rim_nominal + self.goal_offset_z()
        bottom = rim - st.depth_m
        seat = st.touch_above_m + (0.0 if measured else st.rim_band_m)
        if rim - st.rim_band_m < z < rim + st.touch_above_m:
            speed = st.touch_speed_m_s
        elif z < bottom + seat:
            speed = st.seat_speed_m_s
        else:
            return 1.0
        vz = abs(float(np.interp(self.s, self.traj.t, self.vz)))
        return 1.0 if vz <= speed else speed / vz

    def _start_search(self, tick: Tick, dx: np.ndarray, dv: np.ndarray, z: float, touched: bool) -> Command:
        """Stop the time index; switch to force control in z and the search pattern."""
        self.t_contact = tick.t
        self.s_contact = self.s
        self.z_surface = z if touched else None  # without contact: moving down until it touches
        self.phase = PHASE_SEARCH
        self.t_phase = tick.t
        self.confirming: float | None = None
        adm = self.force.adm
        self.press_adm.x, self.press_adm.v = adm.x.copy(), adm.v.copy()
        self.attractor = PointAttractor(self.search.attractor_tau_s, self.dt, np.zeros(2))
        self.pattern = Spiral(self.search) if self.search.pattern == "spiral" else RandomGoals(self.search)
        self.outcome = "searching"
        return self._command(dx, dv, 0.0, PHASE_SEARCH)

    def _search(self, tick: Tick) -> Command | End:
        st = self.search
        if tick.t - self.t_phase > st.time_limit_s:
            self.outcome = "not found"
            return End(
                STOP_SEARCH, f"no hole found within {1000 * st.radius_m:g} mm in {st.time_limit_s:g} s"
            )
        wf = self.force.lowpass(self.wrench(tick))
        z = self._tool_z(tick.q)
        if self.z_surface is None:  # moving down to the surface first
            if wf[2] > st.contact_n:
                self.z_surface = z
            adm = self.press_adm
            x, xv = adm.step(wf[: adm.gains.n], self._press_reference()[: adm.gains.n])
            return self._turned_command(tick, wf, x, xv)
        drop = self.z_surface - z
        if self.confirming is None:
            if drop >= st.drop_m and self._new_spot():  # height criterion: candidate, stop, go compliant
                self.confirming = tick.t
                if self.flat is None:  # the first drop this soon: the contact was on the chamfer, not the top
                    self.flat = tick.t - self.t_contact > st.flat_s
                self.attractor.stop_here()
                self.confirm_adm.x, self.confirm_adm.v = self.press_adm.x.copy(), self.press_adm.v.copy()
                self.x_at_drop = self.confirm_adm.x[:2].copy()
                self.lateral_at_drop = [float(wf[0]), float(wf[1])]
            else:
                goal = (
                    self.pattern.next(self.dt)
                    if isinstance(self.pattern, Spiral)
                    else self.pattern.next(self.attractor.y, float(np.hypot(*self.attractor.velocity)))
                )
                if goal is None:
                    self.outcome = "not found"
                    return End(STOP_SEARCH, f"no hole found within {1000 * st.radius_m:g} mm (spiral ended)")
                before = self.disp.copy()
                self.disp = self.attractor.step(goal)
                self.path_m += float(np.hypot(*(self.disp - before)))
        if self.confirming is not None:
            if drop >= st.confirm_m:  # lateral criterion met: the chamfer carried the peg into the bore
                return self._start_insert(tick, wf)
            if tick.t - self.confirming > st.confirm_s:  # only the chamfer's edge: search on
                self.flat = True if self.flat is None else self.flat
                self.confirming = None
                self.rejected += 1
                self.rejected_at = self.disp.copy()
                self.press_adm.x, self.press_adm.v = self.confirm_adm.x.copy(), self.confirm_adm.v.copy()
        adm = self.confirm_adm if self.confirming is not None else self.press_adm
        x, xv = adm.step(wf[: adm.gains.n], self._press_reference()[: adm.gains.n])
        return self._turned_command(tick, wf, x, xv)

    def _new_spot(self) -> bool:
        """A candidate only where none was rejected: half a pitch on from the last rejected one. Without it a
        peg resting in the chamfer (still below the drop height after a rejection) was taken up again at the
        next tick, and the search cycled at one spot, 0.6 s per candidate, until its time ran out."""
        if self.rejected_at is None:
            return True
        return float(np.hypot(*(self.disp - self.rejected_at))) >= 0.5 * self.search.pitch_m

    def _turned_command(self, tick: Tick, wf: np.ndarray, x: np.ndarray, xv: np.ndarray) -> Command:
        """The search phase's command: the translational offset ``x``, ``xv`` and, with the rotational
        admittance, its turn. It turns in every phase, not only in the bore: a misaligned peg may enter the
        bore during the approach and jam there, taken for a surface (a tilt unknown to the plan), and only the
        turn frees it; on a surface the torque about the tip is the edge's press, which turns the peg flush
        with the face, towards the hole's axis."""
        dx, dv = self._pad(x), self._pad(xv)
        self.rotate(tick.q, wf, dx, dv)
        return self._command(dx, dv, 0.0, PHASE_SEARCH)

    def _pad(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros(6)
        out[: len(x)] = x
        return out

    def goal_offset_z(self) -> float:
        """What else moves the plan's goal height [m] (none here; ILC's learned term does)."""
        return 0.0

    def _start_insert(self, tick: Tick, wf: np.ndarray) -> Command:
        st = self.search
        self.t_found = tick.t
        self.s_entry = self.s
        self.found_xy = [float(v) for v in (self.disp + self.confirm_adm.x[:2])]
        # how far the chamfer pushed the compliant peg on its way into the bore (towards the hole's axis)
        self.entry_push = self.confirm_adm.x[:2] - self.x_at_drop
        self.outcome = "found"
        self.phase = PHASE_INSERT
        # the hybrid admittance takes over from the compliant one's state (the offset is continuous)
        self.force.adm.x, self.force.adm.v = self.confirm_adm.x.copy(), self.confirm_adm.v.copy()
        self.force.lowpass.reset(wf)
        if st.depth_m is not None and self.z_surface is not None:
            # the demonstrated depth below the measured surface, instead of the nominal model's goal height;
            # a first touch on the chamfer lies 0-1 mm below the rim: its middle is the estimate
            rim = self.z_surface + (0.0 if self.flat else 0.5 * scenario.HOLE_CHAMFER)
            self.rim_measured = rim
            want = rim - st.depth_m
            goal = self.map.axial[-1] + self.goal_offset_z()
            shift = float(np.clip(want - goal, -st.max_depth_shift_m, st.max_depth_shift_m))
            self.z_shift = shift
            self.force.adm.x[2] -= shift  # keep the command where it is now; the spring moves it
        return self._insert(tick)

    def _insert(self, tick: Tick) -> Command | End:
        if self.done:
            self.outcome = "inserted" if self.t_found is not None else self.outcome
            return End()
        rate = min(self.rate(tick.q), self._touch_rate(self._tool_z(tick.q)))
        dx, dv, wf = self.force.step(self.wrench(tick), self.reference(self.s))
        # in the bore the walls' torque about the tip turns a misaligned peg towards the axis (with
        # HybridSettings.rotational, as in every phase before)
        self.rotate(tick.q, wf, dx, dv)
        cmd = self._command(dx, dv, rate, PHASE_SETTLE if self.s >= self.traj.duration else PHASE_INSERT)
        self.advance_or_wait(rate)  # with the rotational admittance the settle waits for the turn
        return cmd

    def result(self) -> dict[str, Any]:
        found = self.t_found is not None and self.t_contact is not None
        return {
            "outcome": self.outcome,
            "contact_t_s": self.t_contact,
            "surface_z_m": self.z_surface,
            "contact_on": None if self.flat is None else ("top" if self.flat else "chamfer"),
            "rim_z_m": self.rim_measured,
            "search_s": self.t_found - self.t_contact if found else None,
            "path_m": self.path_m,
            "found_xy_m": self.found_xy,
            "lateral_force_at_drop_n": self.lateral_at_drop,
            "rejected_candidates": self.rejected,
            "entry_push_xy_m": [float(v) for v in self.entry_push],
            "depth_shift_m": self.z_shift,
            "turn_wait_s": self.turn_wait * self.dt,
        }


def make(settings: dict[str, Any]) -> Search:
    st = settings.get("search") or SearchSettings()
    if "hybrid" in settings and settings["hybrid"] is not None:
        st = st.with_(hybrid=settings["hybrid"])
    return Search(st)
