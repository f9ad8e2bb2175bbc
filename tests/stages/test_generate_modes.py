"""generate beyond the thesis grid: raw signals, task-space poses with obstacles, SPD profiles, a task-space grid."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
from click.testing import CliRunner

from dmpctl.cli import cli
from dmpctl.dmp import spd
from dmpctl.io.schema import read_json
from dmpctl.io.tables import read_table
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS


def invoke(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args])
    return result


def min_jerk(s):
    s = np.clip(s, 0, 1)
    return s**3 * (10 - 15 * s + 6 * s**2)


def test_raw_model_scales_exactly_to_a_new_goal(tmp_path):
    t = np.arange(0, 3.0001, 0.01)
    s = min_jerk(t / 3)
    df = pd.DataFrame({"t": t, "a": 1.0 + 2.0 * s + 0.3 * np.sin(np.pi * s), "b": -0.5 * s})
    df.to_csv(tmp_path / "sig.csv", index=False)
    fit = invoke(
        "fit", tmp_path / "sig.csv", "--out", tmp_path / "m.json", "--space", "raw", "--scaling", "g-y0"
    )
    assert fit.exit_code == 0
    own = invoke("generate", tmp_path / "m.json", "--out", tmp_path / "own")
    new = invoke(
        "generate", tmp_path / "m.json", "--out", tmp_path / "new", "--start", "0,0", "--goal", "6,1"
    )
    assert own.exit_code == 0 and new.exit_code == 0, new.output
    a = read_table(tmp_path / "own" / "trajectory.csv", "raw")
    b = read_table(tmp_path / "new" / "trajectory.csv", "raw")
    # g - y0 scaling (Ijspeert 2013): the new path is the old one scaled per DOF, exactly (the settling
    # tails differ in length: the tolerance is absolute and the new movement is larger)
    m = min(len(a), len(b))
    np.testing.assert_allclose(b["a"][:m], (a["a"][:m] - 1.0) * 6.0 / 2.0, atol=1e-9)
    np.testing.assert_allclose(b["b"][:m], a["b"][:m] * 1.0 / -0.5, atol=1e-9)
    assert abs(b["a"].iloc[-1] - 6.0) < 1e-5 and abs(b["b"].iloc[-1] - 1.0) < 1e-5
    np.testing.assert_allclose(np.diff(b["t"]), 0.01, atol=1e-12)
    # the own-goal rollout reproduces the demonstration
    n = len(df)
    assert np.abs(a["a"].to_numpy()[:n] - df["a"].to_numpy()).max() < 2e-3


def test_a_single_movement_refuses_grid_options_and_non_finite_goals(tmp_path):
    t = np.arange(0, 2.0001, 0.01)
    pd.DataFrame({"t": t, "a": min_jerk(t / 2), "b": -min_jerk(t / 2)}).to_csv(
        tmp_path / "sig.csv", index=False
    )
    assert invoke("fit", tmp_path / "sig.csv", "--out", tmp_path / "m.json", "--space", "raw").exit_code == 0
    model = tmp_path / "m.json"
    for args, message in (
        (("--radii", "30", "--yaw-spread", "5"), "--radii, --yaw-spread apply to hole grids; this generates one "
         "movement (a raw model)"),
        (("--goal", "nan,1"), "--goal has a non-finite value: nan,1"),
        (("--start", "0,inf"), "--start has a non-finite value: 0,inf"),
    ):  # fmt: skip
        r = invoke("generate", model, "--out", tmp_path / "out", *args)
        assert r.exit_code == 1 and r.stderr.strip() == f"error: {model}: {message}", r.stderr
        assert not (tmp_path / "out").exists()


def test_task_model_avoids_an_obstacle_and_reaches_the_goal(tmp_path):
    t = np.arange(0, 2.0001, 0.01)
    s = min_jerk(t / 2)
    start, goal = np.array([0.3, -0.4, 0.2]), np.array([0.0, -0.6, 0.2])
    p = start + s[:, None] * (goal - start)
    df = pd.DataFrame({"t": t, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2]})
    df.to_csv(tmp_path / "line.csv", index=False)
    assert invoke("fit", tmp_path / "line.csv", "--out", tmp_path / "m.json", "--space", "raw").exit_code == 0
    obstacle = 0.5 * (start + goal)
    free = invoke("generate", tmp_path / "m.json", "--out", tmp_path / "free")
    avoid = invoke(
        "generate",
        tmp_path / "m.json",
        "--out",
        tmp_path / "avoid",
        "--obstacle",
        ",".join(map(str, obstacle)),
    )
    assert free.exit_code == 0 and avoid.exit_code == 0, avoid.output
    pf = read_table(tmp_path / "free" / "trajectory.csv", "raw")[["x", "y", "z"]].to_numpy()
    pa = read_table(tmp_path / "avoid" / "trajectory.csv", "raw")[["x", "y", "z"]].to_numpy()
    d_free = np.linalg.norm(pf - obstacle, axis=1).min()
    d_avoid = np.linalg.norm(pa - obstacle, axis=1).min()
    assert d_free < 1e-3 and d_avoid > 0.01
    tol = json.loads((tmp_path / "m.json").read_text())["dmps"]["raw"]["settle_tol"]
    # the settling criterion under a coupling: every DOF within the largest DOF's tolerance (1e-4 of its range)
    assert np.all(np.abs(pa[-1] - goal) <= max(tol))


def test_obstacle_beside_a_straight_line_along_x_is_avoided_though_y_and_z_never_moved(tmp_path):
    # The lecture's example exactly (issue 21): x from 0 to 1 m, y and z constant at 0 (their fitted tolerance
    # is 0), an obstacle 20 mm beside the line. The coupling moves y; y then ends to x's tolerance.
    t = np.arange(0, 2.0001, 0.01)
    x = min_jerk(t / 2)
    pd.DataFrame({"t": t, "x": x, "y": 0 * t, "z": 0 * t}).to_csv(tmp_path / "line.csv", index=False)
    assert invoke("fit", tmp_path / "line.csv", "--out", tmp_path / "m.json", "--space", "raw").exit_code == 0
    tol = json.loads((tmp_path / "m.json").read_text())["dmps"]["raw"]["settle_tol"]
    assert tol[1] == tol[2] == 0.0  # the case: y and z did not move in the demonstration
    r = invoke("generate", tmp_path / "m.json", "--obstacle", "0.5,0.02,0", "--out", tmp_path / "D")
    assert r.exit_code == 0, r.output
    p = read_table(tmp_path / "D" / "trajectory.csv", "raw")[["x", "y", "z"]].to_numpy()
    assert np.linalg.norm(p - [0.5, 0.02, 0.0], axis=1).min() >= 0.040
    assert np.ptp(p[:, 1]) > 0.040  # it went round: y moved by more than the obstacle's offset
    np.testing.assert_allclose(p[0], [0.0, 0.0, 0.0], atol=1e-12)
    assert np.abs(p[-1] - [1.0, 0.0, 0.0]).max() <= 1e-4  # at the goal, to x's tolerance (1e-4 of its 1 m)


def test_task_space_pose_goal(tmp_path, pipeline):
    out = tmp_path / "task.json"
    assert (
        invoke(
            "fit", *sorted(pipeline["task"].glob("*.csv")), "--out", out, "--space", "task", "--no-plots"
        ).exit_code
        == 0
    )
    goal = np.array([0.05, -0.5, 0.05, 0.0, 1.0, 0.0, 0.0])
    r = invoke("generate", out, "--out", tmp_path / "traj", "--goal", ",".join(map(str, goal)))
    assert r.exit_code == 0, r.output
    traj = read_table(tmp_path / "traj" / "trajectory.csv", "raw")
    assert list(traj.columns) == ["t", "x", "y", "z", "qw", "qx", "qy", "qz"]
    q = traj[["qw", "qx", "qy", "qz"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    end = traj.iloc[-1]
    assert np.abs(end[["x", "y", "z"]].to_numpy() - goal[:3]).max() <= 1e-5
    assert abs(abs(q[-1] @ goal[3:]) - 1.0) < 1e-9
    bad = invoke("generate", out, "--out", tmp_path / "bad", "--goal", "0,0,0,1,1,0,0")
    assert bad.exit_code == 1 and "quaternion has norm" in bad.stderr


def test_task_space_grid_ends_at_every_hole(tmp_path, pipeline):
    out = tmp_path / "task.json"
    assert (
        invoke(
            "fit", *sorted(pipeline["task"].glob("*.csv")), "--out", out, "--space", "task", "--no-plots"
        ).exit_code
        == 0
    )
    r = invoke(
        "generate", out, "--out", tmp_path / "holes", "--radii", "30,150", "--per-circle", "4", "--no-plots"
    )
    assert r.exit_code == 0, r.output
    manifest = read_json(tmp_path / "holes" / "manifest.json", "manifest")
    assert len(manifest["trajectories"]) == 8
    holes = read_table(tmp_path / "holes" / "holes.csv", "holes").set_index("hole_id")
    robot = RobotModel.load()
    from dmpctl.robot.ik import branch_of

    demo_goal_q = np.mean(
        [
            read_table(p, "taskspace")[list(UR_JOINTS)].to_numpy()[-1]
            for p in sorted(pipeline["task"].glob("*.csv"))
        ],
        axis=0,
    )
    demo_branch = branch_of(robot, demo_goal_q)
    for e in manifest["trajectories"]:
        q = read_table(tmp_path / "holes" / e["file"], "trajectory")[list(UR_JOINTS)].to_numpy()
        p = robot.fk_batch(q)[0]
        assert np.linalg.norm(p[-1] - holes.loc[e["hole_id"], ["x", "y", "z"]].to_numpy(dtype=float)) < 1e-4
        assert np.abs(np.diff(q, axis=0)).max() < 0.02  # one IK branch: no jumps between samples
        # ... the demonstrations' branch: elsewhere the robot's calibration error does not cancel
        assert (branch_of(robot, q[[0, -1]]) == demo_branch).all()
        assert np.abs(q[-1] - demo_goal_q).max() < 0.5  # 150 mm of a 0.45 m reach turn the base 0.33 rad


def spd_profile(t: np.ndarray) -> np.ndarray:
    """A stiffness that grows from K0 to K1 along the geodesic with a bump in between (all SPD)."""
    K0 = np.diag([200.0, 300.0, 500.0])
    K1 = np.array([[800.0, 100.0, 0.0], [100.0, 600.0, 50.0], [0.0, 50.0, 900.0]])
    s = min_jerk(t / t[-1])
    X = spd.geodesic(K0, K1, s)
    return X * (1.0 + 0.3 * np.sin(np.pi * s))[:, None, None]


def test_spd_profile_to_a_new_goal(tmp_path):
    t = np.arange(0, 2.0001, 0.01)
    X = spd_profile(t)
    iu = np.triu_indices(3)
    cols = {f"K_{i + 1}{j + 1}": X[:, i, j] for i, j in zip(*iu, strict=True)}
    pd.DataFrame({"t": t, **cols}).to_csv(tmp_path / "k.csv", index=False)
    assert invoke("fit", tmp_path / "k.csv", "--out", tmp_path / "m.json", "--space", "spd").exit_code == 0
    G = np.array([[400.0, -50.0, 20.0], [-50.0, 700.0, 0.0], [20.0, 0.0, 300.0]])
    goal = ",".join(str(G[i, j]) for i, j in zip(*iu, strict=True))
    r = invoke("generate", tmp_path / "m.json", "--out", tmp_path / "out", "--goal", goal)
    assert r.exit_code == 0, r.output
    traj = read_table(tmp_path / "out" / "trajectory.csv", "raw")
    assert list(traj.columns) == ["t", *cols]
    M = np.zeros((len(traj), 3, 3))
    M[:, iu[0], iu[1]] = traj[list(cols)].to_numpy()
    M[:, iu[1], iu[0]] = traj[list(cols)].to_numpy()
    assert np.linalg.eigvalsh(M)[:, 0].min() > 0
    # the model's settling tolerance (an affine-invariant distance: the norm of the chart's per-component one)
    tol = np.linalg.norm(json.loads((tmp_path / "m.json").read_text())["dmps"]["spd"]["chart"]["settle_tol"])
    assert spd.distance(M[-1], G) <= tol + 1e-9  # + CSV precision


def test_spd_input_must_be_positive_definite(tmp_path):
    t = np.arange(0, 1.0001, 0.01)
    bad = pd.DataFrame({"t": t, "K_11": 1.0, "K_12": 2.0, "K_22": 1.0})  # eigenvalues 3 and -1
    bad.to_csv(tmp_path / "k.csv", index=False)
    r = invoke("fit", tmp_path / "k.csv", "--out", tmp_path / "m.json", "--space", "spd")
    assert r.exit_code == 1 and "not positive definite" in r.stderr and not (tmp_path / "m.json").exists()
    missing = pd.DataFrame({"t": t, "K_11": 1.0, "K_22": 1.0})
    missing.to_csv(tmp_path / "k2.csv", index=False)
    r = invoke("fit", tmp_path / "k2.csv", "--out", tmp_path / "m.json", "--space", "spd")
    assert r.exit_code == 1 and "upper triangle" in r.stderr


def test_sequence_of_raw_models_is_continuous(tmp_path):
    """Approach then insertion: the second DMP starts from the first's state, no jump in y or y-dot."""
    t = np.arange(0, 2.0001, 0.01)
    s = min_jerk(t / 2)
    approach = pd.DataFrame({"t": t, "x": 0.3 * s, "z": 0.2 - 0.1 * s})
    insert = pd.DataFrame({"t": t, "x": 0.3 + 0.0 * s, "z": 0.1 - 0.05 * s})
    approach.to_csv(tmp_path / "a.csv", index=False)
    insert.to_csv(tmp_path / "b.csv", index=False)
    for name in ("a", "b"):
        assert (
            invoke(
                "fit", tmp_path / f"{name}.csv", "--out", tmp_path / f"{name}.json", "--space", "raw"
            ).exit_code
            == 0
        )
    r = invoke(
        "generate",
        tmp_path / "a.json",
        "--then",
        tmp_path / "b.json",
        "--out",
        tmp_path / "seq",
        "--goal",
        "0.3,0.04",
    )
    assert r.exit_code == 0, r.output
    seq = read_table(tmp_path / "seq" / "trajectory.csv", "raw")
    y = seq[["x", "z"]].to_numpy()
    assert set(seq["segment"]) == {0.0, 1.0}
    steps = np.abs(np.diff(y, axis=0)).max(axis=1)
    k = int(np.argmax(np.diff(seq["segment"]) > 0))
    assert steps[k] <= 2 * np.median(steps[max(0, k - 5) : k]) + 1e-9  # no jump at the switch
    v = np.diff(y, axis=0) / 0.01
    assert np.abs(v[k + 1] - v[k - 1]).max() < 0.05  # velocity continuous across it
    np.testing.assert_allclose(y[-1], [0.3, 0.04], atol=1e-5)
    bad = invoke(
        "generate", tmp_path / "a.json", "--then", tmp_path / "missing.json", "--out", tmp_path / "x"
    )
    assert bad.exit_code == 2


def test_options_that_do_not_apply_are_refused_not_ignored(tmp_path, pipeline):
    for args, message in (
        (("--then", pipeline["model"]), "--then sequences raw models"),
        (("--obstacle", "0,0,0"), "--obstacle needs a task-space or raw model"),
        (("--goal", "1,2,3"), "--start/--goal apply to raw, task and spd models"),
    ):
        r = invoke("generate", pipeline["model"], "--out", tmp_path / "x", *args)
        assert r.exit_code == 1 and message in r.stderr, (args, r.stderr)
        assert not (tmp_path / "x").exists()
