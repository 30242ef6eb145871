"""The hand-written AdamW: bit-identical to torch.optim.AdamW, and training without torch._dynamo."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

import dualmp.learning.train as train
from dualmp.learning.optimizer import AdamW

from s1_helpers import pursuit_demos


def _model(seed: int) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(7, 13), torch.nn.Tanh(), torch.nn.Linear(13, 3))


@pytest.mark.parametrize("lr, wd", [(1e-3, 0.0), (1e-3, 1e-5), (3e-2, 0.1), (1e-4, 1e-2)])
def test_parameters_are_bit_identical_to_torch_adamw(lr, wd):
    ours, ref = _model(0), _model(0)
    opt_ours, opt_ref = AdamW(ours.parameters(), lr=lr, weight_decay=wd), \
        torch.optim.AdamW(ref.parameters(), lr=lr, weight_decay=wd)
    gen = torch.Generator().manual_seed(1)
    n = len(list(ours.parameters()))
    for k in range(60):
        opt_ours.zero_grad(set_to_none=True)
        opt_ref.zero_grad(set_to_none=True)
        for j, (p, q) in enumerate(zip(ours.parameters(), ref.parameters())):
            if k < 5 and j == n - 1 or k % 7 == 3 and j == 0:
                continue  # no gradient: a late first step, and skipped steps
            scale = 10.0 ** float(torch.randint(-6, 3, (), generator=gen))
            g = torch.randn(p.shape, generator=gen) * scale
            p.grad, q.grad = g.clone(), g.clone()
        opt_ours.step()
        opt_ref.step()
    moved = 0
    for (name, p), q, p0 in zip(ours.named_parameters(), ref.parameters(), _model(0).parameters()):
        assert p.dtype == torch.float32
        assert torch.equal(p, q), name
        moved += not torch.equal(p, p0)
    assert moved == n
    for p, q in zip(ours.parameters(), ref.parameters()):
        assert torch.equal(opt_ours.state[p][1], opt_ref.state[q]["exp_avg"])
        assert torch.equal(opt_ours.state[p][2], opt_ref.state[q]["exp_avg_sq"])
        assert opt_ours.state[p][0] == int(opt_ref.state[q]["step"])


def test_zero_grad_drops_or_zeros_the_gradients():
    m = _model(0)
    opt = AdamW(m.parameters())
    m(torch.randn(2, 7)).sum().backward()
    opt.zero_grad(set_to_none=False)
    assert all(p.grad is not None and not p.grad.any() for p in m.parameters())
    opt.zero_grad()
    assert all(p.grad is None for p in m.parameters())


def test_bad_settings_are_rejected():
    m = _model(0)
    for kw in ({"lr": -1.0}, {"eps": -1.0}, {"betas": (1.0, 0.999)}, {"weight_decay": -1e-3}):
        with pytest.raises(ValueError):
            AdamW(m.parameters(), **kw)
    with pytest.raises(ValueError, match="empty"):
        AdamW([])


@pytest.fixture(scope="module")
def demos():
    return pursuit_demos(2)


def test_training_gives_the_checkpoint_of_torch_adamw(demos, monkeypatch):
    df, scs = demos
    # weight decay and rollout batches on, a warm start fine-tuned at the continual-learning rate
    cfg = {"epochs": 2, "seed": 5, "batch_size": 16, "rollout_every": 3, "weight_decay": 1e-3}
    ours = train.train_model(df, scs, cfg)
    tuned = train.train_model(df, scs, {**cfg, "epochs": 1, "lr": 1e-4}, init=ours)
    monkeypatch.setattr(train, "AdamW", torch.optim.AdamW)
    ref = train.train_model(df, scs, cfg)
    ref_tuned = train.train_model(df, scs, {**cfg, "epochs": 1, "lr": 1e-4}, init=ref)
    for a, b in ((ours, ref), (tuned, ref_tuned)):
        assert a["state_dict"].keys() == b["state_dict"].keys()
        for k in a["state_dict"]:
            assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k
        assert a["info"]["best_val_loss"] == b["info"]["best_val_loss"]
        assert a["info"]["best_epoch"] == b["info"]["best_epoch"]
    assert not torch.equal(tuned["state_dict"]["head3.weight"], ours["state_dict"]["head3.weight"])


def test_training_does_not_import_torch_dynamo():
    tests = Path(__file__).resolve().parent
    code = (
        f"import sys; sys.path.insert(0, {str(tests)!r})\n"
        "from dualmp.torch_setup import set_threads; set_threads(1)\n"
        "from s1_helpers import pursuit_demos\n"
        "from dualmp.learning.train import train_model\n"
        "df, scs = pursuit_demos(1)\n"
        "ck = train_model(df, scs, {'epochs': 1, 'batch_size': 16, 'rollout_every': 2})\n"
        "assert ck['info']['stop_epoch'] == 1\n"
        "print('torch._dynamo' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == "False"
