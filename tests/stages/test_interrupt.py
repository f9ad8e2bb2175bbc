"""Ctrl-C as a terminal sends it (SIGINT to the whole process group): a sweep and an execute stop within
seconds, leave every finished episode and no process behind; evaluate then says how many episodes are
missing; a second command writing the same --out meanwhile is refused."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.cli import run_cli, with_learned_cells

from dmpctl.io.schema import read_json

DMPCTL = str(Path(sys.executable).with_name("dmpctl"))
#: Generous bounds for a loaded 2-core machine; measured: about 0.5 s from SIGINT to exit.
STOP_WITHIN_S = 20.0
START_WITHIN_S = 240.0


def alive_in_group(pgid: int) -> list[int]:
    """Processes of a process group that are still running (zombies are dead: their parent has exited)."""
    alive = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            fields = (proc / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(proc.name))
    return alive


def start(*args: str) -> subprocess.Popen:
    """A dmpctl command in its own process group, as a shell runs a foreground job."""
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}  # SIGABRT prints every thread's stack (see ctrl_c)
    return subprocess.Popen([DMPCTL, *args], start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip


def wait_for(condition, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + START_WITHIN_S
    while not condition():
        assert proc.poll() is None, f"finished before {what}: {proc.stderr.read()}"
        assert time.monotonic() < deadline, f"no {what} within {START_WITHIN_S} s"
        time.sleep(0.05)


def ctrl_c(proc: subprocess.Popen, group: bool = True, sig: int = signal.SIGINT) -> tuple[int, str, float]:
    """Ctrl-C at a terminal (SIGINT to the group), or ``kill PID`` (SIGTERM to the command alone)."""
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    try:
        code = proc.wait(timeout=STOP_WITHIN_S)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGABRT)  # where it hangs: faulthandler's dump of every thread
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=5)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        pytest.fail(f"still running {STOP_WITHIN_S} s after the signal:\n{proc.stderr.read()[-6000:]}")
    stopped = time.monotonic() - t0
    err = proc.stderr.read()
    deadline = time.monotonic() + 5.0
    while alive_in_group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive_in_group(proc.pid), "worker processes outlived the command"
    return code, err, stopped


def test_ctrl_c_stops_a_sweep_keeps_finished_episodes_and_locks_its_out(tiny_sweep, tmp_path):
    # two robots: robot 1 still has to be learned when robot 0's first episodes are in
    out = with_learned_cells(tiny_sweep, tmp_path / "study")
    proc = start("sweep", "--robots", "0-1", "--teachers", "1", "--radii", "30", "--per-circle", "2", "--demos", "2",
                 "--scaling", "none", "--strategy", "positional,hybrid", "--workers", "2", "--out", str(out))  # fmt: skip
    episodes = out / "episodes.jsonl"
    wait_for(lambda: episodes.exists() and episodes.read_text().count("\n") >= 1, proc, "finished episode")
    code, _, err = run_cli("sweep", "--out", out, "--resume")  # a second writer, while the first runs
    assert code == 1 and "is being written by another dmpctl command" in err, err
    code, err, stopped = ctrl_c(proc)
    assert code == 1, err
    last = err.strip().splitlines()[-1]
    lines = episodes.read_text().splitlines()
    assert last.startswith(f"error: interrupted: {len(lines)} of 8 episodes done"), err
    assert f"--resume runs the other {8 - len(lines)}" in last
    assert 1 <= len(lines) < 8 and all(json.loads(line)["rows"] for line in lines)
    assert not (out / "results.csv").exists()


@pytest.mark.parametrize("how", ["ctrl-c", "kill"])
def test_ctrl_c_stops_execute_and_evaluate_counts_what_is_missing(tiny_sweep, tmp_path, how):
    model = tiny_sweep / "cells" / "robot0_teacher1" / "model.json"
    holes, runs = tmp_path / "holes", tmp_path / "runs"
    code, _, err = run_cli(
        "generate", model, "--out", holes, "--radii", "30", "--per-circle", "8", "--no-plots"
    )
    assert code == 0, err
    proc = start(
        "execute", str(holes), "--strategy", "positional,hybrid", "--workers", "2", "--out", str(runs)
    )
    wait_for(lambda: any(runs.glob("*/hole_*.json")), proc, "execution log")
    code, err, _ = ctrl_c(proc) if how == "ctrl-c" else ctrl_c(proc, group=False, sig=signal.SIGTERM)
    assert code == 1 and err.strip().endswith("error: interrupted"), err
    plan = read_json(runs / "plan.json", "runplan")
    assert len(plan["episodes"]) == 16
    logs = sorted(runs.glob("*/hole_*.json"))
    assert 1 <= len(logs) < 16
    for log in logs:  # every episode on disk is whole: its tick log is there, no temporary file is left
        assert log.with_suffix(".csv").is_file()
    assert not list(runs.rglob("*.tmp"))

    code, _, err = run_cli("evaluate", runs, "--out", tmp_path / "report")
    assert code == 1
    assert err.strip() == (
        f"error: {runs}: incomplete: {len(logs)} of 16 planned episodes have logs ({16 - len(logs)} missing, "
        f"e.g. hole {_first_missing(plan, logs)}); finish the run, or pass --allow-incomplete to report what ran"
    )
    assert not (tmp_path / "report").exists()
    code, out_text, err = run_cli(
        "evaluate", runs, "--out", tmp_path / "report", "--allow-incomplete", "--json"
    )
    assert code == 0, err
    summary = json.loads(out_text)
    assert summary["plan"] == {"planned": 16, "found": len(logs), "complete": False}
    page = (tmp_path / "report" / "report.html").read_text()
    banner = page.index(f"incomplete: {len(logs)} of 16 planned episodes")
    assert banner < page.index("<h1>"), "the report must say incomplete at the top"


def _first_missing(plan: dict, logs: list[Path]) -> str:
    found = {(p.parent.name, int(p.stem.split("_")[1])) for p in logs}
    e = next(e for e in plan["episodes"] if (e["strategy"], e["hole_id"]) not in found)
    return f"{e['hole_id']} {e['strategy']}"


#: An interrupted command with a thread that never ends, as a ProcessPoolExecutor's manager thread can be after
#: its workers are terminated (waiting on what a dead worker left behind): the interpreter's exit joins it.
_STUCK = (
    "import sys, threading\n"
    "import dmpctl.stages.generate as stage\n"
    "from dmpctl.cli import main\n"
    "threading.Thread(target=threading.Event().wait, name='stuck').start()\n"
    "def interrupted(*args, **kwargs):\n"
    "    raise KeyboardInterrupt\n"
    "stage.generate = interrupted\n"
    "sys.argv = ['dmpctl', *sys.argv[1:]]\n"
    "main()\n"
)


def test_an_interrupted_command_ends_without_waiting_for_stuck_threads(pipeline, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-c", _STUCK, "generate", str(pipeline["model"]), "--out", str(tmp_path / "holes")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        code = proc.wait(timeout=STOP_WITHIN_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 1
    assert proc.stderr.read().strip().endswith("error: interrupted")
    assert not (tmp_path / "holes").exists()
