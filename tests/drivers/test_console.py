"""The library's console lines (what C++ writes on file descriptors 1 and 2) go to the run's log, dmpctl's own
lines still reach the terminal: a child process plays both, as ur_rtde and dmpctl do in one process."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

CHILD = textwrap.dedent(
    """
    import os, sys, threading
    from pathlib import Path
    from dmpctl.drivers import console
    from dmpctl.drivers.console import LibraryConsole

    log, echo, late = Path(sys.argv[1]), sys.argv[2] == "echo", sys.argv[3] == "late"
    print("python stdout before")
    with LibraryConsole(log, echo=echo, in_flight=lambda: late) as lib:
        # what C++ does: write(2) and write(1) on the descriptors themselves, from threads of its own
        t = threading.Thread(target=lambda: (os.write(2, b"RTDEControlInterface: Could not receive data from "
                                                      b"robot...\\nRTDEReceiveInterface boost system Exception: "
                                                      b"(asio.misc:2) End of file\\n"), os.write(1, b"Reconnecting...\\n")))
        t.start(); t.join()
        console.note("warning: servoStop not confirmed", print)
        print("python stdout during")
        print("python stderr during", file=sys.stderr)
    os.write(2, b"C++ after the capture\\n")
    print("python stderr after", file=sys.stderr)
    print("cause:", lib.cause(), "where:", lib.where().strip("; "))
    """
)


def run_child(tmp_path: Path, echo: bool, late: bool = False) -> tuple[str, str, str]:
    log = tmp_path / "ur_rtde.log"
    proc = subprocess.run([sys.executable, "-c", CHILD, str(log), "echo" if echo else "-", "late" if late else "-"],
                          capture_output=True, text=True, timeout=60, check=True)  # fmt: skip
    return proc.stdout, proc.stderr, log.read_text()


def test_library_lines_go_to_the_log_and_dmpctl_lines_to_the_terminal(tmp_path):
    out, err, log = run_child(tmp_path, echo=False)
    assert out.splitlines()[:2] == ["python stdout before", "python stdout during"]
    assert err.splitlines() == ["python stderr during", "C++ after the capture", "python stderr after"]
    assert "Reconnecting" not in out and "RTDE" not in err
    body = [line.split(" ", 1)[1] for line in log.splitlines()[1:]]  # after the run's header, stamps cut
    assert log.startswith("--- ")
    assert sorted(body) == sorted([
        "RTDEControlInterface: Could not receive data from robot...",
        "RTDEReceiveInterface boost system Exception: (asio.misc:2) End of file",
        "Reconnecting...",
        "[dmpctl] warning: servoStop not confirmed",
    ])  # fmt: skip
    assert f"cause: End of file where: ur_rtde's messages in {tmp_path / 'ur_rtde.log'}" in out


def test_debug_shows_the_library_lines_too(tmp_path):
    _, err, log = run_child(tmp_path, echo=True)
    assert "ur_rtde: RTDEControlInterface: Could not receive data from robot..." in err.splitlines()
    assert "ur_rtde: Reconnecting..." in err.splitlines()
    assert "warning: servoStop not confirmed" in err.splitlines()  # dmpctl's own line, unprefixed
    assert "Reconnecting..." in log


def test_a_call_still_in_flight_prints_into_the_log_after_the_run(tmp_path):
    """A ur_rtde call abandoned inside C++ may print after the capture ends: that goes to the log too, while
    Python's own lines still reach the terminal."""
    _, err, log = run_child(tmp_path, echo=False, late=True)
    assert "C++ after the capture" not in err and "C++ after the capture" in log
    assert "python stderr during" in err and "python stderr after" in err
