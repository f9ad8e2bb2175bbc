"""``--space joint`` (default): the thesis's learning chain, a task-space fit carried into joint space.

Fit, two phases:

1. **Task space** (:func:`dmpctl.models.taskfit.fit_task_phase`): position and orientation of every
   demonstration learned together (and the force profile, when there is one).
2. **Joint space.** That model's own rollout from the average start to the average goal is the *equivalent
   trajectory*; inverse kinematics on the demonstrations' branch turns it into joints, which are learned once
   more as a joint-space DMP: the model generate uses.

Generate: IK of each hole's goal pose on the demonstrations' branch, then one batch rollout of the joint DMP
serves every goal (the DMP is linear in start and goal, :func:`dmpctl.dmp.batch.iter_batch_rollout`),
chunk by chunk so that memory stays bounded for any number of holes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.errors import DataError
from dmpctl.models.base import DT, Fitted, GenerateOptions, GridPlan, dmp_row
from dmpctl.models.task import CHUNK, TaskModel
from dmpctl.models.taskfit import FitPlot, fit_forces, fit_notes, fit_task_phase


@dataclass
class JointModel(TaskModel):
    """The task-space phase plus the joint DMP; ``taught.q_start``/``q_goal`` are the equivalent trajectory's ends."""

    space = "joint"

    joint: Any  # DMPModel over the robot's joints

    @classmethod
    def fit(cls, inputs, options, robot, step) -> Fitted:
        from dmpctl.demos.load import branch_reference, load_kinematic_demos
        from dmpctl.dmp import fit, rollout
        from dmpctl.robot.ik import ik, ik_path

        demos = load_kinematic_demos(inputs, robot)
        names = list(robot.joint_names)
        q_goal_ref = branch_reference(demos, names)
        step()
        tf = fit_task_phase(demos, options)
        step()
        forces = fit_forces(demos, options)
        q_start = ik(robot, tf.p[0], tf.rot[0], q_goal_ref)
        q_eq = ik_path(robot, tf.p, tf.rot, q_start)
        joint = fit(tf.t, q_eq, options.formulation(), dof_names=names)
        # The joints share one unit and move one tool, so each ends to the chain's scale: a joint that hardly
        # moved (wrist 2 under a tool held down: a range of encoder noise) would otherwise have to come within
        # 1e-4 of micro-radians and hold every trajectory for its whole tail (2.1x the demonstration).
        joint.settle_tol = np.maximum(joint.settle_tol, joint.formulation.settle_rel * joint.amplitude.max())
        jr = rollout(joint, n_steps=len(tf.t) - 1)
        model = cls(**cls._common(tf, forces, demos, robot, options, q_eq), joint=joint)
        rmse = np.degrees(np.sqrt(np.mean((jr.y - q_eq) ** 2)))
        rows = [dmp_row("joint", joint.dof_names, joint.tau, f"{rmse:.4f} deg"), *model._rows(tf, forces)]
        plot = FitPlot(demos, tf, q_eq, None if forces is None else forces[0], names)
        return Fitted(model, rows, plot, fit_notes(forces))

    def dmps(self) -> dict[str, Any]:
        return {**super().dmps(), "joint": self.joint.to_dict()}

    @classmethod
    def from_doc(cls, doc: dict[str, Any], path: Path) -> JointModel:
        from dmpctl.dmp import DMPModel

        common = cls._common_from_doc(doc)
        if common["taught"].q_start is None or common["taught"].q_goal is None:
            raise DataError(path, "taught: a joint model needs q_start and q_goal")
        return cls(**common, joint=DMPModel.from_dict(doc["dmps"]["joint"]))

    @property
    def reference_tau(self) -> float:
        return self.joint.tau

    def makes_holes(self, options: GenerateOptions, path: Path) -> bool:
        if options.then:
            raise DataError(path, "--then sequences raw models; this is a joint model")
        if options.start is not None or options.goal is not None:
            raise DataError(path, "--start/--goal apply to raw, task and spd models; joint models use holes")
        if options.obstacles:
            raise DataError(path, "--obstacle needs a task-space or raw model (joint models have no 3D path)")
        return True

    def plan_holes(self, holes, robot, options: GenerateOptions, path: Path) -> GridPlan:
        from dmpctl.dmp import iter_batch_rollout
        from dmpctl.robot.ik import ik_batch

        # the goal pose of each hole: its position, the goal orientation turned with the hole (IK: the joints)
        R_goal = holes.goal_rotations(self.goal_rotation(options.goal_orientation), options.turn_with_hole)
        G, ok = ik_batch(robot, holes.positions, R_goal, self.taught.q_goal)
        unreachable = [
            {"hole_id": int(holes.hole_id[i]), "reason": "no IK solution on the demonstrations' branch within "
             "the joint limits", **holes.where(i)}
            for i in np.flatnonzero(~ok)
        ]  # fmt: skip
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return GridPlan(np.arange(2) * DT, unreachable, lambda: iter(()), None)
        Y0 = np.repeat(self.taught.q_start[None], idx.size, 0)
        t, batches = iter_batch_rollout(self.joint, Y0, G[idx], tau=options.tau, dt=DT, chunk=CHUNK)

        def chunks():
            for sl, Y, Yd in batches:
                yield idx[sl], Y, Yd

        return GridPlan(t, unreachable, chunks, self.force_profile(len(t), options))


MODEL = JointModel
