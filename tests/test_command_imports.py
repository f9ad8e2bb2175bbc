"""A command imports what it uses and no more (issue 8 §6: whole-process speed is mostly imports).

Each check runs the command as the console script does (``dmpctl.cli:main``) in a fresh interpreter and reads
``sys.modules`` and the collector's state at its end: facts, not timings (speed is measured in make bench).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

#: Heavy libraries that `generate --no-plots` of a joint model does not need (import times on an idle 2-core
#: machine: pandas 0.3 s, scipy.linalg 0.15 s, pinocchio 0.2 s, matplotlib 0.2 s, python-jsonschema 0.04 s).
NOT_FOR_GENERATE = (
    "pandas",
    "scipy",
    "pinocchio",
    "yourdfpy",
    "matplotlib",
    "jsonschema",  # python-jsonschema words the error of an invalid file only
    "rosbags",
    "mujoco",
    "rich",  # stderr is a pipe here: the summary is plain text and there is no progress bar (dmpctl/output.py)
)
#: The modules of the other commands (cli.COMMAND_MODULES): `--help` lists them all, `generate` needs its own.
OTHER_COMMANDS = ("dmpctl.commands.run", "dmpctl.commands.sweep")

_RUN = (
    "import gc, json, sys\n"
    "sys.argv = ['dmpctl', *sys.argv[1:]]\n"
    "from dmpctl.cli import main\n"
    "try:\n"
    "    main()\n"
    "except SystemExit as exc:\n"
    "    code = exc.code\n"
    "print(json.dumps({'code': code, 'modules': sorted(sys.modules), 'threshold': gc.get_threshold()[0],\n"
    "                  'frozen': gc.get_freeze_count()}))\n"
)


#: what the user's environment would say to rich: draw anyway
_NOT_FORCED = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "TTY_COMPATIBLE")}


def run_main(*args) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _RUN, *map(str, args)], capture_output=True, text=True, env=_NOT_FORCED
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def loaded(modules: list[str], name: str) -> bool:
    return any(m == name or m.startswith(name + ".") for m in modules)


def test_generate_imports_only_what_it_uses(pipeline, tmp_path):
    run = run_main("generate", pipeline["model"], "--out", tmp_path / "holes", "--no-plots")
    assert run["code"] == 0
    assert (tmp_path / "holes" / "hole_1.csv").is_file()
    assert [m for m in (*NOT_FOR_GENERATE, *OTHER_COMMANDS) if loaded(run["modules"], m)] == []
    assert loaded(run["modules"], "numpy") and loaded(run["modules"], "orjson")  # the check sees imports


def test_help_imports_no_numpy():
    run = run_main("--help")
    assert run["code"] == 0
    assert [m for m in ("numpy", *NOT_FOR_GENERATE) if loaded(run["modules"], m)] == []


def test_command_process_collects_rarely_and_skips_the_last_collection(pipeline, tmp_path):
    """cli.py raises the first-generation threshold (the imports' objects live as long as the process) and
    freezes what is left at the end, so the interpreter does not traverse it once more on exit."""
    run = run_main("generate", pipeline["model"], "--out", tmp_path / "holes", "--no-plots")
    assert run["threshold"] >= 10_000
    assert run["frozen"] > 0


def test_fit_imports_no_dtw_filter(pipeline, tmp_path):
    """scipy.ndimage smooths DTW time maps only (fit --align dtw); the default fit does without it."""
    tasks = sorted(pipeline["task"].glob("*.csv"))
    run = run_main("fit", *tasks, "--out", tmp_path / "model.json", "--no-plots")
    assert run["code"] == 0
    assert not loaded(run["modules"], "scipy.ndimage")
    assert not loaded(run["modules"], "matplotlib")


def test_every_command_is_found_in_the_module_the_group_names():
    """cli.COMMAND_MODULES is what the lazy group imports for a command: it must name each command's module,
    and every command the modules define must be in it."""
    import importlib

    from dmpctl.cli import COMMAND_MODULES, cli

    for module in set(COMMAND_MODULES.values()):
        importlib.import_module(f"dmpctl.commands.{module}")
    assert sorted(cli.commands) == sorted(COMMAND_MODULES)
    for name, command in cli.commands.items():
        assert command.callback.__module__ == f"dmpctl.commands.{COMMAND_MODULES[name]}", name
