"""The numbers docs/results.md quotes are the committed tables' (dualmp.reports.findings, docspans).

Two links are checked: every marked span of the doc against the findings file it
names, and every committed findings file against the table CSVs beside it
(rebuilt here), so a rebuilt table that the findings or the doc were not
regenerated for fails.  The positive controls change a table or a quoted number
and see the check fail.
"""
from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from dualmp.cli import main
from dualmp.reports import docspans, findings

DOC = "docs/results.md"
# the committed tables directories with a findings file: the medium run's and the paper-scale run's
TABLES = ("reports/tables", "reports/results/paper/tables")
# headline findings the doc must quote (Q1's runtime ratios and the success rates of Table 2)
HEADLINE = {("paper", "DMP-MPC/MPC.ratio"), ("paper", "DMP-CBF/CBF.ratio"), ("paper", "DMP-MPC/MPC.success_diff"),
            ("paper", "DMP-MPC.success_pct"), ("paper", "MPC.success_pct"), ("medium", "DMP-MPC/MPC.ratio"),
            ("medium", "DMP-CBF/CBF.ratio")}


def test_the_doc_quotes_the_committed_findings(root):
    text = (root / DOC).read_text()
    assert docspans.disagreements(text, root) == []
    quoted = {(m["source"], m["key"]) for m in docspans.spans(text)}
    assert HEADLINE <= quoted, HEADLINE - quoted


@pytest.mark.parametrize("tables", TABLES)
def test_the_committed_findings_are_what_their_tables_give(root, tables):
    assert findings.disagreements(root / tables / findings.FINDINGS_FILE) == []


def test_every_committed_findings_file_is_checked(root):
    committed = {str(p.parent.relative_to(root)) for p in (root / "reports").rglob(findings.FINDINGS_FILE)}
    assert committed == set(TABLES)


def _copy_tables(root, dest):
    dest.mkdir()
    for name in ("table1.csv", "table2.csv", "table3.csv", "table2_versus_s2.csv", findings.FINDINGS_FILE):
        shutil.copy(root / "reports/tables" / name, dest / name)
    return dest


def test_a_changed_table_fails_the_check_and_regenerating_mends_it(root, tmp_path):
    """Positive control: DMP-MPC's macro runtime ratio changed in the table -> the findings
    file disagrees (naming that key and no other); regenerated, it agrees again and the
    doc's span that quotes it disagrees until the doc is rewritten."""
    tables = _copy_tables(root, tmp_path / "tables")
    vs = pd.read_csv(tables / "table2_versus_s2.csv")
    row = (vs["planner"] == "DMP-MPC") & (vs["family"] == "macro")
    vs.loc[row, "ratio"] = 0.612
    vs.to_csv(tables / "table2_versus_s2.csv", index=False)
    bad = findings.disagreements(tables / findings.FINDINGS_FILE)
    assert len(bad) == 1 and "DMP-MPC/MPC.ratio is" in bad[0], bad
    findings.write_findings(tables)
    assert findings.disagreements(tables / findings.FINDINGS_FILE) == []
    doc = ("<!-- findings-source medium = tables/findings.json -->\n"
           "DMP-MPC / MPC <!-- findings:medium#DMP-MPC/MPC.ratio:value -->0.495<!-- /findings -->, "
           "n = <!-- findings:medium#DMP-MPC/MPC.ratio:n -->600<!-- /findings -->.\n")
    bad = docspans.disagreements(doc, tmp_path)
    assert len(bad) == 1 and "'0.495'" in bad[0] and "'0.612'" in bad[0], bad
    new = docspans.rewrite(doc, tmp_path)
    assert "-->0.612<!--" in new and docspans.disagreements(new, tmp_path) == []


def test_a_changed_number_in_the_doc_fails_the_check(root):
    text = (root / DOC).read_text()
    span = next(m for m in docspans.spans(text) if m["key"] == "DMP-CBF/CBF.ratio" and m["source"] == "paper")
    edited = text[:span.start("text")] + "1.299 [1.271, 1.351]" + text[span.end("text"):]
    bad = docspans.disagreements(edited, root)
    assert len(bad) == 1 and "DMP-CBF/CBF.ratio" in bad[0] and "1.309 [1.271, 1.351]" in bad[0]
    assert docspans.rewrite(edited, root) == text


