"""Figures of the fit stage (thesis Fig. 4.1–4.6), written beside the model: ``<model stem>_*.png``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dmpctl.demos.taskspace import rotation_features
from dmpctl.dmp import rollout
from dmpctl.report.figures import plot_demos_vs_model, plot_paths_3d


def fit_figures(out_path: Path, demos, tf, q_eq, forces, joint_names) -> list[Path]:
    stem = out_path.with_suffix("")
    made = []
    demo_task = []
    for d in demos:
        p = d.values(("x", "y", "z"))
        demo_task.append((d.t, np.column_stack([p * 1000, np.degrees(d.values(("rx", "ry", "rz")))])))
    _, eul = rotation_features(tf.rot)  # the same unwrapping as the demonstrations' rx, ry, rz
    model_task = (tf.t, np.column_stack([tf.p * 1000, np.degrees(eul)]))
    made.append(
        plot_demos_vs_model(
            Path(f"{stem}_task.png"),
            demo_task,
            model_task,
            ["x", "y", "z", "roll (rx)", "pitch (ry)", "yaw (rz)"],
            ["mm"] * 3 + ["deg"] * 3,
            f"Demonstrations in task space (base frame) and the learned equivalent trajectory — {len(demos)} demos",
        )  # fmt: skip
    )
    made.append(
        plot_paths_3d(
            Path(f"{stem}_paths.png"),
            [d.values(("x", "y", "z")) for d in demos],
            tf.p,
            tf.p[-1],
            "Tool-point paths: demonstrations and the learned equivalent path",
        )  # fmt: skip
    )
    if q_eq is not None and all(n in demos[0].table.columns for n in joint_names):
        demo_q = [(d.t, np.degrees(d.values(joint_names))) for d in demos]
        made.append(
            plot_demos_vs_model(
                Path(f"{stem}_joints.png"),
                demo_q,
                (tf.t, np.degrees(q_eq)),
                [n.replace("_joint", "") for n in joint_names],
                ["deg"] * len(joint_names),
                "Demonstrations in joint space and the equivalent trajectory (IK of the task-space DMP)",
            )  # fmt: skip
        )
    if forces is None:  # demonstrations without a force sensor: no force model
        return made
    r = rollout(forces, n_steps=int(round(forces.tau / forces.dt)))  # the movement, not the settling tail
    made.append(
        plot_demos_vs_model(
            Path(f"{stem}_forces.png"),
            [(d.t, d.values(("fx", "fy", "fz"))) for d in demos],
            (r.t, r.y),
            ["fx", "fy", "fz"],
            ["N"] * 3,
            "Contact forces in the base frame (force on the tool) and the learned force profile",
        )  # fmt: skip
    )
    return made
