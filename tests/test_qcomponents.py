"""The Q-component table (reports/qcomponents.py) against hand computation."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dualmp.reports.qcomponents import build_qcomponents

from report_helpers import two_by_two, write_results


@pytest.fixture()
def table(tmp_path):
    write_results(tmp_path / "r", two_by_two())
    paths = build_qcomponents(tmp_path / "r", tmp_path / "t", ["A", "B"], ["CBF", "MPC"])
    return tmp_path / "t", paths


def test_means_over_successes_and_macro_rows(table):
    out, paths = table
    assert sorted(p.name for p in paths) == ["qcomponents.csv", "qcomponents.md", "qcomponents.tex"]
    df = pd.read_csv(out / "qcomponents.csv").set_index(["planner", "family"])
    assert list(df.index) == [("CBF", "A"), ("CBF", "B"), ("CBF", "Macro"), ("MPC", "A"), ("MPC", "B"),
                              ("MPC", "Macro")]
    a = df.loc[("CBF", "A")]
    assert a["n"] == 10 and a["n_success"] == 8
    assert a["eta_smooth"] == pytest.approx(np.mean([0.1 * (i + 1) for i in range(8)]))  # the 2 failures ignored
    q = (0.9 * np.array([0.1 * (i + 1) for i in range(8)]) * 0.5) ** (1 / 3)
    assert a["quality"] == pytest.approx(q.mean())
    assert a["eta_smooth_lo"] < a["eta_smooth"] < a["eta_smooth_hi"]
    b = df.loc[("CBF", "B")]
    assert b["eta_clear"] == b["eta_clear_lo"] == b["eta_clear_hi"] == 1.0  # no spread, no interval
    m = df.loc[("MPC", "Macro")]
    assert m["eta_path"] == pytest.approx((0.95 + 1.0) / 2) and m["n"] == 20 and m["n_success"] == 19
    assert m["eta_clear_lo"] <= m["eta_clear"] <= m["eta_clear_hi"]


def test_markdown_and_latex_are_well_formed(table):
    out, _ = table
    md = (out / "qcomponents.md").read_text()
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    assert len(lines) == 2 + 6 and len({ln.count("|") for ln in lines}) == 1
    assert "| CBF | A | 8/10 | 0.900 [0.900, 0.900] |" in md
    tex = (out / "qcomponents.tex").read_text()
    rows = [ln for ln in tex.splitlines() if ln.endswith("\\\\")]
    assert len({ln.count("&") for ln in rows}) == 1 and tex.count("{") == tex.count("}")


def test_a_missing_result_file_is_named(tmp_path):
    f = two_by_two()
    del f["B", "MPC"]
    write_results(tmp_path, f)
    with pytest.raises(FileNotFoundError, match="MPC"):
        build_qcomponents(tmp_path, tmp_path / "t", ["A", "B"], ["CBF", "MPC"])
