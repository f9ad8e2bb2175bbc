"""What commands print for people: rich on a terminal, plain aligned text in pipes and logs (dmpctl/output.py)."""

from __future__ import annotations

import io
import os
import pty
import subprocess
import sys
import threading

import pytest

from dmpctl.output import Output, Table, width

BOX = set("┏┓┗┛━┃┡┩│└┘─")


def grid() -> Table:
    table = Table(title="generate → out [mm]")
    table.add_column("r mm", justify="right")
    table.add_column("max q̇ °/s", justify="right")  # a combining dot: 9 columns on a terminal, 10 code points
    table.add_column("note")
    table.add_row("30", "10.1", "ok")
    table.add_row("150", "12.8", "[hole 3]")
    table.add_section()
    table.add_row("all", "12.8", "[0.1, 0.2]")
    return table


def test_plain_table_aligns_columns_by_terminal_width():
    lines = grid().text().splitlines()
    assert lines[0] == "generate → out [mm]"
    header, rule, *rows = lines[1:]
    assert header.split("  ") == ["r mm", "max q̇ °/s", "note"]
    assert rule == "----  ---------  ----------"  # the rule is as wide as each column's widest cell
    assert rows == [
        "  30       10.1  ok",
        " 150       12.8  [hole 3]",
        "----  ---------  ----------",  # the section
        " all       12.8  [0.1, 0.2]",
    ]


def test_text_is_never_markup():
    """A unit in brackets, a file name or a reason: shown as written by both renderers (rich would drop
    ``[mm]`` or ``[hole 3]`` as a style tag if it parsed them)."""
    from rich.console import Console

    rich_console = Console(file=io.StringIO(), width=200, color_system=None)
    rich_console.print(grid().to_rich())
    drawn = rich_console.file.getvalue()
    for text in ("generate → out [mm]", "[hole 3]", "[0.1, 0.2]", "max q̇ °/s"):
        assert text in grid().text() and text in drawn
    assert width("q̇") == 1 and width("表") == 2 and width("abc") == 3


def test_rows_must_fill_the_columns():
    table = Table()
    table.add_column("a")
    with pytest.raises(ValueError, match="2 cells for 1 columns"):
        table.add_row("1", "2")
    with pytest.raises(ValueError, match="justify"):
        table.add_column("b", justify="middle")


def test_the_rich_rendering_has_the_same_cells():
    rich_table = grid().to_rich()
    assert [str(c.header) for c in rich_table.columns] == ["r mm", "max q̇ °/s", "note"]
    assert rich_table.row_count == 3
    assert [str(c) for c in rich_table.columns[0].cells] == ["30", "150", "all"]
    assert rich_table.rows[1].end_section  # the section starts after the second row


def test_a_pipe_gets_plain_text(capsys, monkeypatch):
    for var in ("FORCE_COLOR", "TTY_COMPATIBLE"):
        monkeypatch.delenv(var, raising=False)
    out = Output()
    out.print(grid())
    out.print("no force profile [fx, fy, fz]", label="note")
    err = capsys.readouterr().err
    assert not BOX & set(err) and "\x1b" not in err
    assert err.splitlines()[-1] == "note: no force profile [fx, fy, fz]"


