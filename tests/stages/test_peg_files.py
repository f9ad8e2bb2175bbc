"""The peg travels with the files — recording.json → peg.json (convert) → model.json → manifest.json — and
execute refuses trajectories made for another peg, in one line, before anything moves."""

from __future__ import annotations

import json
import shutil

import pytest
from helpers.cli import DEMOS, run_cli


@pytest.fixture(scope="module")
def square_chain(tmp_path_factory):
    """One square-peg demonstration on the simulated arm, converted, fitted, generated at two holes."""
    base = tmp_path_factory.mktemp("square")
    for args in (
        ("record", "--sim", "--peg", "square", "--demos", "1", "--seed", "4", "--out", base / "bags"),
        ("convert", base / "bags" / "demo_001", "--out", base / "task"),
        ("fit", base / "task" / "demo_001.csv", "--out", base / "model.json", "--no-plots"),
        ("generate", base / "model.json", "--out", base / "holes", "--radii", "30", "--per-circle", "2",
         "--no-plots"),
    ):  # fmt: skip
        code, _, err = run_cli(*args)
        assert code == 0, f"{args[0]}: {err}"
    return base


def test_the_peg_is_carried_from_the_recording_to_the_manifest(square_chain):
    base = square_chain
    recording = json.loads((base / "bags" / "recording.json").read_text())
    assert recording["peg"] == "square" and recording["demos"][0]["inserted"]
    cell = json.loads((base / "task" / "peg.json").read_text())
    assert cell["peg"] == "square" and cell["recordings"] == [str(base / "bags" / "recording.json")]
    assert json.loads((base / "model.json").read_text())["peg"] == "square"
    assert json.loads((base / "holes" / "manifest.json").read_text())["peg"] == "square"


def test_a_mismatch_is_refused_in_one_line(square_chain, tmp_path):
    base = square_chain
    for driver in ("sim", "ros"):  # execute's default is the round peg
        code, _, err = run_cli("execute", base / "holes", "--driver", driver, "--out", tmp_path / driver)
        assert code == 1 and len(err.strip().splitlines()) == 1, err
        assert "manifest.json" in err and "square peg, not the round peg" in err and "--peg square" in err
        assert not (tmp_path / driver).exists()  # nothing was run, nothing written
    code, _, err = run_cli(
        "fit", base / "task" / "demo_001.csv", "--out", tmp_path / "m.json", "--peg", "round"
    )
    assert code == 1 and "peg.json" in err and "recorded with the square peg, not --peg round" in err
    assert not (tmp_path / "m.json").exists()


def test_recordings_of_two_pegs_are_not_converted_together(square_chain, tmp_path):
    code, _, err = run_cli("record", "--sim", "--demos", "1", "--seed", "5", "--out", tmp_path / "round")
    assert code == 0, err
    assert json.loads((tmp_path / "round" / "recording.json").read_text())["peg"] == "round"
    shutil.copytree(tmp_path / "round" / "demo_001", tmp_path / "round" / "demo_009")  # another stem
    code, _, err = run_cli("convert", square_chain / "bags" / "demo_001", tmp_path / "round" / "demo_009",
                           "--out", tmp_path / "task")  # fmt: skip
    assert code == 1 and "recording.json: recorded with the round peg, but" in err and "square peg" in err
    assert not (tmp_path / "task").exists()


def test_demonstrations_without_a_recorder_take_fit_peg(tmp_path):
    """The fixtures' CSVs name no peg: round unless fit --peg says otherwise, and generate follows the model."""
    task = tmp_path / "task"
    code, _, err = run_cli("convert", *DEMOS[:2], "--out", task)
    assert code == 0 and not (task / "peg.json").exists(), err
    for peg in ("round", "square"):
        model = tmp_path / f"{peg}.json"
        extra = ("--peg", peg) if peg == "square" else ()
        code, _, err = run_cli("fit", *sorted(task.glob("*.csv")), "--out", model, "--no-plots", *extra)
        assert code == 0, err
        assert json.loads(model.read_text())["peg"] == peg
