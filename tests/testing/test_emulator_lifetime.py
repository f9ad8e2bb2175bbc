"""The emulator ends by itself, and the product never imports the test doubles."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.emulator import random_loopback

ROOT = Path(__file__).resolve().parents[2]


def _emulator_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "dmpctl.testing.ur_emulator", "--host", random_loopback(), *args]


@pytest.mark.realtime
def test_exits_when_no_client_comes():
    proc = subprocess.run(_emulator_cmd("--idle-timeout", "0.5"), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert "ready" in proc.stdout and "exit: no client for 0.5 s" in proc.stdout


@pytest.mark.realtime
def test_exits_when_its_parent_dies(tmp_path):
    out = tmp_path / "emulator.out"
    # an intermediate parent starts the emulator and dies at once; the emulator must notice and leave
    parent = (
        "import subprocess, sys; "
        f"subprocess.Popen({_emulator_cmd('--idle-timeout', '60')!r}, stdout=open({str(out)!r}, 'w')); "
        "import time; time.sleep(3)"
    )
    subprocess.run([sys.executable, "-c", parent], timeout=60)
    end = time.monotonic() + 20
    while time.monotonic() < end and "exit:" not in out.read_text():
        time.sleep(0.1)
    assert "exit: parent process gone" in out.read_text()


def test_the_product_never_imports_dmpctl_testing():
    offenders = [
        str(p.relative_to(ROOT))
        for p in (ROOT / "dmpctl").rglob("*.py")
        if "testing" not in p.relative_to(ROOT / "dmpctl").parts
        and re.search(r"^\s*(from|import)\s+dmpctl\.testing", p.read_text(), re.MULTILINE)
    ]
    assert offenders == []
