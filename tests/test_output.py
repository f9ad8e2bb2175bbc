"""What commands print for people: rich on a terminal, plain aligned text in pipes and logs (dmpctl/output.py)."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
import threading

import pytest

from dmpctl.output import Output, Table, plain, width

BOX = set("┏┓┗┛━┃┡┩│└┘─")


def grid() -> Table:
    table = Table(title="generate → [bold]out[/]")
    table.add_column("r mm", justify="right")
    table.add_column("max q̇ °/s", justify="right")  # a combining dot: 9 columns on a terminal, 10 code points
    table.add_column("note")
    table.add_row("30", "10.1", "ok")
    table.add_row("150", "12.8", "[yellow]slow[/]")
    table.add_section()
    table.add_row("all", "12.8", "[0.1, 0.2]")
    return table


def test_plain_table_aligns_columns_by_terminal_width():
    lines = grid().text().splitlines()
    assert lines[0] == "generate → out"
    header, rule, *rows = lines[1:]
    assert header.split("  ") == ["r mm", "max q̇ °/s", "note"]
    assert rule == "----  ---------  ----------"  # the rule is as wide as each column's widest cell
    assert rows == [
        "  30       10.1  ok",
        " 150       12.8  slow",
        "----  ---------  ----------",  # the section
        " all       12.8  [0.1, 0.2]",
    ]


def test_markup_tags_are_dropped_and_text_in_brackets_is_kept():
    assert plain("[yellow]warning[/]: x") == "warning: x"
    assert plain("[bold red]incomplete[/]: 3 of 4") == "incomplete: 3 of 4"
    for text in ("leaves [-6.2832, 6.2832] rad", "[Errno 2] No such file", "a \\[literal] tag"):
        assert "[" in plain(text) and "]" in plain(text)
    assert plain("a \\[literal] tag") == "a [literal] tag"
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
    assert [c.header for c in rich_table.columns] == ["r mm", "max q̇ °/s", "note"]
    assert rich_table.row_count == 3
    assert list(rich_table.columns[0].cells) == ["30", "150", "all"]
    assert rich_table.rows[1].end_section  # the section starts after the second row


def test_a_pipe_gets_plain_text(capsys, monkeypatch):
    for var in ("FORCE_COLOR", "TTY_COMPATIBLE"):
        monkeypatch.delenv(var, raising=False)
    out = Output()
    out.print(grid())
    out.print("[yellow]note[/]: no force profile")
    err = capsys.readouterr().err
    assert not BOX & set(err) and "\x1b" not in err
    assert err.splitlines()[-1] == "note: no force profile"
    assert out._rich is None  # rich was never loaded for it


def test_force_color_asks_for_rich(capsys, monkeypatch):
    monkeypatch.setenv("FORCE_COLOR", "1")
    Output().print(grid())
    err = capsys.readouterr().err
    assert BOX & set(err) and "\x1b[" in err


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
