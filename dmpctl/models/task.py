"""``--space task``: the tool point's position and orientation learned in the robot base frame.

Fit (the thesis's first phase, also the first phase of the joint chain, :mod:`dmpctl.models.joint`): start,
goal and duration are averaged, each demonstration's target forcing term is time-aligned (stretched, or
DTW-warped) to a common length and the aligned terms are averaged before one regression
(:func:`dmpctl.dmp.multi.fit_multi`). Orientation as a quaternion DMP (default) or as unwrapped XYZ Euler
angles (the thesis). The base-frame force profile is learned the same way when the demonstrations have one.

Generate: the position DMP is rolled out towards each hole, the orientation DMP towards the tool-down pose,
and IK is solved along the path (the second generalisation strategy); ``--start/--goal/--obstacle`` make one
pose-to-pose movement instead (``trajectory.csv``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.errors import DataError, UnreachableError
from dmpctl.models.base import (
    FitOptions,
    FitSettings,
    Fitted,
    GenerateOptions,
    GridPlan,
    Model,
    Provenance,
    Trajectory,
    dmp_row,
    vector,
)
from dmpctl.scenario import RATE_HZ, TOOL_DOWN

#: Every generated trajectory is sampled at the robot's 100 Hz waypoint rate, whatever the demos' rate was.
DT = 1.0 / RATE_HZ
#: Sample time of the equivalent trajectory (the robot's 100 Hz waypoint rate).
EQUIVALENT_DT = 0.01
POSITION = ("x", "y", "z")
EULER = ("rx", "ry", "rz")
QUAT = ("qw", "qx", "qy", "qz")
FORCES = ("fx", "fy", "fz")
#: Holes whose joint trajectories are held in memory at once (1000 holes x 1054 samples x 12 = 100 MB).
CHUNK = 100


# ----------------------------------------------------------------------------------- what is recorded
@dataclass(frozen=True)
class Taught:
    """The taught movement's poses (tool point in the base frame) and its joints at the start and the goal:
    joint models, the equivalent trajectory's ends; task models, IK of the start and goal poses on the
    demonstrations' branch (None for pose-only demonstrations)."""

    start_position: np.ndarray
    start_rotation: np.ndarray
    goal_position: np.ndarray
    goal_rotation: np.ndarray
    demo_goal_z: np.ndarray
    q_start: np.ndarray | None = None
    q_goal: np.ndarray | None = None

    @property
    def hole(self) -> np.ndarray:
        """The taught hole: the goal position at the mean demonstrated goal height."""
        p = self.goal_position.copy()
        if self.demo_goal_z.size:
            p[2] = float(np.mean(self.demo_goal_z))
        return p

    def to_dict(self) -> dict[str, Any]:
        d = {
            "start_position": self.start_position.tolist(),
            "start_rotation": self.start_rotation.tolist(),
            "goal_position": self.goal_position.tolist(),
            "goal_rotation": self.goal_rotation.tolist(),
            "demo_goal_z": self.demo_goal_z.tolist(),
        }
        if self.q_start is not None and self.q_goal is not None:
            d.update(q_start=self.q_start.tolist(), q_goal=self.q_goal.tolist())
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Taught:
        def arr(key: str, shape: tuple[int, ...] | None = None) -> np.ndarray | None:
            if key not in d:
                return None
            a = np.asarray(d[key], dtype=float)
            if shape is not None and a.shape != shape:
                raise ValueError(f"taught/{key} has shape {a.shape}, expected {shape}")
            return a

        return cls(
            arr("start_position", (3,)), arr("start_rotation", (3, 3)), arr("goal_position", (3,)),
            arr("goal_rotation", (3, 3)), np.asarray(d.get("demo_goal_z", []), dtype=float),
            arr("q_start"), arr("q_goal"),
        )  # fmt: skip


