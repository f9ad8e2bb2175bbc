"""dmpctl sweep on a private local Ray cluster: the same results.csv as the process pool, even when a Ray
worker is killed while it runs an episode (Ray runs the task again). One small run: Ray takes seconds to
start, and it starts no dashboard."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

from helpers.cli import with_learned_cells

DMPCTL = str(Path(sys.executable).with_name("dmpctl"))
BOUND_S = 300.0


def ray_workers_running_a_task(tag: str) -> list[int]:
    """Ray worker processes of this test's cluster (they inherit its environment) executing ``work``."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            title = (proc / "cmdline").read_bytes().split(b"\0")[0]
            if title.startswith(b"ray::work") and tag.encode() in (proc / "environ").read_bytes():
                found.append(int(proc.name))
        except OSError:
            continue
    return found


def test_ray_gives_the_pool_results_and_survives_a_killed_worker(tiny_sweep, tmp_path):
    out = with_learned_cells(tiny_sweep, tmp_path / "ray")
    tag = f"dmpctl-test-{uuid.uuid4().hex}"
    env = dict(os.environ, DMPCTL_TEST_TAG=tag)
    env.pop("RAY_ADDRESS", None)  # a private local cluster, whatever the machine has
    proc = subprocess.Popen(
        [DMPCTL, "sweep", "--robots", "0", "--teachers", "1", "--radii", "30", "--per-circle", "2", "--demos", "2",
         "--scaling", "none", "--strategy", "positional,hybrid", "--backend", "ray", "--workers", "2",
         "--no-report", "--out", str(out)],
        env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    killed = None
    try:
        deadline = time.monotonic() + BOUND_S
        while proc.poll() is None and time.monotonic() < deadline:
            if killed is None:
                busy = ray_workers_running_a_task(tag)
                if busy:
                    killed = busy[0]
                    os.kill(killed, signal.SIGKILL)  # a worker dies in the middle of a task
            time.sleep(0.02)
        code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    err = proc.stderr.read()
    assert killed is not None, "no Ray worker was seen running a task"
    assert code == 0, err
    assert (out / "results.csv").read_bytes() == (tiny_sweep / "results.csv").read_bytes()
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 4
