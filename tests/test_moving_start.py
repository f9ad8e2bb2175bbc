"""Demonstrations that were already moving when their recording began (issue 8, section 3), through the CLI.

The fit learns the start velocity with the weights (dmp/fitting.py); generate used to start every movement at
rest, so such a demonstration regenerated at its own start and goal came back 2.3e-2 (of its range, or rad)
off near t = 0. Now a single movement starts as its demonstrations did; ``--from-rest`` starts it at rest.
The truths are analytic: a quintic with a given start velocity, the geodesic it drives, the SPD geodesic.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from dmpctl.cli import cli
from dmpctl.dmp import spd

DURATION = 2.0
QUAT, EULER = ["qw", "qx", "qy", "qz"], ["rx", "ry", "rz"]
T = np.arange(0.0, DURATION + 1e-9, 0.01)
START = Rotation.from_euler("xyz", [np.pi, 0.0, 0.3])
TURN = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])  # 1 rad about it, in the tool frame


def quintic(u: np.ndarray, v0: float) -> np.ndarray:
    """0 → 1 over u in [0, 1], starting with slope v0, ending at rest with zero acceleration."""
    a3, a4, a5 = np.linalg.solve([[1, 1, 1], [3, 4, 5], [6, 12, 20]], [1 - v0, -v0, 0])
    return v0 * u + a3 * u**3 + a4 * u**4 + a5 * u**5


S = quintic(T / DURATION, 0.8)  # starts at 0.4 of its range per second


def run(*args) -> str:
    r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert r.exit_code == 0, r.stderr
    return r.stderr


def generated(tmp_path, model, *extra) -> pd.DataFrame:
    out = tmp_path / ("g" + "".join(extra).replace("-", ""))
    run("generate", model, "--out", out, "--no-plots", *extra)
    return pd.read_csv(out / "trajectory.csv")


def fitted(tmp_path, space: str, demo: pd.DataFrame) -> str:
    demo.to_csv(tmp_path / "demo.csv", index=False, float_format="%.17g")
    run("fit", "--space", space, tmp_path / "demo.csv", "--out", tmp_path / "m.json", "--no-plots")
    return str(tmp_path / "m.json")


def test_raw_demo_already_moving_is_reproduced_and_from_rest_starts_at_rest(tmp_path):
    model = fitted(tmp_path, "raw", pd.DataFrame({"t": T, "a": 3.0 + 2.0 * S}))
    got = generated(tmp_path, model)
    n = len(T)
    assert (
        np.abs(got["a"].to_numpy()[:n] - (3.0 + 2.0 * S)).max() <= 1e-4 * 2.0
    )  # measured 4.1e-5 (2.1e-5 of range)
    rest = generated(tmp_path, model, "--from-rest")["a"].to_numpy()
    # at rest: the first step is the acceleration's alone (|Δy| ≤ a_max dt²/2), not the demo's 0.8 units/s
    assert abs(rest[1] - rest[0]) <= 1e-3 < abs(got["a"][1] - got["a"][0])
    assert abs(rest[-1] - 5.0) <= 2e-4  # and it still ends at the goal
    # what starting at rest costs such a demonstration (docs/design/mathematics.md: 2.3e-2 of its range): the reason for the default
    miss = np.abs(rest[:n] - (3.0 + 2.0 * S)).max() / 2.0
    assert 2.0e-2 <= miss <= 2.6e-2


def test_task_demo_already_moving_is_reproduced_in_position_and_orientation(tmp_path):
    rot = START * Rotation.from_rotvec(np.outer(S, TURN))
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    demo = pd.DataFrame({"t": T, "x": 0.4 + 0.05 * S, "y": np.full_like(T, -0.1), "z": 0.3 - 0.05 * S})
    demo[["qw", "qx", "qy", "qz"]] = q
    model = fitted(tmp_path, "task", demo)
    end = demo.iloc[-1]
    goal = ",".join(repr(float(end[c])) for c in ("x", "y", "z", "qw", "qx", "qy", "qz"))
    got = generated(tmp_path, model, "--goal", goal)
    n = len(T)
    assert np.abs(got[["x", "y", "z"]].to_numpy()[:n] - demo[["x", "y", "z"]].to_numpy()).max() <= 1e-5
    turned = Rotation.from_quat(got[["qx", "qy", "qz", "qw"]].to_numpy()[:n])
    error = (rot.inv() * turned).magnitude()
    assert error.max() <= 1e-4  # measured 2.1e-5 rad; 2.3e-2 rad when generate started at rest
    rest = generated(tmp_path, model, "--goal", goal, "--from-rest")
    from_rest = Rotation.from_quat(rest[["qx", "qy", "qz", "qw"]].to_numpy()[:n])
    assert (
        2.0e-2 <= (rot.inv() * from_rest).magnitude().max() <= 2.6e-2
    )  # docs/design/mathematics.md: 2.3e-2 rad
    first = Rotation.from_quat(rest[["qx", "qy", "qz", "qw"]].to_numpy()[:2])
    assert (first[0].inv() * first[1]).magnitude() <= 1e-3 < (turned[0].inv() * turned[1]).magnitude()


def test_spd_demo_already_moving_is_reproduced(tmp_path):
    K0 = np.diag([200.0, 300.0, 500.0])
    K1 = np.array([[800.0, 100.0, 0.0], [100.0, 600.0, 50.0], [0.0, 50.0, 900.0]])
    X = spd.geodesic(K0, K1, S)
    iu = np.triu_indices(3)
    cols = {f"K_{i + 1}{j + 1}": X[:, i, j] for i, j in zip(*iu, strict=True)}
    model = fitted(tmp_path, "spd", pd.DataFrame({"t": T, **cols}))
    got = generated(tmp_path, model)
    M = np.zeros((len(T), 3, 3))
    M[:, iu[0], iu[1]] = got[list(cols)].to_numpy()[: len(T)]
    M[:, iu[1], iu[0]] = M[:, iu[0], iu[1]]
    error = max(spd.distance(a, b) for a, b in zip(M, X, strict=True))
    assert error <= 1e-4  # affine-invariant; measured 3.4e-5
    rest = generated(tmp_path, model, "--from-rest")[list(cols)].to_numpy()[: len(T)]
    M[:, iu[0], iu[1]] = rest
    M[:, iu[1], iu[0]] = rest
    assert (
        3.5e-2 <= max(spd.distance(a, b) for a, b in zip(M, X, strict=True)) <= 4.3e-2
    )  # docs/design/mathematics.md: 3.9e-2


@pytest.mark.parametrize("tau", [1.0, 4.0])
def test_a_new_duration_keeps_the_start_in_phase(tmp_path, tau):
    # the demonstrated start velocity is scaled with the duration: the same curve, faster or slower
    model = fitted(tmp_path, "raw", pd.DataFrame({"t": T, "a": S}))
    got = generated(tmp_path, model, "--tau", str(tau))
    u = got["t"].to_numpy() / tau
    inside = u <= 1.0
    assert np.abs(got["a"].to_numpy()[inside] - quintic(u[inside], 0.8)).max() <= 1e-3


def test_a_task_csv_may_give_its_orientation_either_way(tmp_path):
    # convert writes the quaternion and the Euler angles; a user's CSV (a mocap export) often has one of them
    rot = START * Rotation.from_rotvec(np.outer(S, TURN))
    both = pd.DataFrame({"t": T, "x": 0.4 + 0.05 * S, "y": np.full_like(T, -0.1), "z": 0.3 - 0.05 * S})
    both[["qw", "qx", "qy", "qz"]] = rot.as_quat(scalar_first=True)
    both[["rx", "ry", "rz"]] = np.unwrap(rot.as_euler("xyz"), axis=0)
    goal = ",".join(repr(float(both.iloc[-1][c])) for c in ("x", "y", "z", "qw", "qx", "qy", "qz"))
    variants = {"both": [*QUAT, *EULER], "quaternion": QUAT, "euler": EULER}
    got = {}
    for name, given in variants.items():
        d = tmp_path / name
        d.mkdir()
        model = fitted(d, "task", both[["t", "x", "y", "z", *given]])
        got[name] = generated(d, model, "--goal", goal).to_numpy()
    assert np.abs(got["quaternion"] - got["both"]).max() == 0.0  # the same model
    e, b = got["euler"], got["both"]  # its quaternions from the angles: the same turns (the sign may differ)
    assert e.shape == b.shape and np.abs(e[:, :4] - b[:, :4]).max() <= 1e-12
    turns = Rotation.from_quat(e[:, [5, 6, 7, 4]]).inv() * Rotation.from_quat(b[:, [5, 6, 7, 4]])
    assert turns.magnitude().max() <= 1e-9
    both[["t", "x", "y", "z", "qw", "qx"]].to_csv(tmp_path / "x.csv", index=False)
    r = CliRunner().invoke(
        cli, ["fit", "--space", "task", str(tmp_path / "x.csv"), "--out", str(tmp_path / "m.json")]
    )
    assert r.exit_code == 1
    assert (
        r.stderr.strip()
        == f"error: {tmp_path / 'x.csv'}: missing column(s): needs qw, qx, qy, qz or rx, ry, rz"
    )
