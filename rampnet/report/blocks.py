"""The pieces a report is made of (headings, text, tables, images, code) and their rendering as
one self-contained HTML page (images inlined) and as markdown (images linked relatively)."""

from __future__ import annotations

import base64
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jinja2
import pandas as pd
from markupsafe import Markup

from rampnet.results.tables import markdown_table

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


def markdown_page(title: str, blocks: list[Block], out: Path) -> str:
    parts = [f"# {title}"]
    for block in blocks:
        if isinstance(block, Heading):
            parts.append(f"{'#' * block.level} {block.text}")
        elif isinstance(block, Text):
            parts.append(block.text)
        elif isinstance(block, Table):
            frame, last = block.frame, len(block.frame) - 1
            rows = [[f"**{label}**" if block.average_last and i == last else label, *cells]
                    for i, (label, cells) in enumerate(frame.iterrows())]  # fmt: skip
            parts.append(markdown_table(rows, [frame.index.name, *frame.columns]))
        elif isinstance(block, Image):
            parts.append(f"![{block.caption}]({Path(os.path.relpath(block.path, out)).as_posix()})")
        else:
            parts.append(f"```\n{block.text}\n```")
    return "\n\n".join(parts) + "\n"


_PAGE = jinja2.Environment(autoescape=True, trim_blocks=True, lstrip_blocks=True).from_string(
    """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{{ title }}</title>
<style>{{ css }}</style>
</head>
<body>
<h1>{{ title }}</h1>
{% for kind, b in blocks %}
{% if kind == "heading" %}
<h{{ b.level }}>{{ b.text }}</h{{ b.level }}>
{% elif kind == "text" %}
<p>{{ b.text }}</p>
{% elif kind == "table" %}
<table{% if b.numeric %} class="numeric"{% endif %}><thead><tr><th>{{ b.index_name }}</th>
{%- for c, study in b.columns %}<th{% if study %} class="study"{% endif %}>{{ c }}</th>{% endfor -%}
</tr></thead><tbody>
{%- for label, cells, average in b.rows %}<tr{% if average %} class="average"{% endif %}>
<th scope="row">{{ label }}</th>
{%- for v, study in cells %}<td{% if study %} class="study"{% endif %}>{{ v }}</td>{% endfor -%}
</tr>{% endfor -%}
</tbody></table>
{% elif kind == "image" %}
<figure><img src="data:image/png;base64,{{ b.data }}" alt="{{ b.caption }}"><figcaption>
{{- b.caption }} ({{ b.name }})</figcaption></figure>
{% else %}
<pre>{{ b.text }}</pre>
{% endif %}
{% endfor %}
</body>
</html>
"""
)


def _table_context(block: Table) -> dict[str, Any]:
    frame = block.frame
    study_at = [c in block.study for c in frame.columns]
    rows = [
        (label, list(zip(map(str, cells), study_at, strict=True)),
         block.average_last and n == len(frame) - 1)
        for n, (label, cells) in enumerate(frame.iterrows())
    ]  # fmt: skip
    return {"numeric": block.numeric, "index_name": frame.index.name,
            "columns": list(zip(frame.columns, study_at, strict=True)), "rows": rows}  # fmt: skip


def _block_context(block: Block) -> tuple[str, Any]:
    if isinstance(block, Heading):
        return "heading", block
    if isinstance(block, Text):
        return "text", block
    if isinstance(block, Table):
        return "table", _table_context(block)
    if isinstance(block, Image):
        data = base64.b64encode(block.path.read_bytes()).decode("ascii")
        return "image", {"data": data, "caption": block.caption, "name": block.path.name}
    return "code", block


def html_page(title: str, blocks: list[Block]) -> str:
    """One self-contained HTML page (Jinja2, every value escaped; images inlined)."""
    return _PAGE.render(title=title, css=Markup(_CSS),
                        blocks=[_block_context(b) for b in blocks])  # fmt: skip
