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
