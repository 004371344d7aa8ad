"""The one table style of the commands (``dfcoa_net.tables``): the same cells as a rich table
and as Markdown, figures right-aligned, headers wrapped instead of widening the table."""

from __future__ import annotations

import re

from rich.console import Console

from dfcoa_net.tables import TextTable, align_figures, rich_table


def _render(renderable, width: int = 80) -> str:
    console = Console(width=width, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(renderable)
    return console.export_text()


def test_markdown_of_a_table_with_title_and_caption():
    t = TextTable(("case", "mean ms", "ratio"), [("a", "1.50", "2x"), ("b", "10.25", "-")],
                  title="Title", caption="Caption.", align=align_figures(3))
    assert t.markdown() == ("Title\n\n| case | mean ms | ratio |\n|---|---:|---:|\n"
                            "| a | 1.50 | 2x |\n| b | 10.25 | - |\n\nCaption.")
    assert TextTable(("x",), [("1",)]).markdown() == "| x |\n|---|\n| 1 |"


def test_rich_table_has_the_rows_figures_right_aligned_and_the_caption_below():
    t = TextTable(("case", "mean ms"), [("a", "1.5"), ("bbbbbb", "10.25")], title="T",
                  caption="the caption line", align="lr")
    text = _render(t.rich())
    rows = [ln for ln in text.splitlines() if ln.startswith("│")]
    assert rows == ["│ a      │     1.5 │", "│ bbbbbb │   10.25 │"]
    assert "┃ case   ┃ mean ms ┃" in text  # room enough: the header stays on one line
    assert text.rstrip().splitlines()[-1] == "the caption line"


def test_a_long_header_wraps_in_a_narrow_terminal_rather_than_fold_the_figures():
    columns = ("condition", *(f"a rather long header number {i}" for i in range(6)))
    table = rich_table("t", columns, [("none", *("0.1234",) * 6)], align_figures(7))
    narrow = _render(table, width=80)
    assert max(len(ln) for ln in narrow.splitlines()) <= 80
    body = [ln for ln in narrow.splitlines() if ln.startswith("│")]
    assert len(body) == 1 and body[0].count("0.1234") == 6  # no figure folded
    assert re.search(r"┃ +header ┃", narrow)  # the headers wrapped, a word a line
    wide = _render(table, width=250)
    assert "a rather long header number 5" in wide
    assert len(wide.splitlines()) == 6  # title, top, one header line, rule, row, bottom