def test_a_pipe_never_loads_rich():
    """rich costs its import only where it draws: a command whose stderr is a pipe never imports it."""
    script = (
        "import sys\n"
        "from dmpctl.output import Output, Table\n"
        "table = Table(title='t')\n"
        "table.add_column('a')\n"
        "table.add_row('1')\n"
        "Output().print(table)\n"
        "Output().print('text', label='note')\n"
        "print('rich' in sys.modules)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "TTY_COMPATIBLE")}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines()[-1] == "note: text"  # it printed, plainly
    assert done.stdout == "False\n"


def test_force_color_asks_for_rich(capsys, monkeypatch):
    monkeypatch.setenv("FORCE_COLOR", "1")
    out = Output()
    out.print(grid())
    out.print("leaves [0.1, 0.2] rad", label="refused", style="bold red")
    err = capsys.readouterr().err
    assert BOX & set(err) and "\x1b[" in err
    assert "\x1b[1;31mrefused\x1b[0m: leaves [0.1, 0.2] rad" in err  # the label coloured, the text as it is


def test_a_terminal_gets_rich():
    """stderr on a pseudo-terminal, in a fresh interpreter: boxes and colour, rich imported."""
    master, slave = pty.openpty()
    script = (
        "import sys\nfrom dmpctl.output import console, Table\nt = Table(title='x')\nt.add_column('a')\n"
        "t.add_row('1')\nconsole.print(t)\nprint('rich' in sys.modules)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "TTY_COMPATIBLE")}
    env["TERM"] = "xterm"
    chunks: list[bytes] = []

    def read() -> None:
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # the slave side closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    proc = subprocess.run(
        [sys.executable, "-c", script], stderr=slave, stdout=subprocess.PIPE, env=env, timeout=60
    )
    os.close(slave)
    reader.join(timeout=10)
    os.close(master)
    drawn = b"".join(chunks).decode("utf-8", "replace")
    assert proc.returncode == 0
    assert proc.stdout.decode().strip() == "True"
    assert BOX & set(drawn)


class FakeBar:
    """The calls rich's Progress gets from DeferredProgress."""

    def __init__(self) -> None:
        self.tasks: dict[int, dict] = {}
        self.running = False

    def start(self) -> None:
        self.running = True

    def stop(self) -> None:
        self.running = False

    def add_task(self, description: str, total=None, completed=0, **fields) -> int:
        self.tasks[len(self.tasks)] = {"description": description, "total": total, "completed": completed}
        return len(self.tasks) - 1

    def advance(self, task_id: int, advance: float = 1) -> None:
        self.tasks[task_id]["completed"] += advance

    def update(self, task_id: int, **fields) -> None:
        self.tasks[task_id].update(fields)


def test_short_work_draws_no_bar():
    from dmpctl.progress import DeferredProgress

    made = []
    progress = DeferredProgress(lambda: made.append(FakeBar()) or made[-1], show_after=60.0)
    task = progress.add_task("generate", total=40)
    progress.advance(task, 40)
    progress.close()
    progress.show()  # a timer that fires after the work ended draws nothing either
    assert made == []


def test_a_deferred_bar_starts_where_the_work_is_and_follows_it():
    from dmpctl.progress import DeferredProgress

    bar = FakeBar()
    progress = DeferredProgress(lambda: bar, show_after=60.0)
    episodes = progress.add_task("sweep: episodes", total=8, completed=3)  # a resumed sweep
    learn = progress.add_task("sweep: learn cells", total=2)
    progress.advance(episodes)
    progress.update(learn, completed=1)
    progress.show()  # what the timer does after SHOW_AFTER_S
    assert bar.running
    assert bar.tasks == {
        0: {"description": "sweep: episodes", "total": 8, "completed": 4},
        1: {"description": "sweep: learn cells", "total": 2, "completed": 1},
    }
    progress.advance(episodes, 2)
    late = progress.add_task("evaluate", total=5)
    progress.advance(late)
    assert bar.tasks[0]["completed"] == 6 and bar.tasks[2] == {
        "description": "evaluate",
        "total": 5,
        "completed": 1,
    }
    progress.close()
    assert not bar.running


def test_the_deferred_bar_is_rich_s_bar(capsys, monkeypatch):
    from dmpctl.progress import DeferredProgress, rich_bar

    monkeypatch.setenv("FORCE_COLOR", "1")
    progress = DeferredProgress(rich_bar, show_after=3600.0)
    task = progress.add_task("fit", total=4)
    progress.advance(task, 3)
    progress.show()
    progress.close()
    err = capsys.readouterr().err
    assert "fit" in err and "3/4" in err and "━" in err
