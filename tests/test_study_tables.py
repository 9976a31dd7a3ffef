"""mpcattack.study.tables: the numbers and tables of the study pages, and where they go."""

from __future__ import annotations

import math

from mpcattack.study.tables import error_message, fmt, interval, markdown_table, publish


def test_fmt_three_significant_figures_and_missing():
    assert fmt(1.23456) == "1.23" and fmt(1234.5) == "1.23e+03" and fmt(0.000123456) == "0.000123"
    assert fmt(None) == "—" and fmt(math.nan) == "—" and fmt(2.0) == "2"


def test_interval_and_table():
    assert interval(1.5, 1.25, 2.0) == "1.5 [1.25, 2]" and interval(math.nan, 0, 1) == "—"
    assert markdown_table(["a", "b"], [["1", "2"], ["3", "4"]]) == (
        "| a | b |\n| --- | --- |\n| 1 | 2 |\n| 3 | 4 |")


def test_error_message_first_line_and_bounded():
    assert error_message(ValueError("bad x\nmore")) == "ValueError: bad x"
    assert len(error_message(RuntimeError("y" * 1000))) == 300


def test_publish_writes_every_path_and_prints(tmp_path, capsys):
    page, doc = tmp_path / "summary.md", tmp_path / "docs" / "results" / "page.md"
    publish("# report\n", page, None, doc)
    assert page.read_text() == doc.read_text() == "# report\n"
    assert capsys.readouterr().out == "# report\n\n"
