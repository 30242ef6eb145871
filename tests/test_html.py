"""Markdown table files as HTML pages for the Snakemake report (reports/html.py)."""
from __future__ import annotations

from html.parser import HTMLParser

import pytest

from dualmp.reports.html import md_file_to_html, md_to_html


class Cells(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self.tags: list[str] = []
        self._cell = None

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "tr":
            self.rows.append([])
        if tag in ("td", "th"):
            self._cell = ""

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.rows[-1].append(self._cell)
            self._cell = None


MD = """# Table 2: results

| Method | Succ. (%) | Q |
|---|---|---|
| NN | 82.2 [79.0, 85.0] | 0.316 |
| DMP-MPC | 95.5 [93, 97] | — |

Instances per family: LS 100. **Bold** and `code` & <escaped>.

* one item
  continued
* two
"""


def test_tables_headings_lists_and_escaping():
    page = md_to_html(MD, "table2")
    p = Cells()
    p.feed(page)
    assert p.rows == [["Method", "Succ. (%)", "Q"], ["NN", "82.2 [79.0, 85.0]", "0.316"],
                      ["DMP-MPC", "95.5 [93, 97]", "—"]]
    assert "<h1>Table 2: results</h1>" in page and "<b>Bold</b>" in page and "<code>code</code>" in page
    assert "&amp; &lt;escaped&gt;" in page and "<li>one item continued</li>" in page
    assert page.startswith("<!DOCTYPE html>") and '<meta charset="utf-8">' in page


def test_file_round_trip_and_missing_file(tmp_path):
    md = tmp_path / "t.md"
    md.write_text(MD)
    out = md_file_to_html(md, tmp_path / "html" / "t.html")
    assert out.read_text() == md_to_html(MD, "t")
    with pytest.raises(FileNotFoundError, match="nothere.md"):
        md_file_to_html(tmp_path / "nothere.md", tmp_path / "x.html")
