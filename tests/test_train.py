"""S1 training: loss terms, overfitting a tiny set, determinism, the log."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from dualmp.learning.losses import DEFAULT_WEIGHTS, TERMS
from dualmp.learning.model import ModelConfig, S1Policy
from dualmp.learning.train import (_precompute_features, _rollout, _supervised, _targets_local, evaluate_model,
                                   normalisation_stats, prepare_demos, rollout_starts, split_by_instance,
                                   train_model)

from s1_helpers import pursuit_demos


@pytest.fixture(scope="module")
def demos():
    return pursuit_demos(3)


def test_every_loss_term_is_finite_and_has_a_gradient(demos):
    df, scs = demos
    torch.manual_seed(0)
    model = S1Policy(ModelConfig())
    d = prepare_demos(df, scs, hold=4)
    _precompute_features(d)
    rows = np.arange(len(d.x))
    model.set_normalisation(normalisation_stats(d, rows))
    # perturb the last layer so the prediction is not near zero change everywhere
    with torch.no_grad():
        model.head3.bias.add_(0.5)
    idx = torch.arange(0, len(rows), 3)
    terms = _supervised(model, d, idx, _targets_local(d), {"huber_delta": 1.0, "progress_fraction": 0.9})
    starts = rollout_starts(d, rows, 8)
    # a wide obstacle margin so that the proximity term is active on these short rollouts
    terms.update(_rollout(model, d, torch.as_tensor(starts[:32]), {"rollout_horizon": 8, "obs_margin": 4.0}))
    assert set(terms) == set(TERMS)
    for name, v in terms.items():
        assert torch.isfinite(v), name
        model.zero_grad()
        v.backward(retain_graph=True)
        g = [p.grad for p in model.parameters() if p.grad is not None]
        assert g and all(torch.isfinite(x).all() for x in g), name
        assert sum(float(x.abs().sum()) for x in g) > 0, f"{name} has no gradient"


def test_rollout_starts_stay_inside_one_trajectory(demos):
    df, scs = demos
    d = prepare_demos(df, scs, hold=4)
    s = rollout_starts(d, np.arange(len(d.x)), 8)
    assert len(s) == sum(max(0, n - 7) for n in df.groupby("instance_id").size())
    assert np.all(d.traj[s + 7] == d.traj[s])


def test_validation_split_is_by_instance():
    inst = np.array([f"I{i // 5}" for i in range(100)], dtype=object)  # 20 instances, 5 rows each
    tr, va = split_by_instance(inst, 0.1, seed=7)
    assert len(va) == 10 and len(tr) == 90
    assert not set(inst[tr]) & set(inst[va])


def test_a_tiny_set_is_overfitted_tenfold(demos, tmp_path):
    df, scs = demos
    one = df[df.instance_id == df.instance_id.iloc[0]]
    cfg = {"epochs": 100, "lr": 1e-3, "val_fraction": 0.0, "batch_size": 16, "seed": 3}
    before = evaluate_model(_untrained(one, scs, cfg), one, scs, cfg)["loss"]
    ck = train_model(one, scs, cfg, log_csv=tmp_path / "log.csv")
    after = evaluate_model(ck, one, scs, cfg)["loss"]
    assert math.isfinite(before) and after < before / 10, (before, after)
    log = pd.read_csv(tmp_path / "log.csv")
    assert len(log) == 100 and list(log.epoch) == list(range(1, 101))
    for k in ("loss", *TERMS, "val_loss"):
        assert k in log.columns
    assert log[["loss", "u", "x", "dir", "spd", "prog"]].notna().all().all()
    # 3 batches per epoch, a rollout every 8th batch: the rollout terms appear in ~3 of 8 epochs
    assert log["roll"].notna().sum() >= 30 and log[["roll", "smo", "obs"]].notna().sum().nunique() == 1


def _untrained(df, scs, cfg):
    """The model train_model starts from (same seed, same normalisation)."""
    torch.manual_seed(cfg["seed"])
    m = S1Policy(ModelConfig())
    d = prepare_demos(df, scs, hold=4)
    _precompute_features(d)
    m.set_normalisation(normalisation_stats(d, np.arange(len(d.x))))
    return m


def test_training_is_deterministic_and_warm_starts(demos):
    df, scs = demos
    cfg = {"epochs": 2, "seed": 11}
    a = train_model(df, scs, cfg)
    b = train_model(df, scs, cfg)
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k
    assert a["info"]["val_instances"] == 1 and a["info"]["best_epoch"] in (1, 2)
    c = train_model(df, scs, {"epochs": 1, "lr": 1e-4}, init=a)
    assert c["info"]["warm_start"]
    for k in ("du_mean", "du_std", "ctx_std"):
        assert torch.equal(c["state_dict"][k], a["state_dict"][k])  # statistics kept from the warm start
    assert not torch.equal(c["state_dict"]["head3.weight"], a["state_dict"]["head3.weight"])


def test_bad_demonstrations_are_rejected(demos):
    df, scs = demos
    with pytest.raises(ValueError, match="unknown instances"):
        prepare_demos(df, {}, hold=4)
    broken = df.copy()
    broken.loc[broken.index[3], "x_next"] += 1.0
    with pytest.raises(ValueError, match="x_next"):
        prepare_demos(broken, scs, hold=4)
    with pytest.raises(KeyError, match="unknown S1 training option"):
        train_model(df, scs, {"epoch": 3})
    assert DEFAULT_WEIGHTS == {"u": 1.0, "x": 1.0, "dir": 0.25, "spd": 0.25, "prog": 0.5, "roll": 0.5,
                               "smo": 0.10, "obs": 0.25}


def test_log_is_written_as_epochs_finish_and_progress_is_logged(demos, tmp_path, monkeypatch, caplog):
    import logging

    import dualmp.learning.train as train

    df, scs = demos
    seen = []
    real = train.write_log

    def spy(rows, path):  # the file on disk after each call has one row per finished epoch
        real(rows, path)
        seen.append(len(pd.read_csv(path)))

    monkeypatch.setattr(train, "write_log", spy)
    with caplog.at_level(logging.INFO, logger="dualmp.progress"):
        train_model(df, scs, {"epochs": 3, "seed": 5}, log_csv=tmp_path / "log.csv")
    assert seen == [1, 2, 3]
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("train epoch")]
    assert [ln.split(",")[0] for ln in lines] == ["train epoch 1/3", "train epoch 2/3", "train epoch 3/3"]
    assert all("ETA" in ln and "val_loss" in ln for ln in lines)


def _fake_validation(monkeypatch, curve):
    """Validation losses from a hand-made curve, one per epoch, in place of _evaluate."""
    import dualmp.learning.train as train

    it = iter(curve)
    monkeypatch.setattr(train, "_evaluate", lambda *a, **k: {"loss": next(it), **{t: 0.0 for t in TERMS}})


def test_early_stopping_ends_on_patience_and_keeps_the_best_epoch(demos, tmp_path, monkeypatch):
    df, scs = demos
    curve = [3.0, 2.0, 1.0, 2.5, 2.6, 0.5, 0.4, 0.3]  # the full run's best epoch (8) comes after the stop
    _fake_validation(monkeypatch, curve)
    ck = train_model(df, scs, {"epochs": 8, "seed": 5, "patience": 2}, log_csv=tmp_path / "log.csv")
    info = ck["info"]
    assert (info["stop_epoch"], info["best_epoch"], info["best_val_loss"]) == (5, 3, 1.0)
    assert info["stop_reason"].startswith("patience (2 epochs") and "since epoch 3" in info["stop_reason"]
    log = pd.read_csv(tmp_path / "log.csv", keep_default_na=False)
    assert log["epoch"].tolist() == [1, 2, 3, 4, 5] and log["val_loss"].tolist() == curve[:5]
    assert log["stop"].tolist() == [""] * 4 + [info["stop_reason"]]
    # the kept weights are epoch 3's: those of a run that ends there (training is deterministic)
    _fake_validation(monkeypatch, curve)
    ref = train_model(df, scs, {"epochs": 3, "seed": 5})
    assert ref["info"]["stop_reason"] == "max epochs (3)" and ref["info"]["best_epoch"] == 3
    for k in ref["state_dict"]:
        assert torch.equal(ck["state_dict"][k], ref["state_dict"][k]), k


def test_early_stopping_on_a_real_validation_curve(demos, tmp_path):
    from dualmp.learning.epochs import stop_epoch

    df, scs = demos
    ck = train_model(df, scs, {"epochs": 6, "seed": 2, "lr": 3e-2, "patience": 1}, log_csv=tmp_path / "log.csv")
    log = pd.read_csv(tmp_path / "log.csv")
    assert ck["info"]["stop_epoch"] == len(log) == (stop_epoch(log["val_loss"].tolist(), 1) or 6)
    assert ck["info"]["best_val_loss"] == log["val_loss"].min()


def test_grouped_rows_are_drawn_by_exact_quotas_the_same_for_a_seed(demos, monkeypatch):
    import dualmp.learning.train as train
    from dualmp.learning.dagger import DaggerSettings, constant_mixture
    from dualmp.learning.epochs import group_quotas

    df, scs = demos
    ids = sorted(df.instance_id.unique())
    relabels = [df[df.instance_id == i].assign(traj_id="dagger0") for i in ids[:2]]
    mix, rows = constant_mixture(df, relabels, DaggerSettings(epoch_size=0.5, replay_old=0.25))
    drawn, real = [], train.draw_groups

    def spy(members, quotas, gen):
        order = real(members, quotas, gen)
        drawn.append(order)
        return order

    monkeypatch.setattr(train, "draw_groups", spy)
    cfg = {"epochs": 2, "seed": 4, "val_fraction": 0.0, "max_rows_per_epoch": rows}
    a = train_model(mix, scs, cfg)
    d = prepare_demos(mix, scs, hold=4)
    q = a["info"]["epoch_rows_by_group"]
    assert rows == round(0.5 * len(df)) and a["info"]["epoch_rows"] == rows == sum(q.values())
    assert q == group_quotas({"bootstrap": 0.6, "earlier": 0.4 * 0.25, "newest": 0.4 * 0.75}, rows)
    for order in drawn:
        got = pd.Series(d.group[order.numpy()]).value_counts().to_dict()
        assert got == q  # every epoch, exactly its quota from each source
    assert not torch.equal(drawn[0], drawn[1])  # a new draw each epoch
    train_model(mix, scs, cfg)
    assert all(torch.equal(x, y) for x, y in zip(drawn[:2], drawn[2:]))  # same seed, same rows
    train_model(mix, scs, {**cfg, "seed": 5})
    assert not torch.equal(drawn[0], drawn[4])


def test_a_group_held_out_for_validation_gives_its_share_to_the_others(demos):
    from dualmp.learning.dagger import DaggerSettings, constant_mixture
    from dualmp.learning.train import _epoch_groups

    df, scs = demos
    newest = df[df.instance_id == df.instance_id.iloc[0]].assign(traj_id="dagger0")
    mix, rows = constant_mixture(df, [newest.iloc[:0], newest], DaggerSettings(epoch_size=1.0))
    d = prepare_demos(mix, scs, hold=4)
    members, quotas = _epoch_groups(d, np.flatnonzero(d.group != "newest"), 100)
    assert set(members) == {"bootstrap"} and quotas == {"bootstrap": 100}
    members, quotas = _epoch_groups(d, np.arange(len(d.x)), 100)
    assert quotas == {"bootstrap": 60, "newest": 40}
    with pytest.raises(ValueError, match="equal sample_weight"):
        train_model(mix.assign(sample_weight=np.arange(len(mix)) + 1.0), scs, {"epochs": 1})
