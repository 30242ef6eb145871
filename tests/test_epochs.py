"""The epoch rules: early stopping on a validation curve, exact per-group draws."""
from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from dualmp.learning.epochs import draw_groups, group_quotas, improving_epochs, stop_epoch

CURVE = [1.0, 0.8, 0.7, 0.72, 0.71, 0.75, 0.70, 0.69, 0.5]


def test_stops_after_patience_epochs_without_a_new_low():
    assert improving_epochs(CURVE) == [1, 2, 3, 8, 9]
    assert stop_epoch(CURVE, 3) == 6  # epochs 4, 5, 6 above 0.70
    assert stop_epoch(CURVE, 4) == 7  # 0.70 equals the low: no decrease
    assert stop_epoch(CURVE, 5) is None  # epoch 8 improves before a fifth stale epoch
    assert stop_epoch(CURVE, None) is None and stop_epoch(CURVE, 0) is None  # off


def test_min_delta_counts_from_the_last_improvement():
    assert improving_epochs([1.0, 0.96, 0.93, 0.90], min_delta=0.05) == [1, 3]  # 1.0 -> 0.93 is 0.07
    assert stop_epoch([1.0, 0.99, 0.98, 0.97], 3, min_delta=0.05) == 4
    assert stop_epoch([1.0, 0.99, 0.98, 0.97], 3) is None


def test_nan_never_improves():
    nan = math.nan
    assert improving_epochs([nan, 2.0, nan, 1.0]) == [2, 4]
    assert stop_epoch([nan, nan], 2) == 2


@given(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=40), st.integers(1, 8))
def test_stopping_never_cuts_before_the_best_so_far(curve, patience):
    """The best-validation checkpoint at the stop is the best of the epochs run,
    and the stop comes exactly `patience` epochs after the last improvement."""
    stop = stop_epoch(curve, patience)
    if stop is not None:
        last = max(e for e in improving_epochs(curve) if e <= stop)
        assert stop - last == patience
        assert min(curve[:stop]) == curve[last - 1]


@given(st.dictionaries(st.sampled_from("abcde"), st.floats(0.0, 5.0), min_size=1), st.integers(0, 10_000))
def test_quotas_sum_to_n_and_follow_the_shares(shares, n):
    if sum(shares.values()) <= 0:
        with pytest.raises(ValueError):
            group_quotas(shares, n)
        return
    q = group_quotas(shares, n)
    assert sum(q.values()) == n and set(q) == set(shares)
    total = sum(shares.values())
    for g, s in shares.items():
        assert abs(q[g] - n * s / total) < 1.0
        if s == 0:
            assert q[g] == 0


def test_quotas_by_hand():
    assert group_quotas({"bootstrap": 0.6, "earlier": 0.2, "newest": 0.2}, 10) == \
        {"bootstrap": 6, "earlier": 2, "newest": 2}
    assert group_quotas({"a": 1, "b": 1, "c": 1}, 4) == {"a": 2, "b": 1, "c": 1}  # tie: the first listed


def test_draw_takes_whole_passes_then_a_subset():
    members = {"small": torch.arange(0, 3), "large": torch.arange(100, 120)}
    quotas = {"small": 7, "large": 5}
    order = draw_groups(members, quotas, torch.Generator().manual_seed(1))
    assert len(order) == 12
    small = order[order < 100].tolist()
    assert sorted(set(small)) == [0, 1, 2] and sorted(small.count(r) for r in (0, 1, 2)) == [2, 2, 3]
    large = order[order >= 100].tolist()
    assert len(large) == len(set(large)) == 5  # fewer than the group: no row twice
    again = draw_groups(members, quotas, torch.Generator().manual_seed(1))
    other = draw_groups(members, quotas, torch.Generator().manual_seed(2))
    assert torch.equal(order, again) and not torch.equal(order, other)
    with pytest.raises(ValueError, match="no rows"):
        draw_groups({"empty": torch.zeros(0, dtype=torch.long)}, {"empty": 1}, torch.Generator())
