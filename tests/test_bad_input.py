"""Every bad-input class: one line `error: FILE[:ROW[:COLUMN]]: what`, exit 1, no traceback, nothing written."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from helpers.cli import DEMOS

from dmpctl.cli import cli
from dmpctl.scenario import UR_JOINTS


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def good_demo() -> pd.DataFrame:
    return pd.read_csv(DEMOS[0])


def damaged(kind: str) -> tuple[pd.DataFrame | str, str]:
    df = good_demo()
    if kind == "missing column":
        return df.drop(columns=["wrist_2_joint"]), "missing required column(s): wrist_2_joint"
    if kind == "unknown column":
        return df.rename(columns={"fz": "f_z"}), "unknown column(s): f_z"
    if kind == "part of the wrench":
        return df.drop(columns=["tz"]), "missing wrench column(s) tz: a demonstration has all six or none"
    if kind == "non-numeric":
        df = df.astype(object)
        df.loc[10, "fx"] = "12,5N"
        return df, ":12:fx: not a number: '12,5N'"
    if kind == "nan":
        df.loc[20, "elbow_joint"] = np.nan
        return df, ":22:elbow_joint: NaN value"
    if kind == "inf":
        df.loc[30, "ty"] = np.inf
        return df, ":32:ty: infinite value"
    if kind == "time backwards":
        df.loc[40, "t"] = df.loc[38, "t"]
        return df, ":42:t: time not strictly increasing"
    if kind == "too few samples":
        return df.iloc[:4], "too few samples: 4 row(s)"
    if kind == "degrees":
        df[list(UR_JOINTS)] = np.degrees(df[list(UR_JOINTS)])
        return df, "looks like degrees, expected radians"
    raise AssertionError(kind)


KINDS = ["missing column", "unknown column", "part of the wrench", "non-numeric", "nan", "inf", "time backwards", "too few samples",
         "degrees"]  # fmt: skip


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("stage", ["convert", "fit"])
def test_bad_demo_is_refused_and_nothing_is_written(tmp_path, kind, stage):
    df, message = damaged(kind)
    bad = tmp_path / "bad.csv"
    df.to_csv(bad, index=False, na_rep="nan")
    out = tmp_path / ("out" if stage == "convert" else "model.json")
    # the good demo first: its output must not survive the failure of the second input
    result = invoke(stage, DEMOS[1], bad, "--out", out, "--no-plots" if stage == "fit" else "--no-trim")
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}")
    assert message in lines[0]
    assert "Traceback" not in result.output
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]  # no temporary files left either


def write_model(tmp_path, text: str):
    p = tmp_path / "model.json"
    p.write_text(text)
    return p


def test_bad_models_are_refused(tmp_path, pipeline):
    doc = json.loads(pipeline["model"].read_text())
    text = pipeline["model"].read_text()
    cases = {
        "truncated": (text[: len(text) // 2], "not valid JSON (truncated?)"),
        "version": (json.dumps({**doc, "version": 7}), "model version 7 is not supported"),
        "missing": (
            json.dumps({k: v for k, v in doc.items() if k != "dmps"}),
            "'dmps' is a required property",
        ),
        "missing weights": (
            json.dumps(
                {
                    **doc,
                    "dmps": {
                        **doc["dmps"],
                        "joint": {k: v for k, v in doc["dmps"]["joint"].items() if k != "weights"},
                    },
                }
            ),  # fmt: skip
            "dmps/joint: 'weights' is a required property",
        ),
        "empty": ("", "file is empty"),
    }
    for name, (content, message) in cases.items():
        p = write_model(tmp_path, content)
        out = tmp_path / f"out_{name.replace(' ', '_')}"
        result = invoke("generate", p, "--out", out, "--no-plots")
        assert result.exit_code == 1, name
        line = result.stderr.strip()
        assert line.startswith(f"error: {p}") and message in line, (name, line)
        assert "\n" not in line and not out.exists()


def test_debug_shows_the_traceback(tmp_path):
    bad = tmp_path / "bad.csv"
    good_demo().drop(columns=["t"]).to_csv(bad, index=False)
    result = invoke("--debug", "convert", bad, "--out", tmp_path / "o")
    assert result.exit_code != 0 and result.exc_info is not None


@pytest.mark.parametrize("quaternion", [(0.0, 0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0)])
def test_a_task_csv_with_no_unit_quaternion_is_refused(tmp_path, quaternion):
    # given without Euler angles, the quaternion is what the angles are computed from (demos/load.py)
    t = np.arange(0.0, 2.0001, 0.01)
    demo = pd.DataFrame(
        {"t": t, "x": 0.4 + 0.05 * t, "y": -0.1, "z": 0.3, "qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0}
    )
    demo.loc[5, ["qw", "qx", "qy", "qz"]] = quaternion
    demo.to_csv(tmp_path / "task.csv", index=False)
    r = invoke("fit", "--space", "task", tmp_path / "task.csv", "--out", tmp_path / "m.json")
    norm = np.linalg.norm(quaternion)
    assert (
        r.exit_code == 1
        and r.stderr.strip() == f"error: {tmp_path / 'task.csv'}:7:qw: quaternion norm {norm:g} is not 1"
    )
    assert not (tmp_path / "m.json").exists()
