"""A table's Markdown file as a small standalone HTML page, for the Snakemake report.

Why: the Snakemake HTML report shows images, PDFs and HTML inline but offers
other files (Markdown, CSV) only as downloads; an HTML rendering of each
table's ``.md`` puts every table, with its notes, on screen.  The converter
knows only what our table writers emit: ``#`` headings, pipe tables,
paragraphs, ``*`` lists, ``**bold**`` and ```code```.
"""
from __future__ import annotations

import html
import re
from pathlib import Path

from ..io import write_text

STYLE = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; font-size: 13px; margin: 1em; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1em; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; white-space: nowrap; }
th { background: #f0f0f0; }
td:first-child, th:first-child { text-align: left; }
h1 { font-size: 1.3em; } h2 { font-size: 1.15em; } h3 { font-size: 1.05em; }
p, li { max-width: 60em; line-height: 1.4; }
code { background: #f4f4f4; padding: 0 2px; }
"""


def _inline(s: str) -> str:
    s = html.escape(s, quote=False)
    s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
    s = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", s)
    s = re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r'<a href="\2">\1</a>', s)
    return s


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def md_to_html(md: str, title: str = "") -> str:
    """The HTML page of one Markdown table file."""
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    para: list[str] = []

    def flush() -> None:
        if para:
            out.append("<p>" + _inline(" ".join(para)) + "</p>")
            para.clear()

    while i < len(lines):
        line = lines[i].rstrip()
        if not line.strip():
            flush()
            i += 1
            continue
        m = re.match(r"^(#{1,6})\s+(.*)$", line)
        if m:
            flush()
            n = len(m.group(1))
            out.append(f"<h{n}>{_inline(m.group(2))}</h{n}>")
            i += 1
            continue
        if line.lstrip().startswith("|"):
            flush()
            block = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                block.append(lines[i])
                i += 1
            rows = [_cells(b) for b in block if not re.fullmatch(r"\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?", b.strip())]
            if rows:
                out.append("<table>")
                out.append("<tr>" + "".join(f"<th>{_inline(c)}</th>" for c in rows[0]) + "</tr>")
                out += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rows[1:]]
                out.append("</table>")
            continue
        if re.match(r"^\s*[*-]\s+", line):
            flush()
            out.append("<ul>")
            while i < len(lines) and re.match(r"^\s*[*-]\s+", lines[i]):
                item = [re.sub(r"^\s*[*-]\s+", "", lines[i])]
                i += 1
                while i < len(lines) and lines[i].startswith("  ") and lines[i].strip():
                    item.append(lines[i].strip())
                    i += 1
                out.append("<li>" + _inline(" ".join(item)) + "</li>")
            out.append("</ul>")
            continue
        para.append(line.strip())
        i += 1
    flush()
    head = f"<title>{html.escape(title)}</title>" if title else ""
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">{head}<style>{STYLE}</style></head>\n<body>\n"
            + "\n".join(out) + "\n</body></html>\n")


def md_file_to_html(md_path: str | Path, out: str | Path) -> Path:
    md_path = Path(md_path)
    if not md_path.is_file():
        raise FileNotFoundError(f"table file {md_path} does not exist")
    write_text(Path(out), md_to_html(md_path.read_text(), md_path.stem))
    return Path(out)
