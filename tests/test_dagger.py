"""DAgger relabelling (learning/dagger.py): which states are relabelled, that
every relabel is a verified S2 solution from a state S1 really visited, and
the bootstrap/relabel mixtures (growing epochs and constant-size ones)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, strategies as st

from dualmp.learning.dagger import (DAGGER_COLUMNS, SUMMARY_COLUMNS, DaggerSettings, block_of, collect,
                                    constant_mixture, fine_tune_inputs, mixture, pooled_rounds, relabel_steps)
from dualmp.learning.demos import DEMO_COLUMNS, teacher_demos
from dualmp.metrics import verify
from dualmp.planners.cbf import CBFPlanner
from dualmp.rollout import verified_prefix

from test_handover import Greedy, scenario


@given(last=st.integers(0, 2000), n=st.integers(1, 8), start=st.booleans())
def test_relabel_steps_are_distinct_sorted_and_inside_the_prefix(last, n, start):
    steps = relabel_steps(last, n, start)
    assert steps == sorted(set(steps))
    assert all(0 <= s <= last for s in steps)
    assert len(steps) <= n
    if start:
        assert steps[0] == 0
    else:
        assert 0 not in steps
    if last >= 2 * n:  # room for all of them, the last verified state among them
        assert len(steps) == n
        assert steps[-1] == (0 if start and n == 1 else last)


def test_relabel_steps_even_spacing():
    assert relabel_steps(300, 4, True) == [0, 100, 200, 300]
    assert relabel_steps(300, 4, False) == [75, 150, 225, 300]


def test_settings_reject_bad_values_and_ignore_training_keys():
    with pytest.raises(ValueError, match="replay"):
        DaggerSettings(replay=1.0)
    with pytest.raises(ValueError, match="states"):
        DaggerSettings(states=0)
    with pytest.raises(ValueError, match="epoch_size"):
        DaggerSettings(epoch_size=0.0)
    with pytest.raises(ValueError, match="replay_old"):
        DaggerSettings(replay_old=1.5)
    s = DaggerSettings.from_config({"rounds": 2, "states": 3, "epochs": 12, "lr": 1e-4, "include_start": False})
    assert (s.states, s.include_start, s.replay) == (3, False, 0.6)


def test_collect_relabels_a_stuck_s1_with_verified_s2_solutions():
    sc = scenario()
    s1 = Greedy()  # drives into the box's face and stays there
    rows, summary = collect(s1, CBFPlanner(), [sc], DaggerSettings(states=4, include_start=True), 30.0, "cbf")
    assert list(rows.columns) == list(DAGGER_COLUMNS) and list(summary.columns) == list(SUMMARY_COLUMNS)
    assert len(summary) == 1 and not summary["s1_success"].iloc[0]
    s1_states = s1.rollout(sc).states
    steps = relabel_steps(verified_prefix(sc, s1_states), 4, True)
    assert summary["relabelled"].iloc[0] == len(steps) == 4
    assert 1 <= summary["labels_ok"].iloc[0] <= 4
    assert summary["label_rows"].iloc[0] == len(rows)
    for tid, g in rows.groupby("traj_id"):
        k = int(tid.removeprefix("dagger"))
        g = g.sort_values("step")
        assert g["step"].tolist() == list(range(len(g)))
        xs = np.vstack([g[["x", "y"]].to_numpy(), g[["x_next", "y_next"]].to_numpy()[-1:]])
        np.testing.assert_allclose(xs[0], s1_states[steps[k]])  # starts where S1 was
        assert np.linalg.norm(xs[-1] - sc.goal) <= sc.goal_tol  # and reaches the goal
        assert verify(sc, xs).first_collision < 0  # collision-free (a relabel starts mid-course)


def test_collect_leaves_accepted_rollouts_alone():
    sc = scenario()
    sc.obstacles = np.zeros((0, 4))  # nothing in the way: the greedy S1 succeeds
    rows, summary = collect(Greedy(), CBFPlanner(), [sc], DaggerSettings(), 30.0, "cbf")
    assert len(rows) == 0 and list(rows.columns) == list(DAGGER_COLUMNS)
    assert summary["s1_success"].tolist() == [True] and summary["relabelled"].tolist() == [0]


@given(nb=st.integers(1, 50), nd=st.integers(0, 50), replay=st.floats(0.05, 0.95))
def test_mixture_weights_give_the_bootstrap_its_share(nb, nd, replay):
    boot = pd.DataFrame({"x": np.arange(nb, dtype=float)})
    dag = pd.DataFrame({"x": np.arange(nd, dtype=float), "traj_id": ["dagger0"] * nd})
    m = mixture(boot, dag, replay)
    assert len(m) == nb + nd
    is_boot = m["traj_id"] == "boot"
    assert is_boot.sum() == nb
    np.testing.assert_allclose(m["sample_weight"].sum(), 1.0)
    np.testing.assert_allclose(m.loc[is_boot, "sample_weight"].sum(), replay if nd else 1.0)


def test_pooled_rounds_keep_each_rounds_trajectories_apart():
    r0 = pd.DataFrame({"instance_id": ["a", "a"], "traj_id": ["dagger0", "dagger1"]})
    r1 = pd.DataFrame({"instance_id": ["a"], "traj_id": ["dagger0"]})
    pooled = pooled_rounds([r0, r1])
    assert pooled["traj_id"].tolist() == ["0:dagger0", "0:dagger1", "1:dagger0"]
    assert r0["traj_id"].tolist() == ["dagger0", "dagger1"]  # the callers' frames are left alone
    empty = pooled_rounds([])
    assert empty.empty and list(empty.columns) == list(DAGGER_COLUMNS)


def test_teacher_demos_keep_only_successful_rollouts_in_instance_order():
    res = pd.DataFrame({"instance_id": ["b", "a", "c"], "success": [True, True, False]})
    trj = pd.DataFrame({"instance_id": ["b", "a", "c"],
                        "x": [np.array([0.0, 1.0, 2.0]), np.array([5.0, 6.0]), np.array([9.0, 9.5])],
                        "y": [np.zeros(3), np.ones(2), np.zeros(2)],
                        "ux": [np.array([1.0, 1.0]), np.array([1.0]), np.array([0.5])],
                        "uy": [np.zeros(2), np.zeros(1), np.zeros(1)]})
    demos, n_ok = teacher_demos(res, trj, "LS", "cbf")
    assert n_ok == 2 and list(demos.columns) == list(DEMO_COLUMNS)
    assert demos["instance_id"].tolist() == ["a", "b", "b"] and demos["step"].tolist() == [0, 0, 1]
    assert demos["x_next"].tolist() == [6.0, 1.0, 2.0] and demos["step"].dtype == "int64"
    none, n_none = teacher_demos(res.assign(success=False), trj, "LS", "cbf")
    assert n_none == 0 and none.empty and none["step"].dtype == "int64"


@given(n=st.integers(0, 60), blocks=st.integers(1, 7), seed=st.integers(0, 5))
def test_blocks_partition_the_instances(n, blocks, seed):
    ids = [f"X-eval-{i:04d}" for i in range(n)]
    parts = [block_of(ids, k, blocks, seed) for k in range(blocks)]
    assert sorted(sum(parts, [])) == ids  # every instance in exactly one block
    sizes = [len(p) for p in parts]
    assert max(sizes) - min(sizes) <= 1
    assert parts == [block_of(ids, k, blocks, seed) for k in range(blocks)]  # deterministic


def test_block_out_of_range_is_named():
    with pytest.raises(ValueError, match="block 5"):
        block_of(["a", "b"], 5, 5, 0)


def _rows(n: int, tag: str) -> pd.DataFrame:
    return pd.DataFrame({"instance_id": [f"{tag}-{i // 10}" for i in range(n)], "x": np.arange(n, dtype=float),
                         "traj_id": "dagger0"})


def _shares(m: pd.DataFrame) -> dict[str, float]:
    return {g: round(float(w), 12) for g, w in m.groupby("sample_group")["sample_weight"].sum().items()}


def test_constant_mixture_splits_each_epoch_over_the_sources():
    boot = _rows(200, "B").drop(columns="traj_id")
    blocks = [_rows(50, "E0"), _rows(30, "E1"), _rows(40, "E2")]
    m, rows = constant_mixture(boot, blocks, DaggerSettings(replay=0.6, replay_old=0.25, epoch_size=1.5))
    assert rows == 300 and len(m) == 320
    assert m["sample_group"].value_counts().to_dict() == {"bootstrap": 200, "earlier": 80, "newest": 40}
    assert _shares(m) == {"bootstrap": 0.6, "earlier": 0.1, "newest": 0.3}
    for g, part in m.groupby("sample_group"):
        assert part["sample_weight"].nunique() == 1  # alike within a source
    newest = m[m["sample_group"] == "newest"]
    assert newest["instance_id"].str.startswith("E2").all() and newest["traj_id"].str.startswith("2:").all()
    assert set(m.loc[m["sample_group"] == "bootstrap", "traj_id"]) == {"boot"}


def test_constant_mixture_gives_an_empty_source_s_share_to_the_others():
    boot = _rows(100, "B").drop(columns="traj_id")
    s = DaggerSettings(replay=0.6, replay_old=0.5, epoch_size=2.0)
    first, rows = constant_mixture(boot, [_rows(20, "E0")], s)  # block 0: no earlier relabels
    assert rows == 200 and _shares(first) == {"bootstrap": 0.6, "newest": 0.4}
    later, _ = constant_mixture(boot, [_rows(20, "E0"), _rows(0, "E1")], s)  # S1 accepted everywhere
    assert _shares(later) == {"bootstrap": 0.6, "earlier": 0.4}
    none, _ = constant_mixture(boot, [], s)
    assert _shares(none) == {"bootstrap": 1.0} and len(none) == 100


def test_fine_tune_inputs_off_is_the_growing_mixture_and_forwards_the_training_keys():
    boot = _rows(40, "B").drop(columns="traj_id")
    blocks = [_rows(20, "E0"), _rows(10, "E1")]
    base = {"epochs": 35, "lr": 1e-3, "patience": 6, "seed": 7}
    demos, cfg = fine_tune_inputs(boot, blocks, {"replay": 0.6, "epochs": 12, "lr": 1e-4, "states": 4}, base)
    pd.testing.assert_frame_equal(demos, mixture(boot, pooled_rounds(blocks), 0.6))
    assert cfg == {"epochs": 12, "lr": 1e-4, "patience": 6, "seed": 7} and base["epochs"] == 35
    section = {"replay": 0.6, "epoch_size": 2.0, "patience": 0, "min_delta": 0.01}
    demos, cfg = fine_tune_inputs(boot, blocks, section, base)
    assert "sample_group" in demos and cfg["max_rows_per_epoch"] == 80
    assert (cfg["patience"], cfg["min_delta"], cfg["epochs"]) == (0, 0.01, 35)
