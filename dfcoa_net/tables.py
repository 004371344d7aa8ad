"""The tables the commands print: one rich style for all of them (bundled scenarios,
benchmarks, experiment summaries), and the same cells as Markdown for files and docs.

A ``TextTable`` holds cells already formatted as text, so the terminal table and the Markdown
one show the same figures; ``rich_table`` is the style (a title, columns that fold rather than
cut a long cell, figures right-aligned).
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field


def align_figures(n_columns: int) -> str:
    """The ``align`` of a table whose first column names the row and the rest are figures."""
    return "l" + "r" * (n_columns - 1)


def rich_table(title: str | None, columns: Sequence[str], rows: Iterable[Sequence[str]],
               align: str = ""):
    """A rich table (a renderable); ``align`` has one letter per column, ``r`` right-aligns
    it (a missing letter is ``l``). When the table is wider than the terminal, each header
    wraps onto lines of its own, down to its column's widest cell or its longest word, before
    rich folds any cell."""
    return _Fitted(title, tuple(columns), [tuple(r) for r in rows], align)


@dataclass(frozen=True)
class _Fitted:
    title: str | None
    columns: tuple[str, ...]
    rows: list[tuple[str, ...]]
    align: str

    def table(self, wrap: bool):
        from rich.table import Table

        t = Table(title=self.title)
        for i, col in enumerate(self.columns):
            if wrap:
                width = max([len(w) for w in col.split()] + [len(r[i]) for r in self.rows])
                col = "\n".join(textwrap.wrap(col, width)) or col
            t.add_column(col, overflow="fold",
                         justify="right" if self.align[i:i + 1] == "r" else "left")
        for row in self.rows:
            t.add_row(*row)
        return t

    def __rich_console__(self, console, options):
        from rich.measure import Measurement

        wide = self.table(wrap=False)
        # its natural width: measured without the terminal's limit, which the measure clamps to
        natural = Measurement.get(console, options.update_width(1 << 20), wide).maximum
        yield wide if natural <= options.max_width else self.table(wrap=True)


@dataclass(frozen=True)
class TextTable:
    """Cells as text. ``title`` and ``caption`` are the lines before and after the table;
    ``align`` as for ``rich_table`` (``---:`` in Markdown)."""

    columns: tuple[str, ...]
    rows: list[tuple[str, ...]] = field(default_factory=list)
    title: str | None = None
    caption: str | None = None
    align: str = ""

    def rich(self):
        """The rich table; with a caption, the table and the caption as a line of its own
        below it (wrapped at the terminal's width, not the table's)."""
        from rich.console import Group
        from rich.text import Text

        t = rich_table(self.title, self.columns, self.rows, self.align)
        return Group(t, Text(self.caption)) if self.caption else t

    def markdown(self) -> str:
        """``title``, a blank line, the table, a blank line, ``caption`` (each when set)."""
        lines = ["| " + " | ".join(self.columns) + " |",
                 "|" + "".join("---:|" if self.align[i:i + 1] == "r" else "---|"
                               for i in range(len(self.columns)))]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n\n".join(p for p in (self.title, "\n".join(lines), self.caption) if p)
