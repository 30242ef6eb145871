"""The numpy forward pass run-time S1 uses equals the torch network it was trained as."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings, strategies as st

from dualmp.learning.architecture import ModelConfig, layer_shapes
from dualmp.learning.features import situation_grid
from dualmp.learning.model import S1Policy
from dualmp.learning.numpy_policy import NumpyPolicy
from dualmp.learning.train import make_checkpoint, save_checkpoint
from dualmp.planners.neural import NeuralPlanner

from conftest import s1_options
from s1_helpers import box_scenario


def _model(seed: int, cfg: ModelConfig | None = None) -> S1Policy:
    """Random weights and random normalisation statistics (a trained model's are not 0 / 1)."""
    torch.manual_seed(seed)
    m = S1Policy(cfg or ModelConfig())
    c = m.cfg
    m.set_normalisation({
        "ctx_mean": torch.randn(c.context_len, 2), "ctx_std": torch.rand(c.context_len, 2) + 0.2,
        "dyn_mean": torch.randn(c.dyn_dim), "dyn_std": torch.rand(c.dyn_dim) + 0.2,
        "goal_mean": 3 * torch.randn(2), "goal_std": torch.rand(2) + 0.5,
        "du_mean": 0.1 * torch.randn(2), "du_std": torch.rand(2) + 0.1,
    })
    return m.eval()


def _states(rng: np.random.Generator, b: int, cfg: ModelConfig):
    ctx = rng.normal(scale=rng.uniform(0.1, 3.0), size=(b, cfg.context_len, 2)).astype(np.float32)
    dyn = rng.normal(size=(b, cfg.dyn_dim)).astype(np.float32)
    goal = rng.normal(scale=8.0, size=(b, 2)).astype(np.float32)
    sit = (rng.random((1, cfg.grid_n ** 2)) < rng.uniform(0.05, 0.5)).astype(np.float32)
    return ctx, dyn, goal, sit


def _torch_delta_u(m: S1Policy, ctx, dyn, goal, sit) -> np.ndarray:
    with torch.inference_mode():
        out = m(torch.from_numpy(ctx), torch.from_numpy(sit).expand(len(ctx), -1), torch.from_numpy(dyn),
                torch.from_numpy(goal))
        return m.delta_u(out).numpy()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), batch=st.sampled_from([1, 2, 7, 32]))
def test_controls_equal_the_torch_model_on_random_states(seed, batch):
    m = _model(seed % 7)
    rng = np.random.default_rng(seed)
    ctx, dyn, goal, sit = _states(rng, batch, m.cfg)
    npp = NumpyPolicy(m.state_dict(), m.cfg)
    got = npp.delta_u(ctx, dyn, goal, npp.situation_bias(sit))
    ref = _torch_delta_u(m, ctx, dyn, goal, sit)
    assert got.shape == (batch, 2) and got.dtype == np.float32
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6)


def test_other_architectures_and_batch_one_after_a_larger_batch():
    """Buffers are per batch size: a batch-one query after a batch of 5 sees no stale rows;
    any odd kernel and channel widths work."""
    cfg = ModelConfig(conv_channels=(8, 16, 12), kernel=5, sit_width=16, dyn_width=8, goal_width=4, hidden=32)
    m = _model(3, cfg)
    npp = NumpyPolicy(m.state_dict(), cfg)
    rng = np.random.default_rng(1)
    ctx, dyn, goal, sit = _states(rng, 5, cfg)
    code = npp.situation_bias(sit)
    npp.delta_u(ctx, dyn, goal, code)
    for i in (4, 0):
        got = npp.delta_u(ctx[i:i + 1], dyn[i:i + 1], goal[i:i + 1], code)
        np.testing.assert_allclose(got, _torch_delta_u(m, ctx[i:i + 1], dyn[i:i + 1], goal[i:i + 1], sit),
                                   rtol=0, atol=1e-6)


def test_a_state_dict_missing_a_layer_is_named():
    sd = dict(_model(0).state_dict())
    del sd["head2.bias"], sd["du_std"]
    with pytest.raises(ValueError, match="head2.bias, du_std"):
        NumpyPolicy(sd)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), batch=st.sampled_from([2, 3, 8]), small=st.booleans())
def test_a_batch_equals_its_rows_and_a_returned_delta_u_is_kept(seed, batch, small):
    """The buffers are reused: a returned Δu is not overwritten by the next query, and a
    batch gives its rows' answers queried one at a time (to float32 rounding: BLAS may
    sum a batch in another order)."""
    cfg = (ModelConfig(conv_channels=(8, 16, 12), kernel=5, sit_width=16, dyn_width=8, goal_width=4, hidden=32)
           if small else ModelConfig())
    m = _model(seed % 5, cfg)
    npp = NumpyPolicy(m.state_dict(), cfg)
    rng = np.random.default_rng(seed)
    ctx, dyn, goal, sit = _states(rng, batch, cfg)
    code = npp.situation_bias(sit)
    got = npp.delta_u(ctx, dyn, goal, code)
    first = got.copy()
    rows = np.concatenate([npp.delta_u(ctx[i:i + 1], dyn[i:i + 1], goal[i:i + 1], code) for i in range(batch)])
    npp.delta_u(ctx[::-1].copy(), dyn, goal, code)
    np.testing.assert_array_equal(got, first)
    np.testing.assert_allclose(rows, got, rtol=0, atol=1e-6)