@dataclass(frozen=True)
class RobotRef:
    """The robot a model was fitted with (``robot`` in the JSON, :meth:`RobotModel.describe`)."""

    urdf: str
    urdf_sha256: str | None
    base_frame: str
    tip_frame: str
    tcp: tuple[float, float, float]
    description: dict[str, Any]

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RobotRef:
        return cls(str(d["urdf"]), d.get("urdf_sha256"), str(d["base_frame"]), str(d["tip_frame"]),
                   tuple(float(v) for v in d["tcp"]), dict(d))  # fmt: skip

    def load(self, model_path: Path):
        """The robot model; the default UR5 is found again on a machine with another venv (same sha256). The
        chain recorded at fit time is used when the URDF is unchanged (no Pinocchio: RobotModel.load)."""
        from dmpctl.io.files import sha256_file
        from dmpctl.robot.model import RobotModel

        urdf = Path(self.urdf)
        if not urdf.exists():
            from dmpctl.robot.urdf import ur5_urdf_path  # importlib.metadata: only when it is needed

            default = ur5_urdf_path()
            if sha256_file(default) != self.urdf_sha256:
                raise DataError(model_path, f"robot URDF {urdf} not found (and not the bundled UR5)")
            urdf = default
        try:
            return RobotModel.load(
                urdf=urdf, base_frame=self.base_frame, tip_frame=self.tip_frame, tcp=self.tcp,
                recorded=self.description,
            )  # fmt: skip
        except ValueError as exc:
            raise DataError(model_path, str(exc)) from None


@dataclass(frozen=True)
class DemoInfo:
    path: str
    duration_s: float
    samples: int


# ---------------------------------------------------------------------------------------- the fit
@dataclass
class TaskFit:
    """The task-space phase: the position (+ Euler) DMP, the quaternion DMP and their equivalent trajectory."""

    position: Any  # DMPModel: x, y, z (+ rx, ry, rz with Euler orientation)
    orientation: Any  # QuaternionDMP | None
    t: np.ndarray  # the equivalent trajectory, 100 Hz over tau
    p: np.ndarray
    rot: np.ndarray
    rmse_mm: float


