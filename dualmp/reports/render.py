"""Markdown, LaTeX and file writers shared by the report tables.

Why here: each table is written three ways (Markdown for reading, CSV for
numbers, LaTeX for the paper) and every writer must escape and lay out the
same way, so the formats live in one place.
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..io import write_csv, write_text


def tex_escape(s: str) -> str:
    """Plain text (labels, notes) made safe inside LaTeX."""
    return (s.replace("\\", "\\textbackslash{}").replace("&", "\\&").replace("%", "\\%")
            .replace("_", "\\_").replace("#", "\\#").replace("Δ", "$\\Delta$"))


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table of already formatted cells."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def tex_table(caption: str, header: list[str], blocks: list[tuple[str | None, list[list[str]]]]) -> str:
    """A booktabs tabular; blocks are (title or None, rows), rows already LaTeX."""
    ncol = len(header)
    lines = ["\\begin{table}[t]", "\\centering", "\\small", f"\\caption{{{tex_escape(caption)}}}",
             "\\resizebox{\\linewidth}{!}{", "\\begin{tabular}{l" + "c" * (ncol - 1) + "}", "\\toprule",
             " & ".join(f"\\textbf{{{tex_escape(h)}}}" for h in header) + " \\\\", "\\midrule"]
    for i, (title, rows) in enumerate(blocks):
        if i:
            lines.append("\\midrule")
        if title:
            lines.append(f"\\multicolumn{{{ncol}}}{{l}}{{\\emph{{{tex_escape(title)}}}}} \\\\")
        lines += [" & ".join(r) + " \\\\" for r in rows]
    lines += ["\\bottomrule", "\\end{tabular}", "}", "\\end{table}", ""]
    return "\n".join(lines)


def write_md_csv_tex(out_dir: Path, stem: str, md: str, csv: pd.DataFrame, tex: str) -> list[Path]:
    """``{stem}.md``, ``.csv`` and ``.tex`` in out_dir; returns their paths."""
    paths = [out_dir / f"{stem}.md", out_dir / f"{stem}.csv", out_dir / f"{stem}.tex"]
    write_text(paths[0], md)  # atomic writes: a killed job leaves no half table
    write_csv(csv, paths[1])
    write_text(paths[2], tex)
    return paths
