"""Table 4 and the probe file of continual learning (reports/continual.py)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dualmp.reports.continual import (PROBE_COLUMNS, build_table4, macro_deltas, plot_continual, probe_frame,
                                     stage_names, table4, teacher_difference, write_table4)
from dualmp.reports.stats import N_BOOT, SEED


def _stage(tmp_path, name, success, quality):
    ids = [f"LS-probe-{i:04d}" for i in range(len(success))]
    df = pd.DataFrame({"instance_id": ids, "success": success, "quality": quality,
                       "runtime_ms": 1.0, "status": ["reached" if s else "stalled" for s in success]})
    p = tmp_path / f"probe_{name}.parquet"
    df.to_parquet(p)
    return p


def test_probe_frame_and_table4_by_hand(tmp_path):
    stages = stage_names(2)
    assert stages == ["Base", "B0", "B1"]
    files = {
        "Base": _stage(tmp_path, "Base", [True, False, False, False], [0.5, np.nan, np.nan, np.nan]),
        "B0": _stage(tmp_path, "B0", [True, True, False, False], [0.6, 0.4, np.nan, np.nan]),
        "B1": _stage(tmp_path, "B1", [True, True, True, False], [0.7, 0.5, 0.6, np.nan]),
    }
    probe = probe_frame(files, "LS", "cbf")
    assert list(probe.columns) == list(PROBE_COLUMNS) and len(probe) == 12
    assert len({tuple(g) for _, g in probe.groupby("stage")["instance_id"]}) == 1
    t4 = table4({("LS", "cbf"): probe}, stages)
    r = t4.iloc[0]
    assert (r["Base"], r["B0"], r["B1"]) == (25.0, 50.0, 75.0) and r["delta"] == 50.0
    assert r["delta_q"] == pytest.approx(0.6 - 0.5)
    assert r["Base_lo"] < 25.0 < r["Base_hi"] and r["n"] == 4
    paths = write_table4(t4, stages, tmp_path / "out")
    md = (tmp_path / "out/table4.md").read_text()
    assert "| LS | CBF | 25.0 | 50.0 | 75.0 | +50.0 [" in md
    assert {p.suffix for p in paths} == {".md", ".csv", ".tex"}
    # the Δ interval: an independent loop over the same paired resamples (stream [SEED, 0])
    last, base = np.array([1, 1, 1, 0]) * 100.0, np.array([1, 0, 0, 0]) * 100.0
    idx = np.random.default_rng([SEED, 0]).integers(0, 4, size=(N_BOOT, 4))
    boots = [last[i].mean() - base[i].mean() for i in idx]
    assert (r["delta_lo"], r["delta_hi"]) == pytest.approx(tuple(np.percentile(boots, [2.5, 97.5])))
    assert r["delta_lo"] <= 50.0 <= r["delta_hi"]


def test_teacher_difference_by_hand(tmp_path):
    stages = stage_names(1)
    rows = []
    # CBF-taught: 1/4 -> 3/4 (Δ +50); MPC-taught: 2/4 -> 2/4 (Δ 0), on the same 4 probe instances
    for teacher, base, last in (("cbf", [1, 0, 0, 0], [1, 1, 1, 0]), ("mpc", [1, 1, 0, 0], [1, 1, 0, 0])):
        for st, ok in (("Base", base), ("B0", last)):
            for i, o in enumerate(ok):
                rows.append({"stage": st, "instance_id": f"LS-probe-{i:04d}", "family": "LS", "teacher": teacher,
                             "success": bool(o), "quality": 0.5 if o else np.nan, "runtime_ms": 1.0,
                             "status": "reached"})
    df = pd.DataFrame(rows)
    probes = {("LS", t): df[df["teacher"] == t] for t in ("cbf", "mpc")}
    td = teacher_difference(probes, stages).set_index("family")
    assert td.loc["LS", "delta"] == pytest.approx(50.0) and td.loc["macro", "delta"] == pytest.approx(50.0)
    assert td.loc["LS", "delta_lo"] <= 50.0 <= td.loc["LS", "delta_hi"]
    m = macro_deltas(probes, stages).set_index("teacher")
    assert m.loc["cbf", "delta"] == pytest.approx(50.0) and m.loc["mpc", "delta"] == pytest.approx(0.0)
    assert m.loc["mpc", "delta_lo"] == m.loc["mpc", "delta_hi"] == 0.0  # no change on any instance
    paths = write_table4(table4(probes, stages), stages, tmp_path, macro_deltas(probes, stages),
                         teacher_difference(probes, stages))
    assert (tmp_path / "table4_teachers.csv") in paths
    assert "Does continual learning help the CBF-taught S1 more" in (tmp_path / "table4.md").read_text()


def test_build_table4_writes_the_table_and_the_figures(tmp_path):
    stages = stage_names(1)
    probes = {}
    for t in ("cbf", "mpc"):  # 1/3 solved at Base, 2/3 after block B0
        (tmp_path / t).mkdir()
        files = {"Base": _stage(tmp_path / t, "Base", [True, False, False], [0.5, np.nan, np.nan]),
                 "B0": _stage(tmp_path / t, "B0", [True, True, False], [0.5, 0.4, np.nan])}
        probes["LS", t] = probe_frame(files, "LS", t)
    paths = build_table4(probes, stages, tmp_path / "tables", tmp_path / "figures")
    names = {p.name for p in paths}
    assert {"table4.md", "table4.csv", "table4.tex", "table4_teachers.csv", "continual_success.png",
            "continual_quality.pdf"} <= names
    assert all(p.is_file() for p in paths)
    assert "| LS | CBF | 33.3 | 66.7 | +33.3 [" in (tmp_path / "tables/table4.md").read_text()


def test_stages_must_cover_the_same_instances(tmp_path):
    a = _stage(tmp_path, "Base", [True, False], [0.5, np.nan])
    b = _stage(tmp_path, "B0", [True], [0.5])
    with pytest.raises(ValueError, match="B0"):
        probe_frame({"Base": a, "B0": b}, "LS", "cbf")


def test_figures_are_a_grid_with_bands_and_paper_markers(tmp_path):
    from PIL import Image

    from dualmp.reports.cl_bands import with_q_intervals
    from dualmp.reports.stats import bootstrap_ci

    stages = stage_names(1)
    rng = np.random.default_rng(0)
    probes = {}
    for fam in ("LS", "DC", "SW", "MB"):
        for t in ("cbf", "mpc"):
            files = {}
            for st in stages:
                s = rng.random(12) < 0.6
                (tmp_path / fam / t).mkdir(parents=True, exist_ok=True)
                files[st] = _stage(tmp_path / fam / t, st, list(s), list(np.where(s, rng.random(12), np.nan)))
            probes[fam, t] = probe_frame(files, fam, t)
    t4 = with_q_intervals(table4(probes, stages), probes, stages)
    d = probes["DC", "mpc"]
    d = d[(d["stage"] == "B0") & d["success"]]
    r = t4[(t4["family"] == "DC") & (t4["teacher"] == "mpc")].iloc[0]
    assert (r["q_B0_lo"], r["q_B0_hi"]) == bootstrap_ci(d["quality"].to_numpy(float), "mean")
    assert r["q_B0_lo"] <= r["q_B0"] <= r["q_B0_hi"]
    paths = plot_continual(t4, stages, tmp_path / "fig")
    assert sorted(p.name for p in paths) == sorted(f"continual_{w}.{e}" for w in ("success", "quality")
                                                   for e in ("png", "pdf"))
    w, h = Image.open(tmp_path / "fig/continual_success.png").size
    assert w == 1050 and 600 < h < 800  # a 2 x 3 grid (two rows for four families), not a strip