def test_at_every_query_of_a_rollout_the_controls_equal_the_torch_model(tmp_path):
    """The planner built from a checkpoint runs the numpy pass; at each of a whole rollout's
    queries (the recorded run-time features) torch's Δu for the same inputs is the same."""
    m = _model(2)
    with torch.no_grad():
        m.du_std.fill_(0.3)
    path = tmp_path / "s1.pt"
    save_checkpoint(make_checkpoint(m, {"epochs": 1}, {"best_epoch": 1}), path)
    planner = NeuralPlanner(str(path), s1_options())
    planner.trace = []
    sc = box_scenario(1)
    ro = planner.plan(sc)
    assert ro.stats["net_evals"] == len(planner.trace) > 5
    npp = planner.policy
    sit = situation_grid(sc, m.cfg.grid_n)[None]
    for f in planner.trace:  # the network's inputs are the features cast to float32
        ctx, dyn, goal = (np.asarray(v, dtype=np.float32) for v in (f.ctx, f.dyn, f.goal))
        ref = _torch_delta_u(m, ctx, dyn, goal, sit)
        np.testing.assert_allclose(npp.delta_u(ctx, dyn, goal, npp.situation_bias(sit)), ref, rtol=0, atol=1e-6)


def test_alternating_situations_and_a_situation_per_row_give_each_its_own_answer():
    """The situation code is head 1's bias row, swapped when another code comes: two
    scenarios queried in turn, and a batch with one code per row, each equal torch."""
    m = _model(4)
    npp = NumpyPolicy(m.state_dict(), m.cfg)
    rng = np.random.default_rng(5)
    (ctx, dyn, goal, sit_a), (_, _, _, sit_b) = _states(rng, 2, m.cfg), _states(rng, 2, m.cfg)
    code_a, code_b = npp.situation_bias(sit_a), npp.situation_bias(sit_b)
    for code, sit in ((code_a, sit_a), (code_b, sit_b), (code_a, sit_a)):
        np.testing.assert_allclose(npp.delta_u(ctx, dyn, goal, code), _torch_delta_u(m, ctx, dyn, goal, sit),
                                   rtol=0, atol=1e-6)
    per_row = np.concatenate([code_a, code_b])
    both = np.concatenate([sit_a, sit_b])
    with torch.inference_mode():
        ref = m.delta_u(m(torch.from_numpy(ctx), torch.from_numpy(both), torch.from_numpy(dyn),
                          torch.from_numpy(goal))).numpy()
    np.testing.assert_allclose(npp.delta_u(ctx, dyn, goal, per_row), ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(npp.delta_u(ctx[:1], dyn[:1], goal[:1], code_b),
                               _torch_delta_u(m, ctx[:1], dyn[:1], goal[:1], sit_b), rtol=0, atol=1e-6)


def test_the_input_views_are_what_run_reads():
    """``inputs`` are the buffers ``run`` reads: features written there give delta_u's answer."""
    m = _model(6)
    npp = NumpyPolicy(m.state_dict(), m.cfg)
    ctx, dyn, goal, sit = _states(np.random.default_rng(2), 3, m.cfg)
    code = npp.situation_bias(sit)
    c, d, g = npp.inputs(3)
    assert npp.inputs(3)[0] is c and c.shape == ctx.shape and d.shape == dyn.shape and g.shape == goal.shape
    c[...], d[...], g[...] = ctx, dyn, goal
    np.testing.assert_array_equal(npp.run(code, 3), npp.delta_u(ctx, dyn, goal, code))


@pytest.mark.parametrize("cfg", [ModelConfig(), ModelConfig(conv_channels=(8, 16, 12), kernel=5, sit_width=16,
                                                            dyn_width=8, goal_width=4, hidden=32)])
def test_the_layer_shapes_are_the_torch_modules(cfg):
    assert layer_shapes(cfg) == {k: tuple(v.shape) for k, v in S1Policy(cfg).state_dict().items()}


def test_a_checkpoint_of_another_layout_fails_in_one_line_naming_the_file(tmp_path):
    """Weights that do not fit the checkpoint's own model config (another network layout),
    or a layer missing, fail at load with the file and the first tensors named."""
    ckpt = make_checkpoint(_model(0), {}, {})
    ckpt["model_config"]["conv_channels"] = [32, 64, 64]
    path = tmp_path / "old.pt"
    save_checkpoint(ckpt, path)
    with pytest.raises(ValueError) as exc:
        NeuralPlanner(str(path), s1_options())
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"{path}: not an S1 checkpoint of this network layout")
    assert "conv1.weight (64, 2, 3) (the model config wants (32, 2, 3))" in msg and "and 4 more" in msg
    ckpt = make_checkpoint(_model(0), {}, {})
    del ckpt["state_dict"]["head2.bias"]
    save_checkpoint(ckpt, path)
    with pytest.raises(ValueError, match="old.pt: not an S1 checkpoint of this network layout: the S1 state dict lacks head2.bias"):
        NeuralPlanner(str(path), s1_options())
