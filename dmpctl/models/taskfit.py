"""The task-space phase of a fit, ``--space task`` and the first phase of ``--space joint``.

Start, goal and duration are averaged, each demonstration's target forcing term is time-aligned (stretched, or
DTW-warped) to a common length and the aligned terms are averaged before one regression
(:func:`dmpctl.dmp.multi.fit_multi`). Orientation as a quaternion DMP (default) or as unwrapped XYZ Euler
angles (the thesis). The base-frame force profile is learned the same way when the demonstrations have one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmpctl.demos import EULER, FORCES, POSITION, QUAT
from dmpctl.models.base import FitOptions

#: Sample time of the equivalent trajectory (the robot's 100 Hz waypoint rate).
EQUIVALENT_DT = 0.01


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
    """The position (+ Euler) and quaternion DMPs of the demonstrations and their equivalent trajectory."""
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


def ends_on_demo_branch(demos, tf: TaskFit, robot) -> np.ndarray | None:
    """Joints of the learned start and goal poses on the demonstrations' IK branch (None: poses only).

    generate solves IK along every path from there; a branch of its own choosing would put the arm in another
    configuration than the demonstrations', where the robot's calibration error no longer cancels (7 mm off
    every hole in the simulation instead of ~1 mm).
    """
    from dmpctl.demos.load import branch_reference
    from dmpctl.robot.ik import ik

    names = list(robot.joint_names)
    if not all(d.has(names) for d in demos):
        return None
    q_ref = branch_reference(demos, names)
    return np.stack([ik(robot, tf.p[0], tf.rot[0], q_ref), ik(robot, tf.p[-1], tf.rot[-1], q_ref)])


def fit_notes(forces) -> list[str]:
    """What the summary says of the force model (none without a force sensor)."""
    if forces is None:
        return ["no force columns in the demonstrations (no force sensor): no force model learned; "
                "execute --strategy hybrid needs one"]  # fmt: skip
    return []


@dataclass(frozen=True)
class FitPlot:
    """What the figures of a kinematic fit show (:func:`dmpctl.report.fit_figures.fit_figures` draws them)."""

    demos: list
    tf: TaskFit
    q_eq: np.ndarray | None  # the equivalent trajectory in joints (joint models)
    forces: Any  # DMPModel | None
    joint_names: list[str]