@pytest.mark.parametrize("doc, says", [
    ("<!-- findings:medium#NN.success_pct -->1<!-- /findings -->", "unknown findings source 'medium'"),
    ("<!-- findings-source m = tables/findings.json -->\n<!-- findings:m#NO.such -->1<!-- /findings -->",
     "has no finding 'NO.such'"),
    ("<!-- findings-source m = tables/findings.json -->\n<!-- findings:m#NN.success_pct:pct -->1<!-- /findings -->",
     "unknown findings format 'pct'"),
    ("<!-- findings-source m = tables/findings.json -->\n<!-- findings:m#NN.success_pct -->80.0", "unpaired"),
    ("<!-- findings-source m = nowhere/findings.json -->\n<!-- findings:m#NN.success_pct -->1<!-- /findings -->",
     "no findings file"),
])
def test_a_broken_span_is_named(root, tmp_path, doc, says):
    _copy_tables(root, tmp_path / "tables")
    bad = docspans.disagreements(doc, tmp_path)
    assert len(bad) == 1 and says in bad[0] and bad[0].startswith("line "), bad


def test_render_formats():
    e = {"value": 0.7099, "lo": 0.6781, "hi": 0.7429, "n": 3000, "decimals": 3, "signed": False, "paper": 0.87228}
    assert [findings.render(e, f) for f in ("ci", "value", "value2", "paper", "n", "ci1")] == [
        "0.710 [0.678, 0.743]", "0.710", "0.71", "0.872", "3,000", "0.7 [0.7, 0.7]"]
    d = {"value": 0.7, "lo": 0.43, "hi": 1.0, "n": None, "decimals": 1, "signed": True, "paper": 0.3}
    assert [findings.render(d, f) for f in ("ci", "paper", "n")] == ["+0.7 [0.4, 1.0]", "+0.3", "—"]
    assert findings.render(d | {"value": -0.2}) == "-0.2 [0.4, 1.0]"
    assert findings.render(d | {"value": None}) == "—"


def test_findings_of_the_paper_scale_tables(root):
    """The derivation reads the right rows: DMP-MPC against MPC at paper scale, with the
    paper's ratio of mean runtimes (4979 / 5708 ms) and success difference (85.1 − 84.8)."""
    f = findings.derive_findings(root / "reports/results/paper/tables")
    vs = pd.read_csv(root / "reports/results/paper/tables/table2_versus_s2.csv")
    row = vs[(vs["planner"] == "DMP-MPC") & (vs["family"] == "macro")].iloc[0]
    r = f["DMP-MPC/MPC.ratio"]
    assert (r["value"], r["lo"], r["hi"], r["n"]) == (row["ratio"], row["ratio_lo"], row["ratio_hi"], row["n"])
    assert r["paper"] == pytest.approx(4979 / 5708) and f["DMP-MPC/MPC.success_diff"]["paper"] == pytest.approx(0.3)
    assert f["DMP-MPC-paper/MPC.ratio"]["paper"] == pytest.approx(4979 / 5708)  # the same paper row
    assert f["DMP-MPC/MPC.cpu_ratio"]["paper"] is None  # the paper has no CPU times
    assert f["MPC.LS.success_pct"]["n"] == 500 and f["MPC.LS.success_pct"]["paper"] == 98.2
    assert f["DMP-Portfolio.success_pct"]["paper"] is None  # no paper row


def test_cli_writes_checks_and_rewrites(root, tmp_path, capsys):
    tables = _copy_tables(root, tmp_path / "tables")
    (tables / findings.FINDINGS_FILE).unlink()
    assert main(["findings", "--tables", str(tables)]) == 0
    assert json.loads((tables / findings.FINDINGS_FILE).read_text()) == findings.derive_findings(tables)
    assert main(["findings", "--tables", str(tables), "--check"]) == 0
    doc = tmp_path / "doc.md"
    doc.write_text("<!-- findings-source m = tables/findings.json -->\n"
                   "<!-- findings:m#DMP-MPC.success_pct -->?<!-- /findings -->\n")
    assert main(["findings", "--docs", str(doc), "--root", str(tmp_path), "--check"]) == 2
    assert "DMP-MPC.success_pct reads '?'" in capsys.readouterr().err
    assert main(["findings", "--docs", str(doc), "--root", str(tmp_path)]) == 0
    f = findings.derive_findings(tables)["DMP-MPC.success_pct"]  # the committed table's number, with its CI
    assert f"-->{f['value']:.1f} [{f['lo']:.1f}, {f['hi']:.1f}]<!--" in doc.read_text()
    assert main(["findings", "--docs", str(doc), "--root", str(tmp_path), "--check"]) == 0
    assert main(["findings"]) == 2
    assert "nothing to do" in capsys.readouterr().err
