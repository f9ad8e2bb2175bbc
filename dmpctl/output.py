"""What the commands print for people, on stderr: tables and lines of text.

On a terminal rich draws them (boxes, colour, wrapping to the window). To a pipe or a file — a Makefile's
log, a batch job, ``2>&1 | tee`` — they are plain text: the title, the header and the rows in aligned
columns, lines never wrapped, so a log can be grepped and diffed; and a command whose output is piped
imports no rich (0.04-0.05 s of a 0.25 s ``generate``: make bench, the ``drawn by rich`` row against the
plain one). ``FORCE_COLOR`` or ``TTY_COMPATIBLE`` (rich's own variables) ask for rich's drawing anywhere.
Machines read ``--json`` on stdout instead.

Text is printed as it is, never parsed as rich markup: a unit like ``[mm]`` in a header, a file name or a
refusal's reason in brackets shows as written. Colour comes only from a line's ``label`` (``note:``).
"""

from __future__ import annotations

import os
import sys
import unicodedata
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import rich.table


def on_terminal() -> bool:
    """Whether stderr is drawn for a person: a terminal that is not dumb, or rich's variables forcing it."""
    if os.environ.get("FORCE_COLOR") or os.environ.get("TTY_COMPATIBLE") == "1":
        return True
    stream = sys.stderr
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False
    return tty and os.environ.get("TERM", "").lower() not in ("dumb", "unknown")


def width(text: str) -> int:
    """Columns ``text`` takes on a terminal: combining marks (the dot of q̇) take none, wide characters two."""
    return sum(
        0 if unicodedata.combining(c) else 2 if unicodedata.east_asian_width(c) in "WF" else 1 for c in text
    )


@dataclass
class Column:
    header: str
    justify: str = "left"
    #: rich's column options (no_wrap, min_width, max_width, overflow, style): drawing only
    rich: dict[str, Any] = field(default_factory=dict)


@dataclass
class Table:
    """A table of text cells: rows, optionally in sections, under a title."""

    title: str = ""
    columns: list[Column] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    #: indices into ``rows`` before which a section starts (a rule across the table)
    sections: list[int] = field(default_factory=list)
    #: rich's style of each row (``"bold"``: a total), drawing only
    styles: list[str | None] = field(default_factory=list)

    @property
    def row_count(self) -> int:
        return len(self.rows)

    def add_column(self, header: str, justify: str = "left", **rich_options: Any) -> None:
        if justify not in ("left", "right", "center"):
            raise ValueError(f"justify must be left, right or center, not {justify!r}")
        self.columns.append(Column(header, justify, rich_options))

    def add_row(self, *cells: str, style: str | None = None) -> None:
        if len(cells) != len(self.columns):
            raise ValueError(f"{len(cells)} cells for {len(self.columns)} columns")
        self.rows.append([str(c) for c in cells])
        self.styles.append(style)

    def add_section(self) -> None:
        self.sections.append(len(self.rows))

    def text(self) -> str:
        """The table as plain text: title, header, a rule, the rows (two spaces between columns)."""
        cells = [[c.header for c in self.columns]] + self.rows
        widths = [max(width(row[j]) for row in cells) for j in range(len(self.columns))]

        def line(row: list[str]) -> str:
            out = []
            for cell, w, col in zip(row, widths, self.columns, strict=True):
                pad = w - width(cell)
                left = {"left": 0, "right": pad, "center": pad // 2}[col.justify]
                out.append(" " * left + cell + " " * (pad - left))
            return "  ".join(out).rstrip()

        rule = "  ".join("-" * w for w in widths)
        lines = [self.title] if self.title else []
        lines += [line(cells[0]), rule]
        for k, row in enumerate(cells[1:]):
            if k in self.sections and k > 0:
                lines.append(rule)
            lines.append(line(row))
        return "\n".join(lines)

    def to_rich(self) -> rich.table.Table:
        """The same table as a rich Table."""
        from rich.table import Table as RichTable
        from rich.text import Text  # text, not markup

        table = RichTable(title=Text(self.title, style="italic") if self.title else None)
        for c in self.columns:
            table.add_column(Text(c.header), justify=c.justify, **c.rich)
        for k, row in enumerate(self.rows):
            if k in self.sections and k > 0:
                table.add_section()
            table.add_row(*map(Text, row), style=self.styles[k])
        return table


class Output:
    """stderr for people: rich on a terminal (made on first use), plain text elsewhere (see the module)."""

    def __init__(self) -> None:
        self._rich = None

    def print(self, item: str | Table = "", label: str | None = None, style: str = "yellow") -> None:
        """A table, or a line of text as it is; ``label`` (``note``, ``warning``) goes before the line as
        ``label: ``, in ``style`` on a terminal."""
        if not on_terminal():
            text = item.text() if isinstance(item, Table) else f"{label}: {item}" if label else item
            sys.stderr.write(text + "\n")
            return
        if self._rich is None:
            from rich.console import Console

            # no :emoji: codes in what dmpctl prints: rich would load its 4,000-entry emoji table
            self._rich = Console(stderr=True, emoji=False, markup=False, highlight=False)
        if isinstance(item, Table):
            self._rich.print(item.to_rich())
        elif label:
            from rich.text import Text

            self._rich.print(Text.assemble((label, style), f": {item}"))
        else:
            self._rich.print(item)


console = Output()
