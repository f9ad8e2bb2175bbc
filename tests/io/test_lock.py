"""The output lock: a second command writing the same --out is refused; a dead holder leaves no stale lock."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.cli import DEMOS, run_cli

from dmpctl.io.lock import OutputLocked, lock_path, output_lock

HOLD = """
import sys, time
from dmpctl.io.lock import output_lock
with output_lock(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(60)
"""


@pytest.fixture
def holder(tmp_path):
    """Another process holding the lock of tmp_path/out (killed by the test or at teardown)."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    yield out, proc
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_second_writer_is_refused_with_the_holder_named(holder):
    out, proc = holder
    code, _, err = run_cli("convert", *DEMOS[:2], "--out", out)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {out}: is being written by another dmpctl command (pid {proc.pid}")
    assert not out.exists(), "the refused command wrote something"


def test_a_killed_holder_leaves_no_stale_lock(holder):
    out, proc = holder
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert lock_path(out).exists()  # the file stays, but the kernel dropped the lock with the process
    code, _, err = run_cli("convert", *DEMOS[:2], "--out", out)
    assert code == 0, err
    assert len(list(out.glob("*.csv"))) == 2
    assert not lock_path(out).exists(), "the lock file is removed on release"


def test_lock_is_reentrant_in_one_process_and_exclusive_across(tmp_path):
    out = tmp_path / "model.json"  # a file output locks the same way
    with output_lock(out), output_lock(out):
        assert lock_path(out).read_text().startswith(f"{os.getpid()} ")
        probe = subprocess.run(
            [sys.executable, "-c", HOLD, str(out)], capture_output=True, text=True, timeout=60
        )
        assert probe.returncode == 1 and "OutputLocked" in probe.stderr
    assert not lock_path(out).exists()
    # free again: another process takes it at once
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(OutputLocked), output_lock(out):
            pass
    finally:
        proc.kill()
        proc.wait()
    with output_lock(out):  # the killed holder's file is still there, its lock is not
        pass
    assert not lock_path(out).exists()


def test_relative_and_absolute_paths_share_one_lock(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with output_lock(Path("runs")):
        assert lock_path(tmp_path / "runs").exists()
