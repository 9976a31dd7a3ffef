"""A study's summary as markdown: numbers to three significant figures, medians with their
intervals, tables, and the one-line message of a run that raised. Shared by the studies that
keep their rows in a :class:`~mpcattack.study.store.ResultStore`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def fmt(v: float | None) -> str:
    """``v`` to three significant figures; "—" for None and NaN."""
    return "—" if v is None or v != v else f"{v:.3g}"


def interval(median: float, low: float, high: float) -> str:
    """``"median [low, high]"`` (as :func:`fmt`), "—" when the median is NaN."""
    return "—" if median != median else f"{fmt(median)} [{fmt(low)}, {fmt(high)}]"


def markdown_table(head: Sequence[str], lines: Sequence[Sequence[str]]) -> str:
    """A markdown table: the header ``head``, then one row per entry of ``lines``."""
    return "\n".join(["| " + " | ".join(head) + " |", "|" + " --- |" * len(head),
                      *("| " + " | ".join(cells) + " |" for cells in lines)])


def error_message(exc: BaseException) -> str:
    """The exception's type and the first line of its text, at most 300 characters: a row's
    ``error`` cell."""
    return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:300]


def publish(text: str, *paths: Path | None) -> None:
    """Write a study's report to each of ``paths`` (None skipped; folders made) and print
    it."""
    for path in paths:
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    print(text)
