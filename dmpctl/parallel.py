"""Run independent tasks on a local process pool or a Ray cluster; results stream back as they finish.

One interface, two engines: :func:`run_tasks` calls ``fn(task)`` for every task, somewhere, and hands each
result to ``on_result(index, result)`` in this process, in completion order, as soon as it arrives (so the
caller writes it at once and an interruption loses only what was running). Tasks must be small and
picklable: they carry seeds and settings, never data; ``fn`` must be a module-level function that returns
its errors as values (exceptions raised in workers are for bugs).

* ``process`` — a ``concurrent.futures`` pool of spawned processes (fork is unsafe with MuJoCo's and BLAS's
  threads). Workers ignore SIGINT: Ctrl-C reaches the whole process group, and only this process decides
  what to do: it cancels what has not started and terminates the workers, so a run stops within a second or
  two. SIGTERM is handled the same way while tasks run, so ``kill`` never leaves orphaned workers. Every
  worker (of either backend) runs its numerical libraries on one thread: the workers are the parallelism. A worker that dies (OOM killer, a crash in C code) breaks the pool; the unfinished tasks are run again
  on a new pool, at most ``retries`` times.
* ``ray`` — ``ray.init(address=...)``: ``auto``, ``HOST:PORT``, ``ray://HOST:10001`` or ``$RAY_ADDRESS`` join
  an existing cluster; otherwise a private local cluster (``address="local"``, never someone else's
  ``ray start`` instance) with ``num_cpus=workers``, no dashboard. Tasks are retried by Ray when their
  worker dies (``max_retries``); Ctrl-C cancels them (``force=True`` kills their workers).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from dmpctl.errors import DmpctlError

BACKENDS = ("process", "ray")
#: How often a dead worker's tasks are run again before the run fails.
RETRIES = 3
#: Object store of a private local Ray cluster [bytes]: results are a few kB, Ray's default is 30 % of RAM.
RAY_LOCAL_OBJECT_STORE = 256 * 1024**2
#: How long an interrupted pool may take to end its workers and its threads [s] before they are killed or
#: left to the process's exit.
STOP_WITHIN_S = 5.0

OnResult = Callable[[int, Any], None]

#: Thread pools of the numerical libraries, one thread per worker process: the workers are the parallelism
#: (a pool of N workers with N BLAS/OpenMP threads each oversubscribes the cores), and a reduction split over
#: a machine-dependent number of threads is summed in a machine-dependent order.
WORKER_THREADS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def worker_thread_env() -> dict[str, str]:
    """What every worker gets: one thread per library, unless the user set a variable."""
    return {k: os.environ.get(k, "1") for k in WORKER_THREADS_ENV}


@contextlib.contextmanager
def single_threaded_workers() -> Iterator[None]:
    """Spawned workers read these at import time: set them (unless the user did) while the pool starts."""
    saved = {k: os.environ.get(k) for k in WORKER_THREADS_ENV}
    os.environ.update(worker_thread_env())
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class WorkerLost(DmpctlError):
    """A task's worker died more often than the retries allow."""


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    on_result: OnResult,
    *,
    backend: str = "process",
    workers: int = 1,
    address: str | None = None,
    retries: int = RETRIES,
) -> None:
    """Run ``fn(task)`` for every task on ``backend``; call ``on_result(i, result)`` here as each finishes.

    ``workers``: processes of the pool (1: in this process), or CPUs of a private local Ray cluster (an
    existing cluster uses what it has). KeyboardInterrupt (and any exception raised by ``on_result``) stops
    the workers and is re-raised; results handed over before it are kept by the caller.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if not tasks:
        return
    if backend == "ray":
        with sigterm_as_interrupt():
            _run_ray(fn, tasks, on_result, workers, address, retries)
    elif workers <= 1:
        for i, task in enumerate(tasks):
            on_result(i, fn(task))
    else:
        run_pool(fn, tasks, on_result, workers, retries=retries)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While the block runs, SIGTERM (a scheduler's or ``kill``'s stop) is handled like Ctrl-C, so the same
    clean-up ends the workers instead of leaving them orphaned (a no-op outside the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# ------------------------------------------------------------------------------------------ process pool
def _init_worker(initializer: Callable[..., None] | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if initializer is not None:
        initializer(*initargs)


def run_pool(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    on_result: OnResult,
    workers: int,
    *,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
    retries: int = RETRIES,
) -> None:
    """The process backend of :func:`run_tasks`, with a per-worker ``initializer(*initargs)`` (which
    builds what every task of the worker shares, e.g. a simulator)."""
    with sigterm_as_interrupt(), single_threaded_workers():
        _pool_rounds(fn, tasks, on_result, workers, initializer, initargs, retries)


def _pool_rounds(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    on_result: OnResult,
    workers: int,
    initializer: Callable[..., None] | None,
    initargs: tuple,
    retries: int,
) -> None:
    todo = dict(enumerate(tasks))
    ctx = multiprocessing.get_context("spawn")
    for attempt in range(retries + 1):
        before = {p.pid for p in multiprocessing.active_children()}
        threads_before = set(threading.enumerate())
        pool = ProcessPoolExecutor(
            min(workers, len(todo)),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(initializer, initargs),
        )
        broken = False
        try:
            futures: dict[Future, int] = {pool.submit(fn, task): i for i, task in todo.items()}
            pending = set(futures)
            while pending:
                # a timeout keeps the main thread responsive to Ctrl-C while it waits
                done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    i = futures[fut]
                    del todo[i]
                    on_result(i, result)
        except BaseException:
            _stop_pool(pool, before, threads_before)
            raise
        pool.shutdown(wait=True)
        if not broken:
            return
        if attempt == retries:
            break
    raise WorkerLost(
        f"worker processes died {retries + 1} times; {len(todo)} task(s) did not finish (out of memory?)"
    )


def _stop_pool(pool: ProcessPoolExecutor, before: set[int], threads_before: set[threading.Thread]) -> None:
    """Cancel what has not started, terminate this pool's workers (not other children of ours) and wait,
    bounded, for the pool's own threads to end."""
    pool.shutdown(wait=False, cancel_futures=True)
    mine = [p for p in multiprocessing.active_children() if p.pid not in before]
    for p in mine:
        p.terminate()
    deadline = time.monotonic() + STOP_WITHIN_S
    for p in mine:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
    # The pool's manager thread ends once it sees its workers gone; it holds the last references to the
    # pool's queues, whose semaphores are unlinked (and unregistered from multiprocessing's resource tracker)
    # when they are collected. An interrupted command ends with os._exit (cli.main): a thread still half-way
    # through that unlink then makes the tracker warn of a "leaked semaphore" on the user's terminal. So
    # wait for the threads here, bounded (a thread stuck on a dead worker's pipe must not hold up Ctrl-C),
    # and drop them last, on this thread.
    threads = [t for t in threading.enumerate() if t not in threads_before and not t.daemon]
    deadline = max(
        deadline, time.monotonic() + 1.0
    )  # workers that had to be killed leave the threads a second
    for t in threads:
        t.join(max(0.0, deadline - time.monotonic()))
    del threads


