"""The report as a document: a list of blocks (headings, paragraphs, tables, figures,
preformatted text, collapsible sections), laid out once and rendered twice, to one self-contained
HTML file (inline CSS; figures are PNG files beside it, referenced by relative name, so the folder
opens offline; a table cell may link a figure) and to Markdown; and how metric values are printed
(lengths in mm, angles in deg)."""

from __future__ import annotations

import html
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .registry import METRICS

@dataclass(frozen=True)
class Cell:
    text: str
    css: str = ""
    figure: str = ""  # a figure's PNG name: the cell links to it (HTML: its place in the page)


@dataclass(frozen=True)
class Block:
    kind: str  # h1 h2 h3 p table img pre details
    text: str = ""
    headers: tuple[str, ...] = ()
    rows: tuple[tuple[Cell, ...], ...] = ()
    children: tuple[Block, ...] = ()


def h(level: int, text: str) -> Block:
    return Block(f"h{level}", text)


def p(text: str) -> Block:
    return Block("p", text)


def table(headers: Iterable[str], rows: Iterable[Iterable[Any]]) -> Block:
    cells = tuple(tuple(c if isinstance(c, Cell) else Cell(str(c)) for c in row) for row in rows)
    return Block("table", headers=tuple(headers), rows=cells)


def img(path: Path, caption: str) -> Block:
    """A figure; its HTML id is ``anchor(path.name)``, what a ``Cell(figure=...)`` links to."""
    return Block("img", text=caption, headers=(path.name,))


def anchor(name: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in name.lower())


def pre(text: str) -> Block:
    return Block("pre", text)


def details(summary: str, children: Iterable[Block]) -> Block:
    return Block("details", summary, children=tuple(children))


CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1400px; padding: 0 1em;
       color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; vertical-align: top; text-align: left;
         white-space: pre-line; }
th { background: #f0f0f0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.reproduced { background: #d9f2d9; } td.partly { background: #fff3c4; }
td.not-reproduced { background: #f8d0d0; } td.not-tested { background: #e8e8e8; }
td.bad { color: #a00; }
img { max-width: 100%; border: 1px solid #ddd; }
figure { margin: 1em 0 2em; } figcaption { font-size: 0.9em; color: #555; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
details { margin: 0.4em 0; } summary { cursor: pointer; }
"""


def render_html(title: str, blocks: list[Block]) -> str:
    out = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
           f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>"]
    out += [_html(block) for block in blocks]
    out.append("</body></html>\n")
    return "\n".join(out)


def _html(block: Block) -> str:
    e = html.escape
    if block.kind in ("h1", "h2", "h3"):
        return f"<{block.kind} id=\"{anchor(block.text)}\">{e(block.text)}</{block.kind}>"
    if block.kind == "p":
        return f"<p>{e(block.text)}</p>"
    if block.kind == "pre":
        return f"<pre>{e(block.text)}</pre>"
    if block.kind == "img":
        return (f"<figure id=\"{anchor(block.headers[0])}\"><img src=\"{e(block.headers[0])}\" "
                f"alt=\"{e(block.text)}\" loading=\"lazy\">"
                f"<figcaption>{e(block.text)}</figcaption></figure>")
    if block.kind == "table":
        head = "".join(f"<th>{e(x)}</th>" for x in block.headers)
        body = "".join("<tr>" + "".join(_html_cell(c) for c in row) + "</tr>" for row in block.rows)
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    if block.kind == "details":
        inner = "\n".join(_html(b) for b in block.children)
        return f"<details><summary>{e(block.text)}</summary>{inner}</details>"
    raise ValueError(f"unknown block {block.kind!r}")


def _html_cell(cell: Cell) -> str:
    text = html.escape(cell.text)
    if cell.figure:
        text = f"<a href=\"#{anchor(cell.figure)}\">{text}</a>"
    return f"<td class=\"{cell.css}\">{text}</td>" if cell.css else f"<td>{text}</td>"


def render_markdown(blocks: list[Block]) -> str:
    return "\n\n".join(_md(block) for block in blocks) + "\n"


def _md_cell(text: str, figure: str = "") -> str:
    text = text.replace("|", "\\|").replace("\n", "<br>")
    return f"[{text}]({figure})" if figure else text


def _md(block: Block) -> str:
    if block.kind in ("h1", "h2", "h3"):
        return "#" * int(block.kind[1]) + " " + block.text
    if block.kind == "p":
        return block.text
    if block.kind == "pre":
        return "```\n" + block.text.rstrip("\n") + "\n```"
    if block.kind == "img":
        return f"![{block.text}]({block.headers[0]})\n\n*{block.text}*"
    if block.kind == "table":
        lines = ["| " + " | ".join(_md_cell(x) for x in block.headers) + " |",
                 "|" + "---|" * len(block.headers)]
        lines += ["| " + " | ".join(_md_cell(c.text, c.figure) for c in row) + " |" for row in block.rows]
        return "\n".join(lines)
    if block.kind == "details":
        return f"**{block.text}**\n\n" + "\n\n".join(_md(b) for b in block.children)
    raise ValueError(f"unknown block {block.kind!r}")


# --- formatting values ---------------------------------------------------------------------------

def _is_length(name: str) -> bool:
    """A column in m (a stiffness or damping "per m" is not)."""
    return name.endswith("_m") and not name.endswith("_per_m")


def display_unit(name: str) -> str:
    """The unit a table prints a metric in (lengths in mm)."""
    if _is_length(name):
        return "mm"
    unit = METRICS[name].unit if name in METRICS else ""
    return unit


def fmt(name: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, float):
        if _is_length(name):
            return f"{value * 1e3:.3g}"
        if name.endswith("_s"):
            return f"{value:.3f}"
        return f"{value:.3g}"
    return str(value)


def num_cell(name: str, value: Any) -> Cell:
    css = "num"
    if name == "success" and value is False:
        css = "num bad"
    return Cell(fmt(name, value), css)