def reproduction_rmse(model, demos: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Mean over demonstrations of the RMSE of the model rolled out at each one's own start, goal and duration."""
    from dmpctl.dmp import rollout

    errs = []
    for t, y in demos:
        tau = float(t[-1] - t[0])
        yd0 = model.start_velocity(y[0], y[-1], tau)  # as generate starts it (models.raw.start_velocity)
        r = rollout(model, y0=y[0], g=y[-1], tau=tau, dt=model.dt, n_steps=len(t) - 1, yd0=yd0)
        errs.append(float(np.sqrt(np.mean((r.y - y) ** 2))))
    return float(np.mean(errs))


def pad_to(y: np.ndarray, n: int) -> np.ndarray:
    """Hold the last (settled) sample so two rollouts of different tail length share one time base."""
    if len(y) >= n:
        return y[:n]
    return np.concatenate([y, np.repeat(y[-1:], n - len(y), axis=0)])


def _first_dofs(model, d: int):
    """The first ``d`` DOFs of a model (the position part of a position + Euler model)."""
    return dataclasses.replace(
        model, y0=model.y0[:d], g=model.g[:d], weights=model.weights[:d], dof_names=model.dof_names[:d],
        dof_scaling=model.dof_scaling[:d], amplitude=model.amplitude[:d], settle_tol=model.settle_tol[:d],
        yd0=model.yd0[:d],
    )  # fmt: skip


def fit_task_phase(demos, options: FitOptions) -> TaskFit:
    from dmpctl.dmp import quaternion as qdmp
    from dmpctl.dmp import rollout
    from dmpctl.dmp.lie import quat_to_matrix
    from dmpctl.dmp.multi import fit_multi

    fm = options.formulation()
    euler = options.orientation == "euler"
    cols = POSITION + EULER if euler else POSITION
    series = [(d.t, d.values(cols)) for d in demos]
    pos = fit_multi(series, fm, align=options.align, dof_names=list(cols))
    # The equivalent trajectory lasts the average duration tau, sampled at 100 Hz: it is what the joint DMP
    # learns, so it must not carry a settling tail (that would stretch the joint DMP's tau and slow its
    # response to new goals; the task DMP is already within its fit error of the goal at tau).
    n = int(round(pos.tau / EQUIVALENT_DT))
    r = rollout(pos, dt=EQUIVALENT_DT, n_steps=n)
    rmse_mm = 1000 * reproduction_rmse(_first_dofs(pos, 3), [(t, y[:, :3]) for t, y in series])
    if euler:
        from scipy.spatial.transform import Rotation

        rot = Rotation.from_euler("xyz", r.y[:, 3:]).as_matrix()
        return TaskFit(pos, None, r.t, r.y[:, :3], rot, rmse_mm)
    orient = qdmp.fit_multi([(d.t, d.values(QUAT)) for d in demos], options.manifold_formulation())
    o = qdmp.rollout(orient, tau=pos.tau, dt=EQUIVALENT_DT, settle=False)
    rot = quat_to_matrix(pad_to(o.q, len(r.t)))
    return TaskFit(pos, orient, r.t, r.y, rot, rmse_mm)


def fit_forces(demos, options: FitOptions) -> tuple[Any, float] | None:
    """The base-frame force profile, or None when the demonstrations were recorded without a force sensor."""
    from dmpctl.dmp.multi import fit_multi

    if not all(d.has(FORCES) for d in demos):
        return None
    series = [(d.t, d.values(FORCES)) for d in demos]
    model = fit_multi(series, options.formulation(), align=options.align, dof_names=list(FORCES))
    return model, reproduction_rmse(model, series)


def load_kinematic_demos(inputs: list[Path], robot) -> list:
    """Task-space demonstrations with the same columns (forces in all of them or in none)."""
    from dmpctl.stages.demos import load_demo

    demos = [load_demo(p, robot) for p in inputs]
    need = list(POSITION + QUAT + EULER)
    for d in demos:
        missing = [c for c in need if not d.has((c,))]
        if missing:
            raise DataError(d.path, f"missing column(s) {', '.join(missing)}")
    with_force = [d for d in demos if d.has(FORCES)]
    if with_force and len(with_force) < len(demos):
        without = next(d for d in demos if not d.has(FORCES))
        raise DataError(
            without.path, f"has no force columns (fx, fy, fz) but {with_force[0].path} has: record all "
            "demonstrations with the force sensor or none",
        )  # fmt: skip
    _refuse_all_still(demos, list(robot.joint_names))
    return demos


def _refuse_all_still(demos: list, joints: list[str]) -> None:
    """Demonstrations in which nothing moves (a recording started and stopped at rest) teach no motion."""
    from dmpctl.io.resample import IDLE_TOL_M, IDLE_TOL_RAD, is_still

    def still(d) -> bool:
        q = d.values(joints) if d.has(joints) else None
        return is_still(q, None if q is not None else d.values(POSITION + QUAT))

    if demos and all(map(still, demos)):
        names = ", ".join(str(d.path) for d in demos[:4]) + (
            f" and {len(demos) - 4} more" if len(demos) > 4 else ""
        )
        raise DataError(
            demos[0].path,
            f"nothing moves in any demonstration ({names}): every joint (or the tool, without joints) stays "
            f"within {IDLE_TOL_RAD:g} rad ({IDLE_TOL_M * 1e3:g} mm) of its rest; nothing to learn",
        )


# --------------------------------------------------------------------------------------- the model
@dataclass
class TaskModel(Model):
    """Position (+ Euler) DMP, quaternion DMP, force DMP (None without a force sensor), the taught poses."""

    space = "task"
    needs_robot = True

    position: Any  # DMPModel
    #: QuaternionDMP, or its JSON block until first used (its module imports scipy.interpolate, which generate
    #: for a joint model never needs), or None (Euler models keep rx, ry, rz in ``position``)
    orientation_dmp: Any
    force: Any  # DMPModel | None
    taught: Taught
    robot: RobotRef
    demos: tuple[DemoInfo, ...]
    orientation_kind: str

    @property
    def orientation(self):
        """The quaternion DMP (QuaternionDMP) or None."""
        if isinstance(self.orientation_dmp, dict):
            from dmpctl.dmp import quaternion as qdmp

            self.orientation_dmp = qdmp.QuaternionDMP.from_dict(self.orientation_dmp)
        return self.orientation_dmp

    # ------------------------------------------------------------------ fit
    @classmethod
    def fit(cls, inputs, options, robot, step) -> Fitted:
        demos = load_kinematic_demos(inputs, robot)
        step()
        tf = fit_task_phase(demos, options)
        step()
        forces = fit_forces(demos, options)
        model = cls(**cls._common(tf, forces, demos, robot, options, _ends_on_demo_branch(demos, tf, robot)))
        return Fitted(
            model, model._rows(tf, forces), _figures(demos, tf, None, forces, robot), _notes(forces)
        )

    @staticmethod
    def _common(tf: TaskFit, forces, demos, robot, options: FitOptions, q_eq=None) -> dict[str, Any]:
        taught = Taught(
            tf.p[0].copy(), tf.rot[0].copy(), tf.p[-1].copy(), tf.rot[-1].copy(),
            np.array([float(d.values(("z",))[-1, 0]) for d in demos]),
            None if q_eq is None else q_eq[0].copy(), None if q_eq is None else q_eq[-1].copy(),
        )  # fmt: skip
        return {
            "settings": options.settings(), "provenance": None, "position": tf.position,
            "orientation_dmp": tf.orientation, "force": None if forces is None else forces[0], "taught": taught,
            "robot": RobotRef.from_dict(robot.describe()),
            "demos": tuple(DemoInfo(str(d.path), float(d.t[-1]), len(d.t)) for d in demos),
            "orientation_kind": options.orientation,
        }  # fmt: skip

    def _rows(self, tf: TaskFit, forces) -> list[dict[str, Any]]:
        rows = [dmp_row("task", tf.position.dof_names, tf.position.tau, f"{tf.rmse_mm:.3f} mm")]
        if forces is not None:
            rows.append(dmp_row("force", forces[0].dof_names, forces[0].tau, f"{forces[1]:.3f} N"))
        return rows

    # ------------------------------------------------------------------ file
    def dmps(self) -> dict[str, Any]:
        d: dict[str, Any] = {"task": self.position.to_dict()}
        if self.force is not None:
            d["force"] = self.force.to_dict()
        if self.orientation is not None:
            d["orientation"] = self.orientation.to_dict()
        return d

    def body(self) -> dict[str, Any]:
        return {
            "orientation": self.orientation_kind,
            "dmps": self.dmps(),
            "taught": self.taught.to_dict(),
            "robot": dict(self.robot.description),
            "demos": [{"path": d.path, "duration_s": d.duration_s, "samples": d.samples} for d in self.demos],
        }

    @classmethod
    def _common_from_doc(cls, doc: dict[str, Any]) -> dict[str, Any]:
        from dmpctl.dmp import DMPModel

        dmps = doc["dmps"]
        return {
            "settings": FitSettings.from_dict(doc.get("settings", {})),
            "provenance": Provenance.from_dict(doc["provenance"]),
            "position": DMPModel.from_dict(dmps["task"]),
            "orientation_dmp": dict(dmps["orientation"]) if "orientation" in dmps else None,
            "force": DMPModel.from_dict(dmps["force"]) if "force" in dmps else None,
            "taught": Taught.from_dict(doc["taught"]),
            "robot": RobotRef.from_dict(doc["robot"]),
            "demos": tuple(DemoInfo(str(d["path"]), float(d["duration_s"]), int(d["samples"]))
                           for d in doc.get("demos", [])),
            "orientation_kind": doc.get("orientation", "quaternion" if "orientation" in dmps else "euler"),
        }  # fmt: skip

    @classmethod
    def from_doc(cls, doc: dict[str, Any], path: Path) -> TaskModel:
        return cls(**cls._common_from_doc(doc))

    # ------------------------------------------------------------------ generate
    @property
    def reference_tau(self) -> float:
        """The τ every DMP of the model shares; ``generate --tau`` scales all of them by tau/reference_tau."""
        return self.position.tau

    def makes_holes(self, options: GenerateOptions, path: Path) -> bool:
        super().makes_holes(options, path)
        return not options.pose_to_pose  # one pose-to-pose movement (around obstacles) or the grid

    def goal_rotation(self, orientation: str = "taught") -> np.ndarray:
        """The tool's rotation at every new hole (``generate --goal-orientation``).

        ``"taught"``: the demonstrated goal rotation as the model holds it (the nominal FK of the taught
        joints). The demonstrations were made on the real robot, so this is the nominal model's reading of the
        orientation the teacher actually held: through the same model it gives that true orientation back, and
        away from the taught hole only the change of the calibration error with the pose is left. ``"down"``:
        straight down in nominal coordinates, turned about the vertical like the taught goal (keeps wrist 3
        near it); on a robot whose calibration tilts the tool, that tilts the true peg at every hole.
        """
        if orientation == "taught":
            return self.taught.goal_rotation.copy()
        if orientation != "down":
            raise ValueError(f"goal orientation must be 'taught' or 'down', not {orientation!r}")
        x = self.taught.goal_rotation[:, 0]
        yaw = np.arctan2(x[1], x[0])
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ TOOL_DOWN

    def force_profile(self, n: int, options: GenerateOptions) -> np.ndarray | None:
        """The learned force on the generated time base (n samples), or None without a force model."""
        if self.force is None:
            return None
        from dmpctl.dmp import rollout

        tau = self.force.tau if options.tau is None else self.force.tau * options.tau / self.reference_tau
        return rollout(self.force, tau=tau, dt=DT, n_steps=n - 1).y

    def plan_holes(self, holes, robot, options: GenerateOptions, path: Path) -> GridPlan:
        """Position DMP to each hole, orientation DMP to the down pose, IK along each path (one branch)."""
        from dmpctl.dmp import batch_rollout
        from dmpctl.robot.ik import ik_path

        P = holes.positions
        pos = self.position
        yaw = holes.yaw if options.turn_with_hole else np.zeros(len(holes))
        # the goal orientation (generate --goal-orientation) turned with each hole
        goals = holes.goal_rotations(self.goal_rotation(options.goal_orientation), options.turn_with_hole)
        t, Y, _ = batch_rollout(
            pos, np.repeat(pos.y0[None], len(P), 0), self._goal_rows(P, yaw), tau=options.tau, dt=DT
        )
        rots: dict[float, np.ndarray] = {}  # one orientation rollout per distinct yaw (one: untilted)
        q_ref = self._q_reference(robot)
        unreachable, solved = [], {}
        for i in range(len(P)):
            key = float(yaw[i])
            if key not in rots:
                rots[key] = self._orientation_path(
                    len(t), options, goals[i], None if pos.n_dof == 3 else Y[i]
                )
            try:
                solved[i] = ik_path(robot, Y[i, :, :3], rots[key], q_ref)
            except UnreachableError as exc:
                unreachable.append({"hole_id": int(holes.hole_id[i]), "reason": str(exc), **holes.where(i)})

        def chunks():
            idx = np.array(sorted(solved), dtype=int)
            for k in range(0, len(idx), CHUNK):
                part = idx[k : k + CHUNK]
                Q = np.stack([solved[i] for i in part])
                yield part, Q, np.gradient(Q, t, axis=1)

        return GridPlan(t, unreachable, chunks, self.force_profile(len(t), options))

    def _goal_rows(self, P: np.ndarray, yaw: np.ndarray | None = None) -> np.ndarray:
        """Goals for the position DMP: the hole positions, plus the Euler goal of the down pose for Euler models
        (turned by each hole's ``yaw`` [rad]: with XYZ Euler angles, R = Rz(rz) Ry(ry) Rx(rx), so turning the
        goal about the vertical adds the yaw to rz exactly)."""
        pos = self.position
        if pos.n_dof == 3:
            return P
        G = np.repeat(pos.g[None], len(P), 0)
        G[:, :3] = P
        if yaw is not None:
            G[:, 5] += yaw
        return G

    def _orientation_path(
        self, n: int, options: GenerateOptions, goal: np.ndarray, euler_rollout: np.ndarray | None = None
    ) -> np.ndarray:
        """(n, 3, 3) tool rotations towards ``goal``: the quaternion DMP rolled out to it, or (Euler models) the
        rotations of the position+Euler rollout ``euler_rollout`` (n, 6), whose goal was turned alike."""
        from dmpctl.dmp import quaternion as qdmp
        from dmpctl.dmp import rollout
        from dmpctl.dmp.lie import matrix_to_quat, quat_to_matrix

        if self.orientation is not None:
            o = self.orientation
            tau = None if options.tau is None else o.tau * options.tau / self.reference_tau
            r = qdmp.rollout(o, g=matrix_to_quat(goal), tau=tau, dt=DT)
            return quat_to_matrix(pad_to(r.q, n))
        from scipy.spatial.transform import Rotation

        if euler_rollout is None:
            euler_rollout = rollout(self.position, tau=options.tau, dt=DT, n_steps=n - 1).y
        return Rotation.from_euler("xyz", euler_rollout[:, 3:]).as_matrix()

    def _q_reference(self, robot) -> np.ndarray:
        if self.taught.q_start is not None:
            return self.taught.q_start
        from dmpctl.robot.ik import ik

        # no joints in a pose-only model: seed on the robot's mid-range configuration's branch
        mid = 0.5 * (robot.lower + robot.upper)
        return ik(robot, self.taught.start_position, self.taught.start_rotation, mid)

    def trajectory(self, options: GenerateOptions, path: Path) -> Trajectory:
        """One movement between a given start and goal pose (x, y, z, qw, qx, qy, qz)."""
        from dmpctl.dmp import quaternion as qdmp
        from dmpctl.models.raw import rollout_with_obstacles

        if self.orientation is None:
            raise DataError(
                path,
                "--start/--goal poses need a quaternion orientation model (fit --orientation quaternion)",
            )
        start = None if options.start is None else vector(options.start, 7, "--start x,y,z,qw,qx,qy,qz", path)
        goal = None if options.goal is None else vector(options.goal, 7, "--goal x,y,z,qw,qx,qy,qz", path)
        for v, what in ((start, "--start"), (goal, "--goal")):
            if v is not None and not np.isclose(np.linalg.norm(v[3:]), 1.0, atol=1e-3):
                raise DataError(path, f"{what} quaternion has norm {np.linalg.norm(v[3:]):.4f}, expected 1")
        pos, o = self.position, self.orientation
        y0 = pos.y0 if start is None else start[:3]
        g = pos.g if goal is None else goal[:3]
        r = rollout_with_obstacles(pos, y0, g, options, path)
        tau_o = o.tau if options.tau is None else o.tau * options.tau / pos.tau
        ro = qdmp.rollout(o, q0=None if start is None else start[3:], g=None if goal is None else goal[3:],
                          tau=tau_o, dt=DT, start_velocity=not options.from_rest)  # fmt: skip
        n = max(len(r.t), len(ro.t))
        values = np.hstack([pad_to(r.y, n), pad_to(ro.q, n)])
        return Trajectory(np.arange(n) * DT, values, [*POSITION, *QUAT], {"space": "task"})


def branch_reference(demos, joint_names: list[str]) -> np.ndarray:
    """The demonstrations' configuration at their goals: its IK branch is the one every pose is solved on."""
    for d in demos:
        if not d.has(joint_names):
            raise DataError(
                d.path, "has no joint columns: --space joint needs joint positions (use --space task)"
            )
    return np.mean([d.values(joint_names)[-1] for d in demos], axis=0)


def _ends_on_demo_branch(demos, tf: TaskFit, robot) -> np.ndarray | None:
    """Joints of the learned start and goal poses on the demonstrations' IK branch (None: poses only).

    generate solves IK along every path from there; a branch of its own choosing would put the arm in another
    configuration than the demonstrations', where the robot's calibration error no longer cancels (7 mm off
    every hole in the simulation instead of ~1 mm).
    """
    from dmpctl.robot.ik import ik

    names = list(robot.joint_names)
    if not all(d.has(names) for d in demos):
        return None
    q_ref = branch_reference(demos, names)
    return np.stack([ik(robot, tf.p[0], tf.rot[0], q_ref), ik(robot, tf.p[-1], tf.rot[-1], q_ref)])


def _notes(forces) -> list[str]:
    if forces is None:
        return ["no force columns in the demonstrations (no force sensor): no force model learned; "
                "execute --strategy hybrid needs one"]  # fmt: skip
    return []


def _figures(demos, tf: TaskFit, q_eq, forces, robot):
    def draw(out_path: Path) -> list[Path]:
        from dmpctl.report.fit_figures import fit_figures

        return fit_figures(
            out_path, demos, tf, q_eq, None if forces is None else forces[0], list(robot.joint_names)
        )

    return draw


MODEL = TaskModel
