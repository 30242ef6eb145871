"""S1 network (torch, training): the appendix architecture, dropout, checkpoints."""
from __future__ import annotations

import torch

from dualmp.learning.model import ModelConfig, S1Policy
from dualmp.learning.train import load_checkpoint, make_checkpoint, model_from_checkpoint, save_checkpoint


def _inputs(b: int = 5, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, 20, 2, generator=g), (torch.rand(b, 625, generator=g) > 0.8).float(),
            torch.randn(b, 13, generator=g), torch.randn(b, 2, generator=g))


def _model(seed: int = 1) -> S1Policy:
    torch.manual_seed(seed)
    m = S1Policy(ModelConfig())
    m.set_normalisation({
        "ctx_mean": torch.randn(20, 2), "ctx_std": torch.rand(20, 2) + 0.5, "dyn_mean": torch.randn(13),
        "dyn_std": torch.rand(13) + 0.5, "goal_mean": torch.randn(2), "goal_std": torch.rand(2) + 0.5,
        "du_mean": torch.randn(2), "du_std": torch.rand(2) + 0.5,
    })
    return m.eval()


def test_architecture_matches_the_appendix():
    m = _model()
    assert m.cfg.head_in == 128 + 128 + 128 + 64 == 448
    assert m.head1.in_features == 448 and m.head1.out_features == 256 and m.head3.out_features == 2
    assert [c.out_channels for c in (m.conv1, m.conv2, m.conv3)] == [64, 128, 128]
    assert all(c.kernel_size == (3,) for c in (m.conv1, m.conv2, m.conv3))
    assert (m.sit.out_features, m.dyn.out_features, m.goal.out_features) == (128, 128, 64)
    out = m(*_inputs())
    assert out.shape == (5, 2) and torch.isfinite(out).all()


def test_dropout_only_in_training_mode():
    m = _model()
    x = _inputs()
    with torch.no_grad():
        assert torch.equal(m(*x), m(*x))
        m.train()
        torch.manual_seed(0)
        a = m(*x)
        torch.manual_seed(1)
        b = m(*x)
    assert not torch.equal(a, b)


def test_checkpoint_reloads_with_weights_only_to_identical_outputs(tmp_path):
    m = _model()
    ck = make_checkpoint(m, {"epochs": 1, "weights": {"u": 1.0}}, {"best_epoch": 1})
    path = tmp_path / "s1.pt"
    save_checkpoint(ck, path)
    raw = torch.load(path, weights_only=True)  # must not need pickle of arbitrary objects
    assert raw["format_version"] == 1 and raw["model_config"]["hold"] == 4
    m2 = model_from_checkpoint(load_checkpoint(path))
    x = _inputs(7, seed=3)
    with torch.no_grad():
        assert torch.equal(m(*x), m2(*x))
    for k, v in raw["norm"].items():
        assert torch.equal(getattr(m2, k), v)


def test_loading_rejects_other_files(tmp_path):
    import pytest

    p = tmp_path / "x.pt"
    torch.save({"state_dict": {}}, p)
    with pytest.raises(ValueError, match="not a dualmp S1 checkpoint"):
        load_checkpoint(p)
    ck = make_checkpoint(_model(), {}, {})
    ck["format_version"] = 99
    torch.save(ck, p)
    with pytest.raises(ValueError, match="format version"):
        load_checkpoint(p)
