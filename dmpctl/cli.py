"""The ``dmpctl`` console script: the process's set-up before any import of numpy, then the click group of
:mod:`dmpctl.commands.group` (one thin command per pipeline stage, each calling its stage in
:mod:`dmpctl.stages`), and the way the process ends. ``cli``, ``COMMAND_MODULES`` and the helpers of the
group are importable from here as before.
"""

from __future__ import annotations

import gc
import os
import sys
from typing import NoReturn

# One BLAS thread unless the user says otherwise (read when numpy loads, so before any command imports it):
# many small matrix products, which threads make slower (docs/design/layout.md, "Start-up of a command").
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# Collect cyclic garbage after 50,000 new container objects instead of 700: the imports' objects live as long
# as the process, and collecting over them finds nothing (same page of the docs).
gc.set_threshold(50_000, *gc.get_threshold()[1:])

from dmpctl.commands.group import (  # noqa: E402
    COMMAND_MODULES,
    INTERRUPTED,
    OUT_PARAMS,
    cli,
    handle_errors,
    json_option,
    print_summary,
)

__all__ = ["COMMAND_MODULES", "OUT_PARAMS", "cli", "handle_errors", "json_option", "main", "print_summary"]


def _end_now(exc: SystemExit) -> NoReturn:
    """End the process with ``exc``'s code at once, its output flushed, without finalizing the interpreter."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(exc.code if isinstance(exc.code, int) else 1)


def main() -> None:
    try:
        cli(prog_name="dmpctl")
    except SystemExit as exc:
        rtde = sys.modules.get("dmpctl.drivers.rtde")
        if rtde is not None and rtde.calls_in_flight():
            # a ur_rtde call abandoned after its timeout still runs in C++: finalizing the interpreter would
            # destroy the interfaces it uses (a crash, exit -11, instead of the one-line error already out)
            _end_now(exc)
        if INTERRUPTED.is_set():
            # Ctrl-C or SIGTERM: the command's own clean-up has run (workers terminated, every output whole or
            # absent, the lock released) and its message is out. End here: the interpreter's exit would still
            # join every thread, and the manager thread of an interrupted ProcessPoolExecutor can wait forever
            # on a future or a pipe a terminated worker left behind (the likely cause of an execute that once
            # hung 20 s after its Ctrl-C).
            if "multiprocessing" in sys.modules:
                # what multiprocessing's exit handler does first, without joining threads: unlink the pool's
                # semaphores (else its resource tracker warns of "leaked semaphore objects" as it removes them)
                from multiprocessing import util

                util._run_finalizers(0)
            _end_now(exc)
        raise
    finally:
        # The process ends here: spare the interpreter its last full collection over every object of the
        # imports (modules are torn down by reference counting all the same; ~4 % of `generate`).
        gc.freeze()