# ------------------------------------------------------------------------------------------------ Ray
def ray_address(address: str | None) -> str:
    """What ``ray.init`` is given: the cluster named by ``address`` or ``$RAY_ADDRESS``, else ``"local"``."""
    return address or os.environ.get("RAY_ADDRESS") or "local"


def _init_ray(workers: int, address: str | None) -> Any:
    try:
        import ray
    except ImportError:
        raise DmpctlError(
            "--backend ray needs Ray: pip install 'dmpctl[ray]' (make install installs it)"
        ) from None
    target = ray_address(address)
    runtime_env = {"env_vars": worker_thread_env()}
    if target == "local":
        ray.init(
            address="local",
            num_cpus=max(1, int(workers)),
            include_dashboard=False,
            object_store_memory=RAY_LOCAL_OBJECT_STORE,
            log_to_driver=False,
            logging_level="warning",
            runtime_env=runtime_env,
        )
    else:
        try:
            ray.init(address=target, log_to_driver=False, logging_level="warning", runtime_env=runtime_env)
        except (ConnectionError, RuntimeError) as exc:
            raise DmpctlError(f"cannot join the Ray cluster at {target}: {exc}") from None
    return ray


def _run_ray(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    on_result: OnResult,
    workers: int,
    address: str | None,
    retries: int,
) -> None:
    ray = _init_ray(workers, address)
    from ray.exceptions import WorkerCrashedError

    try:
        remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(fn)
        pending = {remote.remote(task): i for i, task in enumerate(tasks)}
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0.5)
                for ref in ready:
                    i = pending.pop(ref)
                    try:
                        result = ray.get(ref)
                    except WorkerCrashedError:
                        raise WorkerLost(
                            f"task {i}: its Ray worker died {retries + 1} times (out of memory?)"
                        ) from None
                    on_result(i, result)
        except BaseException:
            for ref in pending:  # on Ctrl-C a local cluster's own processes got SIGINT too and may be gone
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise
    finally:
        ray.shutdown()
