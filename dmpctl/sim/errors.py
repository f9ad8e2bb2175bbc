"""Error sources of the simulated robot: every way the sim differs from what the pipeline believes.

Kinematic calibration error, the hole-position (and yaw) estimate error, sensor noise, bias and drift, and
grasp compliance, all seeded. The calibration defaults are a choice, not a measurement of a UR5: they make
simulated position control reproduce the thesis's rates; ``SimErrors.scaled`` varies them. Why each matters
and how the defaults were chosen: docs/design/simulated-cell.md, "Error sources in the code", and
docs/design/results.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

#: Bodies of the kinematic chain whose offset (``<joint><origin xyz>`` in the URDF) gets a calibration error.
CHAIN_BODIES: tuple[str, ...] = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
    "tool0",
)

# --- defaults, in one place with their reasons ------------------------------------------------------------
# The generic URDF is not the robot: every UR is calibrated in the factory and the UR ROS driver's
# documentation warns that without that calibration "end effector positions might be off in the magnitude
# of centimeters". What matters for generalisation is not that absolute error (it cancels at the taught
# hole) but how fast it *changes* with the pose: ≈0.24 % of the distance per mm of body-offset error and
# ≈0.1-0.2 % per 0.1° of joint zero offset (measured in this sim, one error at a time). Only the shoulder-pan
# offset makes that growth the same in every direction; the others grow along one direction, which is why
# success at a radius depends on the direction, as in the thesis (62.5 % at 90 mm).
#: Body-offset error [mm] per chain body (7 bodies, random directions).
DEFAULT_LINK_MM = 2.0
#: Joint zero offset [deg]: standard deviation of a Gaussian per joint (the RMS of the earlier fixed ±0.7°).
#: With 2 mm above: absolute tip errors of about a centimetre (the "centimeters" of an uncalibrated UR), and a
#: nominal-IK lateral tip error that is inside the clearance at 30 mm from the taught hole and past where
#: position control jams at 150 mm (numbers: DEFAULTS_NOTE).
DEFAULT_JOINT_OFFSET_DEG = 0.7
#: Hole-position error [mm]: a drilled plate measured with a ruler / a touch-up with the robot (~0.2 mm). It
#: does not grow with distance, so on its own it must not spoil the 30 mm holes.
DEFAULT_HOLE_ESTIMATE_MM = 0.2
#: Hole-yaw error [deg], the largest (uniform in ±): the yaw of a plate is found by touching two points of its
#: edge; with the 0.2 mm position error at each of two points 60 mm apart (the 80 mm block's side, less its
#: corners) the edge's direction is off by at most atan(2 × 0.2 / 60) = 0.38°. A tenth of the ±5.4° the
#: square peg fits the bore with (dmpctl.pegs), so on its own it must not spoil an insertion.
HOLE_YAW_TOUCH_BASE_MM = 60.0
DEFAULT_HOLE_YAW_DEG = float(np.degrees(np.arctan(2 * DEFAULT_HOLE_ESTIMATE_MM / HOLE_YAW_TOUCH_BASE_MM)))
#: FT300 noise, 1-sigma per 100 Hz sample: the order of its quoted 0.1 N resolution; the torque value is an
#: assumption of the same order (0.1 N at the 50 mm lever of the peg), not a datasheet number.
DEFAULT_FORCE_NOISE_N = 0.1
DEFAULT_TORQUE_NOISE_NM = 0.005
#: Sensor bias [N] (1-sigma per force axis, a constant of this robot's sensor; torques get it × 50 mm). 0: the
#: FT300 is zeroed before every recording and execution (its "zero" command, as its manual instructs; the
#: execution loop tares as well). A bias left in a recording ends up in the learned force profile.
DEFAULT_FORCE_BIAS_N = 0.0
#: Sensor drift [N/s] (1-sigma of a linear drift rate per force axis and episode; torques × 50 mm). 0 by
#: default: Robotiq publishes no drift figure, and over a 10 s episode after a tare a strain-gauge sensor's
#: thermal drift is far below the 0.5 N dead-band of the controller. Set it to test that claim.
DEFAULT_FORCE_DRIFT_N_PER_S = 0.0
#: Grasp compliance [deg per N·m] of the peg in the gripper (0 = rigid, the default: the thesis's gripper
#: holds the peg firmly, and we have no measurement of its stiffness). 1 °/N·m lets a 5 N side force on the
#: peg's tip (0.25 N·m at the 50 mm lever) turn it by 0.25°, 0.2 mm at the tip.
DEFAULT_GRASP_COMPLIANCE_DEG_PER_NM = 0.0

DEFAULTS_NOTE = """\
Measured with these defaults: bench/bench_sim.py (make bench) prints the nominal-IK lateral tip error at
30, 90 and 150 mm from the taught hole over robots 0-4 × 8 directions (exactly 0 at the taught hole), and how
far off a straight vertical insertion still goes in; the README's error-magnitude table runs the whole
pipeline at 0.5x, 1x and 2x these calibration errors.
"""

# Seed streams: independent generators for each error source, so enabling one does not change another.
_STREAM_KINEMATICS = 1
_STREAM_HOLE = 2
_STREAM_NOISE = 3
_STREAM_BIAS = 4
_STREAM_DRIFT = 5
_STREAM_HOLE_YAW = 6
#: Lever that turns a force bias or drift into the torque's [m] (the peg's length: the order of the tool's).
_TORQUE_LEVER_M = 0.05


def _unit_vectors(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@dataclass(frozen=True)
class SimErrors:
    """Seeded, configurable error sources of one simulated robot (all magnitudes >= 0; 0 disables one)."""

    seed: int = 0
    link_mm: float = DEFAULT_LINK_MM
    joint_offset_deg: float = DEFAULT_JOINT_OFFSET_DEG
    hole_estimate_mm: float = DEFAULT_HOLE_ESTIMATE_MM
    force_noise_n: float = DEFAULT_FORCE_NOISE_N
    torque_noise_nm: float = DEFAULT_TORQUE_NOISE_NM
    force_bias_n: float = DEFAULT_FORCE_BIAS_N
    force_drift_n_per_s: float = DEFAULT_FORCE_DRIFT_N_PER_S
    grasp_compliance_deg_per_nm: float = DEFAULT_GRASP_COMPLIANCE_DEG_PER_NM
    hole_yaw_deg: float = DEFAULT_HOLE_YAW_DEG

    def __post_init__(self) -> None:
        for name in (
            "link_mm", "joint_offset_deg", "hole_estimate_mm", "force_noise_n", "torque_noise_nm",
            "force_bias_n", "force_drift_n_per_s", "grasp_compliance_deg_per_nm", "hole_yaw_deg",
        ):  # fmt: skip
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f"SimErrors.{name} must be a finite number >= 0, got {value!r}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"SimErrors.seed must be an integer >= 0, got {self.seed!r}")

    @classmethod
    def none(cls, seed: int = 0) -> SimErrors:
        """The ideal robot: true kinematics = nominal URDF, holes exactly where told, noise-free sensor."""
        return cls(seed, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def with_(self, **changes: float) -> SimErrors:
        """A copy with some fields changed, e.g. ``errors.with_(hole_estimate_mm=0)``."""
        return replace(self, **changes)

    def scaled(self, factor: float) -> SimErrors:
        """The same robot with every calibration error (links, joint zeros, hole estimate and yaw) times ``factor``.

        Directions and signs stay those of ``seed``: only the magnitude changes. The sensor is not scaled.
        """
        if not np.isfinite(factor) or factor < 0.0:
            raise ValueError(f"error scale must be a finite number >= 0, got {factor!r}")
        return replace(
            self,
            link_mm=self.link_mm * factor,
            joint_offset_deg=self.joint_offset_deg * factor,
            hole_estimate_mm=self.hole_estimate_mm * factor,
            hole_yaw_deg=self.hole_yaw_deg * factor,
        )

    @property
    def kinematic(self) -> bool:
        """True if the simulated kinematics differ from the nominal URDF."""
        return self.link_mm > 0.0 or self.joint_offset_deg > 0.0

    def body_offsets(self) -> dict[str, np.ndarray]:
        """Displacement [m] added to each chain body's offset, in its parent body's frame."""
        rng = np.random.default_rng([self.seed, _STREAM_KINEMATICS])
        dirs = _unit_vectors(rng, len(CHAIN_BODIES), 3)
        return {name: self.link_mm * 1e-3 * d for name, d in zip(CHAIN_BODIES, dirs, strict=True)}

    def joint_offsets(self) -> np.ndarray:
        """Joint zero offsets [rad], shape (6,): the true link angle is the encoder reading plus this.

        Gaussian, standard deviation ``joint_offset_deg`` per joint (a calibration error has a size as well as
        a sign: with fixed ±σ offsets most robots shared one tool orientation error).
        """
        rng = np.random.default_rng([self.seed, _STREAM_KINEMATICS])
        rng.normal(size=(len(CHAIN_BODIES), 3))  # skip the body-offset draws: same stream, fixed layout
        return np.deg2rad(self.joint_offset_deg) * rng.normal(size=6)

    def hole_offset(self, rim_base: np.ndarray) -> np.ndarray:
        """Where the true hole is relative to the one the pipeline names [m], base frame, horizontal.

        A function of (seed, hole position rounded to 0.1 mm) only, so every visit of a hole sees the same
        hole, whatever the order of the episodes.
        """
        rim = np.asarray(rim_base, dtype=float).reshape(3)
        key = [int(round(v * 1e4)) + 10**8 for v in rim]  # non-negative ints for SeedSequence
        rng = np.random.default_rng([self.seed, _STREAM_HOLE, *key])
        d = _unit_vectors(rng, 1, 2)[0]
        return self.hole_estimate_mm * 1e-3 * np.array([d[0], d[1], 0.0])

    def hole_yaw_offset(self, rim_base: np.ndarray) -> float:
        """How far a square hole is turned about the vertical beyond what the pipeline is told [rad]: uniform in
        ±``hole_yaw_deg``, a function of (seed, hole position rounded to 0.1 mm) like :meth:`hole_offset`."""
        rim = np.asarray(rim_base, dtype=float).reshape(3)
        key = [int(round(v * 1e4)) + 10**8 for v in rim]
        rng = np.random.default_rng([self.seed, _STREAM_HOLE_YAW, *key])
        return float(np.deg2rad(self.hole_yaw_deg) * rng.uniform(-1.0, 1.0))

    def noise_rng(self, run_seed: int) -> np.random.Generator:
        """Generator of the sensor noise of one run (``run_seed`` picks the run, ``seed`` the robot)."""
        return np.random.default_rng([self.seed, _STREAM_NOISE, int(run_seed)])

    def sensor_bias(self) -> np.ndarray:
        """This robot's constant F/T bias (fx, fy, fz, tx, ty, tz) [N, N·m], sensor frame."""
        rng = np.random.default_rng([self.seed, _STREAM_BIAS])
        sigma = self.force_bias_n * np.array(
            [1.0, 1.0, 1.0, _TORQUE_LEVER_M, _TORQUE_LEVER_M, _TORQUE_LEVER_M]
        )
        return rng.normal(size=6) * sigma

    def sensor_drift(self, run_seed: int) -> np.ndarray:
        """Linear drift rate (6,) [N/s, N·m/s] of the F/T reading during run ``run_seed``, sensor frame."""
        rng = np.random.default_rng([self.seed, _STREAM_DRIFT, int(run_seed)])
        lever = _TORQUE_LEVER_M
        return rng.normal(size=6) * self.force_drift_n_per_s * np.array([1.0, 1.0, 1.0, lever, lever, lever])
