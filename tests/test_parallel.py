"""The process backend: results stream back, a worker that dies loses nothing (its tasks run again on a new
pool), and one that keeps dying ends the run with one clear error."""

from __future__ import annotations

import gc
import os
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


def slow_square(x: int) -> int:
    import time

    time.sleep(0.2)
    return x * x


def _semaphores_to_unlink() -> list[str]:
    """Names of the named semaphores this process still has to unlink at exit (multiprocessing's registry)."""
    from multiprocessing import synchronize, util

    return [
        f._args[0]
        for f in list(util._finalizer_registry.values())
        if f._callback is synchronize.SemLock._cleanup
    ]


def test_an_interrupted_pool_is_gone_when_the_interrupt_propagates():
    # An interrupted command ends with os._exit (cli.main). A pool thread still releasing the pool's queues
    # at that moment leaves a semaphore unlinked but registered, and the resource tracker then warns of a
    # "leaked semaphore" on the user's terminal (seen in a CI run): everything must be over when we return.
    import threading

    threads, semaphores = set(threading.enumerate()), set(_semaphores_to_unlink())

    def stop(i: int, result: int) -> None:
        raise KeyboardInterrupt

    interrupted = False
    try:
        run_pool(slow_square, list(range(20)), stop, 2)
    except KeyboardInterrupt:  # not pytest.raises: its traceback would keep the pool's frames alive
        interrupted = True
    assert interrupted
    assert [t.name for t in threading.enumerate() if t not in threads and not t.daemon] == []
    # nothing of the pool is held any more: its queues are garbage (possibly in reference cycles, freed by the
    # collector; at exit, multiprocessing's finalizers on this thread), their semaphores unlinked with them
    gc.collect()
    assert set(_semaphores_to_unlink()) <= semaphores
