"""Markdown tables read back into their cells, so that tests check a table's content and shape,
not the padding that tabulate lays out."""

from __future__ import annotations

import re

_SEPARATOR = re.compile(r"^\|(\s*:?-+:?\s*\|)+$")
_PIPE = re.compile(r"(?<!\\)\|")


def _cells(line: str) -> list[str]:
    parts = _PIPE.split(line.strip())
    assert parts[0] == "" and parts[-1] == "", f"not a table row: {line!r}"
    return [p.strip() for p in parts[1:-1]]


def markdown_tables(text: str) -> list[list[list[str]]]:
    """Every markdown table in ``text`` (outside fenced code), as rows of stripped cells.

    Each table is its header row then its body rows; the separator line is checked (one
    ``---`` per column) and left out, and every row must have as many cells as the header.
    """
    tables: list[list[list[str]]] = []
    block: list[str] = []
    fenced = False
    for line in [*text.splitlines(), ""]:
        if line.startswith("```"):
            fenced = not fenced
        if not fenced and line.startswith("|"):
            block.append(line)
            continue
        if block:
            assert len(block) >= 2 and _SEPARATOR.match(block[1]), f"no separator: {block[:2]}"
            rows = [_cells(row) for row in [block[0], *block[2:]]]
            width = len(rows[0])
            assert len(_cells(block[1])) == width, f"separator of another width: {block[:2]}"
            assert all(len(row) == width for row in rows), f"ragged table: {block}"
            tables.append(rows)
            block = []
    return tables


def markdown_rows(text: str) -> list[list[str]]:
    """The rows (headers included) of every markdown table in ``text``."""
    return [row for table in markdown_tables(text) for row in table]


def has_row(text: str, *cells: str) -> bool:
    """Whether a table row of ``text`` starts with ``cells`` (all of a row's cells or its first)."""
    return any(row[: len(cells)] == list(cells) for row in markdown_rows(text))
