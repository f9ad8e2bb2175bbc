"""The ``dmpctl`` click group and what every command shares: one-line errors, the ``--json`` option and the
summary. Each module of :mod:`dmpctl.commands` registers its commands on :data:`cli` when it is imported,
which the group does on first use (:data:`COMMAND_MODULES`); :mod:`dmpctl.cli` is the console script.

Exit codes: 0 success, 1 bad data or a refused command (one line ``error: FILE[:ROW[:COLUMN]]: what``),
2 usage errors (click's own). ``--debug`` shows the traceback instead of the one-line error.
"""

from __future__ import annotations

import functools
import importlib
import json
import sys
import threading
from collections.abc import Callable
from typing import Any

import click

from dmpctl import __version__
from dmpctl.errors import DmpctlError, Interrupted


def _fail(message: str) -> None:
    click.echo(f"error: {message}", err=True)
    sys.exit(1)


#: Set when Ctrl-C or SIGTERM stopped the command (see :func:`main`).
INTERRUPTED = threading.Event()

#: The parameter names under which commands take their output (``--out``); it is locked while they run.
OUT_PARAMS = ("out_dir", "out_path")


def handle_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn the errors a user can fix into one line and exit code 1 (traceback only with --debug).

    A command's ``--out`` is locked while it runs (:mod:`dmpctl.io.lock`): a second command writing the same
    output at the same time is refused instead of interleaving its files.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        ctx = click.get_current_context()
        debug = bool(ctx.find_root().params.get("debug"))
        try:
            out = next((kwargs[k] for k in OUT_PARAMS if kwargs.get(k) is not None), None)
            if out is None:
                return func(*args, **kwargs)
            from dmpctl.io.lock import output_lock

            with output_lock(out):
                return func(*args, **kwargs)
        except Exception as exc:
            # dmp/ is imported only by the commands that use it (the --help floor), so its error type is too
            from dmpctl.dmp.errors import DMPError

            if isinstance(exc, Interrupted):
                INTERRUPTED.set()
            if debug or not isinstance(exc, DmpctlError | DMPError | OSError):
                raise
            if isinstance(exc, OSError) and not isinstance(exc, DmpctlError):
                name = f"{exc.filename}: " if exc.filename else ""
                _fail(f"{name}{exc.strerror or exc}")
            _fail(str(exc))
        except KeyboardInterrupt:
            INTERRUPTED.set()
            if debug:
                raise
            _fail("interrupted")

    return wrapper


def print_summary(summary: dict[str, Any], as_json: bool, render: Callable[[dict[str, Any]], None]) -> None:
    """Machine-readable JSON on stdout with --json, else ``render`` for people (:mod:`dmpctl.output`)."""
    if as_json:
        click.echo(json.dumps(summary, indent=2, default=str))
    else:
        render(summary)


json_option = click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")


#: The module of :mod:`dmpctl.commands` that defines each command. A command's module is imported when the
#: command is run or listed, so ``dmpctl generate`` does not build the options of record, execute and sweep.
COMMAND_MODULES = {
    "convert": "learn", "fit": "learn", "generate": "learn",
    "record": "run", "execute": "run", "evaluate": "run",
    "sweep": "sweep", "compare": "sweep",
}  # fmt: skip


class LazyGroup(click.Group):
    """A group whose commands register themselves when their module is imported, on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMAND_MODULES)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in COMMAND_MODULES and cmd_name not in self.commands:
            importlib.import_module(f"dmpctl.commands.{COMMAND_MODULES[cmd_name]}")
        return super().get_command(ctx, cmd_name)


@click.group(
    cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 110}
)
@click.version_option(__version__, prog_name="dmpctl")
@click.option("--debug", is_flag=True, help="Show full tracebacks instead of one-line errors.")
def cli(debug: bool) -> None:
    """Teach a UR5 peg-in-hole by demonstration and generalise it with Dynamic Movement Primitives.

    \b
    The stages pass files to each other:
      record   -> bags of demonstrations (MuJoCo simulation or a real UR over RTDE)
      convert  -> 100 Hz task-space CSVs (forward kinematics, base-frame forces)
      fit      -> model.json (DMPs of Ijspeert et al. 2013)
      generate -> per-hole joint trajectories and the force profile
      execute  -> execution logs (simulation, RTDE, or ROS export)
      evaluate -> success table, results.csv, figures and report.html
    and, for a study over many simulated robots and teachers:
      sweep    -> all of the above per robot × teacher, success rates with intervals, report.html
      compare  -> two sweeps side by side on their paired episodes (McNemar, Wilson)
    """
