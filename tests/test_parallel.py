"""The process backend: results stream back, a worker that dies loses nothing (its tasks run again on a new
pool), and one that keeps dying ends the run with one clear error."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from dmpctl.parallel import WorkerLost, run_pool, run_tasks


def square_or_die_once(task: tuple[int, str]) -> int:
    """Dies (like a worker the OOM killer takes) the first time task 3 runs; squares otherwise."""
    x, marker = task
    if x == 3 and not Path(marker).exists():
        Path(marker).touch()
        os._exit(1)
    return x * x


def always_die(task: int) -> int:
    os._exit(1)


def test_results_arrive_once_each_even_when_a_worker_dies(tmp_path):
    got: dict[int, int] = {}

    def keep(i: int, result: int) -> None:
        assert i not in got, "a result arrived twice"
        got[i] = result

    tasks = [(x, str(tmp_path / "died")) for x in range(8)]
    run_pool(square_or_die_once, tasks, keep, 2)
    assert (tmp_path / "died").exists(), "the worker never died: nothing was tested"
    assert got == {x: x * x for x in range(8)}


def test_a_worker_that_keeps_dying_ends_the_run(tmp_path):
    with pytest.raises(WorkerLost, match="worker processes died 2 times; 3 task"):
        run_pool(always_die, [1, 2, 3], lambda i, r: None, 2, retries=1)


def test_one_worker_runs_in_this_process_in_order():
    seen = []
    run_tasks(abs, [-3, 2, -1], lambda i, r: seen.append((i, r)), workers=1)
    assert seen == [(0, 3), (1, 2), (2, 1)]
    with pytest.raises(ValueError, match="backend must be one of process, ray"):
        run_tasks(abs, [1], lambda i, r: None, backend="dask")


# A command interrupted by Ctrl-C ends with os._exit (cli.main): no finalizers, no joins. Whatever of a pool
# is still alive then leaves its semaphores registered with multiprocessing's resource tracker, which warns
# of "leaked semaphore objects" on the user's terminal once the process is gone (seen in a CI run). So the
# interrupted pool runs in a process of its own that ends that way, and its stderr is the observable.
ENDS_LIKE_AN_INTERRUPTED_COMMAND = """
import gc, os, threading, time
from dmpctl.parallel import run_pool

def stop(i, result):
    raise KeyboardInterrupt

if __name__ == "__main__":
    threads = set(threading.enumerate())
    try:
        run_pool(time.sleep, [0.2] * 20, stop, 2)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    print("threads left:", [t.name for t in threading.enumerate() if t not in threads and not t.daemon], flush=True)
    gc.collect()  # the pool's queues may be garbage in reference cycles: freed, their semaphores unlinked
    os._exit(0)
"""

# The same ending with a semaphore still alive: what the observable must report (else it tests nothing).
LEAKS_A_SEMAPHORE = """
import multiprocessing, os

if __name__ == "__main__":
    lock = multiprocessing.get_context("spawn").Lock()
    os._exit(0)
"""


def _run_script(tmp_path: Path, source: str) -> subprocess.CompletedProcess:
    script = tmp_path / "script.py"
    script.write_text(source)
    # capture_output waits for the resource tracker too: it holds the same stderr until it has warned
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)


def test_an_interrupted_pool_is_gone_when_the_interrupt_propagates(tmp_path):
    done = _run_script(tmp_path, ENDS_LIKE_AN_INTERRUPTED_COMMAND)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["interrupted", "threads left: []"]
    assert "leaked" not in done.stderr, done.stderr


def test_a_semaphore_left_alive_at_such_an_end_is_reported(tmp_path):
    done = _run_script(tmp_path, LEAKS_A_SEMAPHORE)
    assert "leaked semaphore" in done.stderr, done.stderr
