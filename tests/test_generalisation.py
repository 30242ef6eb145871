"""The generalisation matrix: the generalist's pooled training set, the
MC's out-of-distribution guard, and the matrix table."""
from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest

from dualmp.families import FAMILIES, generate_instance
from dualmp.learning import ood
from dualmp.planners.dual import DualPlanner
from dualmp.scenario import write_instances

from conftest import mc_settings
from s1_helpers import pursuit_demos
from test_dual import AROUND, HALFWAY, Scripted, scenario


def _as_family(demos: pd.DataFrame, scs: dict, fam: str):
    """The helper's demonstrations relabelled as one family's (ids made unique per family)."""
    d = demos.copy()
    d["instance_id"] = fam + "-" + d["instance_id"]
    d["family"] = fam
    out = {}
    for sid, sc in scs.items():
        sc = copy.copy(sc)
        sc._cache = {}
        sc.instance_id, sc.family = f"{fam}-{sid}", fam
        out[sc.instance_id] = sc
    return d, out


def test_the_generalist_trains_on_rows_from_every_family(tmp_path, root):
    """`dualmp train` with one demonstration file per family pools them: the checkpoint's
    training set has rows of every family, and its OOD profile covers every family."""
    import yaml

    from dualmp.cli import main
    from dualmp.learning.train import load_checkpoint

    demos, scs = pursuit_demos(4)
    demo_files, inst_files = [], []
    for fam in FAMILIES:
        d, s = _as_family(demos, scs, fam)
        demo_files.append(tmp_path / f"{fam}_demos.parquet")
        inst_files.append(tmp_path / f"{fam}_train.parquet")
        d.to_parquet(demo_files[-1])
        write_instances(list(s.values()), inst_files[-1])
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump({"s1": {"train": {"epochs": 1, "val_fraction": 0.0}}}))
    out = tmp_path / "ALL.pt"
    rc = main(["train", "--demos", *map(str, demo_files), "--instances", *map(str, inst_files),
               "--config", str(root / "config/config.yaml"), str(cfg), "--out", str(out)])
    assert rc == 0
    ck = load_checkpoint(out)
    by_family = ck["info"]["train_rows_by_family"]
    assert set(by_family) == set(FAMILIES) and all(v > 0 for v in by_family.values())
    assert sum(by_family.values()) == len(demos) * len(FAMILIES) == ck["info"]["train_rows"]
    assert ck["ood"]["families"] == sorted(FAMILIES) and ck["ood"]["instances"] == len(scs) * len(FAMILIES)


def _instances(cfg: dict, fam: str, n: int, split: str = "train") -> list:
    return [generate_instance(fam, split, cfg["splits"][split]["seed"], i, cfg) for i in range(n)]


def test_ood_score_separates_families_and_is_per_instance(test_cfg):
    """An instance of the training family scores low, another family's high; the score
    depends on the instance alone (not on what was scored before)."""
    ls = _instances(test_cfg, "LS", 30)
    prof = ood.fit_profile(ls)
    own = [ood.score(prof, s) for s in _instances(test_cfg, "LS", 10, "probe")]
    other = [ood.score(prof, s) for s in _instances(test_cfg, "BT", 10, "probe")]
    assert max(own) < min(other)
    again = [ood.score(prof, s) for s in reversed(_instances(test_cfg, "LS", 10, "probe"))]
    assert again[::-1] == own
    with pytest.raises(ValueError, match="other format"):
        ood.score({**prof, "features": prof["features"][:-1]}, ls[0])


class ProfiledS1(Scripted):
    """A scripted S1 with an OOD score (as NeuralPlanner.ood_score)."""

    def __init__(self, *args, score: float = 0.0, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.score, self.ood_profile = score, {}

    def ood_score(self, sc) -> float:
        return self.score


@pytest.mark.parametrize("score, skipped", [(3.0, False), (9.0, True)])
def test_the_guard_skips_s1_only_above_its_threshold(score, skipped):
    sc = scenario()
    s1 = ProfiledS1("NN", HALFWAY, "stalled", source="S1", confidence=0.4, score=score)
    s2 = Scripted("MPC", AROUND, "reached")
    dp = DualPlanner(s1, s2, mc_settings(ood_threshold=6.0), mode="mc")
    ro, out = dp.plan_with_outcome(sc)
    assert ro.outcome.solved_by == "S2" and out.escalated
    assert (len(s1.calls) == 0) == skipped and len(s2.calls) == 1
    assert ("S1 skipped: OOD score" in out.note) == skipped
    if skipped:  # S2 solved from the start, as S2 alone: no warm start, the whole budget
        assert out.s1_status == "skipped" and s2.calls[0]["warm_start"] is None


def test_the_guard_off_is_the_mc_call_for_call():
    """ood_threshold 0 (the default) never asks for a score: the same calls and outcome."""
    sc = scenario()
    outs = []
    for kw in ({}, {"ood_threshold": 0.0}):
        s1 = ProfiledS1("NN", HALFWAY, "stalled", source="S1", confidence=0.4, score=1e9)
        s2 = Scripted("MPC", AROUND, "reached")
        _, out = DualPlanner(s1, s2, mc_settings(**kw), mode="mc").plan_with_outcome(sc)
        outs.append((len(s1.calls), len(s2.calls), out.solved_by, out.note))
    assert outs[0] == outs[1] and outs[0][0] == 1


def test_guard_off_keeps_every_configuration_hash(paper_cfg):
    """The guard's field is left out of the resolved settings while off, so no existing
    configuration is re-hashed (and rerun); switched on, it is in them."""
    from dualmp.configurations import registry

    reg = registry(paper_cfg)
    assert all("ood_threshold" not in c.mc.settings for c in reg.values() if c.mc is not None)
    on = reg["DMP-MPC"].with_mc(ood_threshold=6.0)
    assert on.mc.settings["ood_threshold"] == 6.0 and on.settings_hash != reg["DMP-MPC"].settings_hash


def test_table_labels_follow_the_matrix_section(paper_cfg):
    """The table names the arms by their registry labels; the reference is the dual arm's S2 alone."""
    from dualmp.cross_family import table_labels

    assert table_labels(paper_cfg) == {"nn": "NN", "dual": "DMP-MPC", "dual_name": "DMP-MPC", "ref": "MPC"}
    cfg = {**paper_cfg, "generalisation": {**paper_cfg["generalisation"], "dual": "DMP-MPC-xt"}}
    assert table_labels(cfg) == {"nn": "NN", "dual": "DMP-MPC (CBF-taught S1)", "dual_name": "DMP-MPC-xt",
                                 "ref": "MPC"}


def _rows(ratio_dmp: float, n: int = 6) -> pd.DataFrame:
    """Matrix rows of one (teacher, source, family): S2 at 100 ms, DMP at ratio x that."""
    rows = []
    for arm, ms in (("NN", 10.0), ("DMP", 100.0 * ratio_dmp), ("DMP-guard", 100.0), ("S2", 100.0)):
        for i in range(n):
            rows.append({"instance_id": f"LS-eval-{i:04d}", "family": "LS", "teacher": "mpc", "train_family": "BT",
                         "arm": arm, "success": i > 0 or arm != "NN", "runtime_ms": ms + i,
                         "error": "S1 skipped: OOD score 9 > ood_threshold 6" if arm == "DMP-guard" else ""})
    return pd.DataFrame(rows)


def test_matrix_cells_and_paired_ratio(tmp_path):
    from dualmp.reports.generalisation import build, matrix

    m = matrix(_rows(2.0)).iloc[0]
    assert m["n"] == 6 and m["nn_success_pct"] == pytest.approx(100 * 5 / 6)
    assert m["dmp_ratio"] == pytest.approx((200 + 2.5) / (100 + 2.5))
    assert m["dmp_ratio_lo"] <= m["dmp_ratio"] <= m["dmp_ratio_hi"]
    assert m["guard_ratio"] == pytest.approx(1.0) and m["ood_skip_pct"] == 100.0
    labels = {"nn": "NN", "dual": "DMP-MPC", "dual_name": "DMP-MPC", "ref": "MPC"}
    paths = build(_rows(2.0), labels, 6, tmp_path, tmp_path / "fig")
    assert all(p.stat().st_size > 0 for p in paths)
    assert "| mpc | BT | LS | 6 |" in (tmp_path / "generalisation.md").read_text()
    bad = _rows(1.0)
    with pytest.raises(ValueError, match="one row per instance"):
        matrix(bad[~((bad["arm"] == "S2") & (bad["instance_id"] == "LS-eval-0003"))])
