"""The pieces a report is made of (headings, text, tables, images, code) and their rendering as
one self-contained HTML page (images inlined) and as markdown (images linked relatively)."""

from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = [
    "Block",
    "Code",
    "Heading",
    "Image",
    "Table",
    "Text",
    "cell",
    "html_page",
    "key_values",
    "markdown_page",
]

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 72em; padding: 0 1em;
       color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 1.8em; } h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; }
thead th { background: #eee; }
tbody th { text-align: left; font-weight: normal; }
table.numeric td { text-align: right; font-variant-numeric: tabular-nums; }
.study { background: #fff6dc; font-style: italic; }
tr.average th, tr.average td { font-weight: bold; border-top: 2px solid #888; }
figure { margin: 1em 0; } img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
"""


@dataclass(frozen=True)
class Heading:
    level: int
    text: str


@dataclass(frozen=True)
class Text:
    text: str


@dataclass(frozen=True)
class Table:
    """A table whose index becomes the first column; ``study`` names the study's columns."""

    frame: pd.DataFrame
    study: tuple[str, ...] = ()
    average_last: bool = False
    numeric: bool = True


@dataclass(frozen=True)
class Image:
    path: Path
    caption: str


@dataclass(frozen=True)
class Code:
    text: str


Block = Heading | Text | Table | Image | Code


def cell(value: object, digits: int | None = None) -> str:
    """A settings value as text: lists joined, floats with ``digits`` decimals (else ``:g``)."""
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:g}" if digits is None else f"{value:.{digits}f}"
    if isinstance(value, list):
        return ", ".join(cell(v, digits) for v in value)
    return str(value)


def key_values(mapping: dict[str, Any], name: str) -> Table:
    frame = pd.DataFrame({"value": [cell(v) for v in mapping.values()]},
                         index=pd.Index(list(mapping), name=name))  # fmt: skip
    return Table(frame, numeric=False)


def _mdcell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_page(title: str, blocks: list[Block], out: Path) -> str:
    parts = [f"# {title}"]
    for block in blocks:
        if isinstance(block, Heading):
            parts.append(f"{'#' * block.level} {block.text}")
        elif isinstance(block, Text):
            parts.append(block.text)
        elif isinstance(block, Table):
            frame = block.frame
            lines = [
                "| " + " | ".join(_mdcell(c) for c in [frame.index.name, *frame.columns]) + " |",
                "|" + "---|" * (len(frame.columns) + 1),
            ]
            for i, (label, cells) in enumerate(frame.iterrows()):
                shown = _mdcell(label)
                if block.average_last and i == len(frame) - 1:
                    shown = f"**{shown}**"
                lines.append("| " + " | ".join([shown, *map(_mdcell, cells)]) + " |")
            parts.append("\n".join(lines))
        elif isinstance(block, Image):
            parts.append(f"![{block.caption}]({Path(os.path.relpath(block.path, out)).as_posix()})")
        else:
            parts.append(f"```\n{block.text}\n```")
    return "\n\n".join(parts) + "\n"


def _class(name: str, on: bool) -> str:
    return f' class="{name}"' if on else ""


def _html_table(block: Table) -> str:
    frame, esc = block.frame, html.escape
    study_at = [c in block.study for c in frame.columns]
    head = "".join(f"<th{_class('study', s)}>{esc(str(c))}</th>"
                   for c, s in zip(frame.columns, study_at, strict=True))  # fmt: skip
    rows = []
    for n, (label, cells) in enumerate(frame.iterrows()):
        tds = "".join(f"<td{_class('study', s)}>{esc(str(v))}</td>"
                      for v, s in zip(cells, study_at, strict=True))  # fmt: skip
        average = block.average_last and n == len(frame) - 1
        rows.append(f"<tr{_class('average', average)}>"
                    f'<th scope="row">{esc(str(label))}</th>{tds}</tr>')  # fmt: skip
    return (f"<table{_class('numeric', block.numeric)}><thead><tr>"
            f"<th>{esc(str(frame.index.name))}</th>{head}</tr></thead>"
            f"<tbody>{''.join(rows)}</tbody></table>")  # fmt: skip


def html_page(title: str, blocks: list[Block]) -> str:
    esc = html.escape
    body = [f"<h1>{esc(title)}</h1>"]
    for block in blocks:
        if isinstance(block, Heading):
            body.append(f"<h{block.level}>{esc(block.text)}</h{block.level}>")
        elif isinstance(block, Text):
            body.append(f"<p>{esc(block.text)}</p>")
        elif isinstance(block, Table):
            body.append(_html_table(block))
        elif isinstance(block, Image):
            data = base64.b64encode(block.path.read_bytes()).decode("ascii")
            body.append(f'<figure><img src="data:image/png;base64,{data}" '
                        f'alt="{esc(block.caption)}"><figcaption>{esc(block.caption)} '
                        f"({esc(block.path.name)})</figcaption></figure>")  # fmt: skip
        else:
            body.append(f"<pre>{esc(block.text)}</pre>")
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{esc(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )
