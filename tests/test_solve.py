"""Batch solving: one row per instance, failures recorded with their reason."""
from __future__ import annotations

import time

import numpy as np
import pandas as pd
import pytest

from dualmp.cli import main
from dualmp.configurations import make_planner
from dualmp.planners.base import Rollout
from dualmp.solve import RESULT_COLUMNS, shard, solve_batch, solve_paired, unshard

from conftest import box_scenario


class Exploding:
    name = "BOOM"

    def plan(self, sc, budget_s=60.0, warm_start=None):
        raise RuntimeError("solver blew up")


class Hanging:
    """Ignores its budget inside one 'solver call' (a C call would not return either)."""

    name = "HANG"

    def plan(self, sc, budget_s=60.0, warm_start=None):
        end = time.perf_counter() + 30
        while time.perf_counter() < end:
            pass
        return Rollout(sc.start[None], np.zeros((0, 2)), "reached", "HANG")


class Liar:
    """Claims to reach the goal without moving."""

    name = "LIAR"

    def plan(self, sc, budget_s=60.0, warm_start=None):
        return Rollout(np.stack([sc.start, sc.goal]), np.zeros((1, 2)), "reached", "LIAR")


def test_every_failure_is_one_row(monkeypatch):
    import dualmp.solve as solve

    monkeypatch.setattr(solve, "HARD_GRACE_S", 0.3)
    scs = [box_scenario(), box_scenario()]
    scs[1].instance_id = "custom-1"
    for planner, status, text in ((Exploding(), "error", "solver blew up"),
                                  (Hanging(), "timeout", "hard wall-clock limit"),
                                  (Liar(), "reached", "")):
        res, trj, _ = solve_batch(planner, scs, budget_s=0.2)
        assert len(res) == 2 and len(trj) == 2
        assert list(res.columns) == list(RESULT_COLUMNS)
        assert not res["success"].any(), planner.name  # the liar's jump crosses the box
        assert (res["status"] == status).all()
        assert res["error"].str.contains(text).all()
        assert (res["solved_by"] == "none").all()


class Recorder:
    """Records the order of its calls in a shared log and whether the instance came fresh."""

    def __init__(self, name, log):
        self.name, self.log = name, log

    def plan(self, sc, budget_s=60.0, warm_start=None):
        fresh = "seen" not in sc._cache
        sc.cached("seen", lambda: True)
        self.log.append((sc.instance_id, self.name, fresh))
        return Rollout(np.stack([sc.start, sc.start]), np.zeros((1, 2)), "timeout", self.name)


def test_paired_solving_alternates_who_runs_first_on_fresh_instances():
    """Instance-first: at even positions A then B, at odd ones B then A; a planner with
    fewer instances (a study) runs only on its own; every run sees an empty cache."""
    scs = [box_scenario() for _ in range(5)]
    for i, sc in enumerate(scs):
        object.__setattr__(sc, "instance_id", f"I{i}")
    log = []
    out = solve_paired({"A": (Recorder("A", log), scs, "ha"), "B": (Recorder("B", log), scs[:3], "hb")}, 5.0)
    assert [(i, n) for i, n, _ in log] == [("I0", "A"), ("I0", "B"), ("I1", "B"), ("I1", "A"), ("I2", "A"),
                                           ("I2", "B"), ("I3", "A"), ("I4", "A")]
    assert all(fresh for _, _, fresh in log)
    assert list(out["A"][0]["instance_id"]) == [f"I{i}" for i in range(5)]
    assert list(out["B"][0]["instance_id"]) == ["I0", "I1", "I2"]
    assert set(out["B"][0]["config_hash"]) == {"hb"}
    alone = solve_batch(Recorder("A", []), scs, 5.0, "A", config_hash="ha")[0]
    timing = ["runtime_ms", "cpu_ms", "s1_ms", "s2_ms"]
    pd.testing.assert_frame_equal(out["A"][0].drop(columns=timing), alone.drop(columns=timing))


def test_shard_partitions():
    items = list(range(10))
    parts = [shard(items, f"{k}/3") for k in range(3)]
    assert sorted(sum(parts, [])) == items
    with pytest.raises(ValueError, match="0 <= k < n"):
        shard(items, "3/3")


def test_unshard_restores_instance_order_and_names_gaps():
    ids = ["i0", "i1", "i2", "i3"]
    shards = pd.concat([pd.DataFrame({"instance_id": ids[k::2], "v": [k] * 2}) for k in range(2)], ignore_index=True)
    out = unshard(shards, ids, "result", "eval.parquet")
    assert out["instance_id"].tolist() == ids and out["v"].tolist() == [0, 1, 0, 1]
    with pytest.raises(ValueError, match=r"result shards do not cover eval.parquet exactly once: 2 missing"):
        unshard(shards.iloc[:2], ids, "result", "eval.parquet")
    with pytest.raises(ValueError, match=r"1 duplicated \['i0'\], 1 unknown \['x'\]"):
        unshard(pd.concat([shards, pd.DataFrame({"instance_id": ["i0", "x"], "v": [9, 9]})]), ids, "result", "e")


def test_unknown_setting_is_named():
    with pytest.raises(ValueError, match=r"s2.cbf.lookahed"):
        make_planner("CBF", {"s2": {"cbf": {"lookahed": 1.0}}})


def test_solve_cli_writes_one_row_per_instance(tmp_path, root):
    from dualmp.scenario import write_instances

    inst = tmp_path / "i.parquet"
    scs = [box_scenario(), box_scenario((-3, -3, -2, -2))]
    scs[1].instance_id = "custom-1"
    write_instances(scs, inst)
    out, trj = tmp_path / "r.parquet", tmp_path / "t.parquet"
    assert main(["solve", "--instances", str(inst), "--planner", "CBF", "--config", str(root / "config/config.yaml"),
                 "--out", str(out), "--trajectories", str(trj)]) == 0
    res, tr = pd.read_parquet(out), pd.read_parquet(trj)
    assert list(res["instance_id"]) == ["custom", "custom-1"] and list(tr["instance_id"]) == ["custom", "custom-1"]
    assert res["success"].all() and (res["solved_by"] == "S2").all()
    assert all(len(x) == len(u) + 1 for x, u in zip(tr["x"], tr["ux"]))
