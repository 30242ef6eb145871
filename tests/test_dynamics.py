"""Tests of dualmp.dynamics: the four drift regimes of docs/spec.md §Drift regimes, the Euler step
x_{t+1} = x_t + dt·(clip(u) + f(x_t)), and agreement of the numpy, CasADi and
torch implementations."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import torch

from dualmp.dynamics import (
    N_COEF, REGIMES, Drift, drift_np, rollout_np, step_casadi, step_np, step_torch,
)

DT = 0.075
U_MAX = 3.0


# ---------------------------------------------------------------- docs/spec.md §Drift regimes, written out by hand
def f_design(regime: str, p: dict, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The drift field exactly as docs/spec.md §Drift regimes states it (independent of dynamics._field)."""
    if regime == "sink":
        a, b, s = p["a"], p["b"], p["shear"]
        return -a * np.tanh(x) + s * np.sin(y), -b * np.tanh(y) - 0.5 * s * np.sin(x)
    if regime == "rotate_cw":
        d, w = p["damp"], p["omega"]
        return -d * np.tanh(x) + w * np.sin(y), -d * np.tanh(y) - w * np.sin(x)
    if regime == "rotate_ccw":  # the signs of the ω terms flipped
        d, w = p["damp"], p["omega"]
        return -d * np.tanh(x) - w * np.sin(y), -d * np.tanh(y) + w * np.sin(x)
    if regime == "weak_shear":
        a, b, s = p["a"], p["b"], p["shear"]
        return -a * np.tanh(x) + 2.0 * s * y, -b * np.tanh(y) + 0.25 * s * x
    raise AssertionError(regime)


def sample_params(regime: str, rng: np.random.Generator) -> dict:
    """Parameters from the ranges of docs/spec.md §Drift regimes."""
    if regime == "sink":
        return dict(a=rng.uniform(0.25, 0.85), b=rng.uniform(0.25, 0.85), shear=rng.uniform(-0.6, 0.6))
    if regime in ("rotate_cw", "rotate_ccw"):
        return dict(damp=rng.uniform(0.25, 0.75), omega=rng.uniform(0.8, 1.9))
    return dict(a=rng.uniform(0.35, 0.9), b=rng.uniform(0.35, 0.9), shear=rng.uniform(-0.9, 0.9))


def random_drifts(seed: int, per_regime: int = 5):
    rng = np.random.default_rng(seed)
    for regime in REGIMES:
        for _ in range(per_regime):
            p = sample_params(regime, rng)
            yield regime, p, Drift(regime, **p)


def random_states(rng: np.random.Generator, n: int, lim: float = 12.0) -> np.ndarray:
    return rng.uniform(-lim, lim, size=(n, 2))


def test_regime_names():
    assert REGIMES == ("sink", "rotate_cw", "rotate_ccw", "weak_shear")
    with pytest.raises(ValueError):
        Drift("vortex", a=0.5)


@pytest.mark.parametrize("regime", REGIMES)
def test_coefficients_match_design_formula(regime):
    rng = np.random.default_rng(11)
    for _ in range(10):
        p = sample_params(regime, rng)
        coef = Drift(regime, **p).coefficients()
        assert coef.shape == (N_COEF,) and np.all(np.isfinite(coef))
        xy = random_states(rng, 200)
        fx, fy = f_design(regime, p, xy[:, 0], xy[:, 1])
        np.testing.assert_allclose(drift_np(xy, coef), np.stack([fx, fy], axis=1), rtol=0, atol=1e-12)


def test_rotation_sense():
    """Near the origin (no damping) rotate_cw turns clockwise, rotate_ccw counter-clockwise."""
    p = dict(damp=0.0, omega=1.0)
    pts = np.array([[0.1, 0.0], [0.0, 0.1], [-0.1, 0.0], [0.0, -0.1]])
    for regime, sign in (("rotate_cw", -1.0), ("rotate_ccw", 1.0)):
        f = drift_np(pts, Drift(regime, **p).coefficients())
        cross = pts[:, 0] * f[:, 1] - pts[:, 1] * f[:, 0]  # z of x × f: > 0 counter-clockwise
        assert np.all(sign * cross > 0), regime


def test_sink_attracts_without_shear():
    coef = Drift("sink", a=0.5, b=0.7, shear=0.0).coefficients()
    pts = np.random.default_rng(3).uniform(-5, 5, size=(100, 2))
    f = drift_np(pts, coef)
    assert np.all((pts * f).sum(axis=1) < 0)


# ---------------------------------------------------------------- the step
def test_step_np_is_euler_with_design_field():
    rng = np.random.default_rng(5)
    for regime, p, drift in random_drifts(5):
        x = random_states(rng, 50)
        u = rng.uniform(-U_MAX, U_MAX, size=(50, 2))
        fx, fy = f_design(regime, p, x[:, 0], x[:, 1])
        expect = x + DT * (u + np.stack([fx, fy], axis=1))
        np.testing.assert_allclose(step_np(x, u, drift.coefficients(), DT, U_MAX), expect, rtol=0, atol=1e-12)


def test_clipping_is_per_axis():
    coef = Drift("rotate_cw", damp=0.4, omega=1.2).coefficients()
    x = np.array([1.3, -0.7])
    f = drift_np(x, coef)
    cases = [  # (control, the control actually applied)
        ([10.0, 0.5], [3.0, 0.5]),
        ([0.5, -10.0], [0.5, -3.0]),
        ([-7.0, 4.0], [-3.0, 3.0]),
        ([2.9, -2.9], [2.9, -2.9]),
        ([3.0, -3.0], [3.0, -3.0]),
    ]
    for u, applied in cases:
        got = step_np(x, np.array(u), coef, DT, U_MAX)
        np.testing.assert_allclose(got, x + DT * (np.array(applied) + f), rtol=0, atol=1e-14)
        gt = step_torch(torch.tensor(x), torch.tensor(u, dtype=torch.float64), torch.tensor(coef), DT, U_MAX)
        np.testing.assert_allclose(gt.numpy(), got, rtol=0, atol=1e-14)
    # clipping an axis is not scaling the vector: the direction changes
    got = step_np(x, np.array([10.0, 1.0]), coef, DT, U_MAX)
    assert abs((got - x)[1] / DT - f[1] - 1.0) < 1e-12


def test_dt_scales_the_increment():
    coef = Drift("weak_shear", a=0.5, b=0.6, shear=0.3).coefficients()
    x, u = np.array([2.0, -1.0]), np.array([0.4, 1.1])
    d1 = step_np(x, u, coef, 0.01, U_MAX) - x
    d2 = step_np(x, u, coef, 0.05, U_MAX) - x
    np.testing.assert_allclose(d2, 5.0 * d1, rtol=1e-12)


def _casadi_step_fn() -> ca.Function:
    x = ca.MX.sym("x", 2)
    u = ca.MX.sym("u", 2)
    c = ca.MX.sym("c", N_COEF)
    return ca.Function("step", [x, u, c], [step_casadi(x, u, c, DT)])


def test_numpy_casadi_torch_agree():
    fn = _casadi_step_fn()
    rng = np.random.default_rng(17)
    for _, _, drift in random_drifts(17):
        coef = drift.coefficients()
        x = random_states(rng, 40)
        u = rng.uniform(-1.5 * U_MAX, 1.5 * U_MAX, size=(40, 2))  # some out of bounds
        n = step_np(x, u, coef, DT, U_MAX)
        t = step_torch(torch.tensor(x), torch.tensor(u), torch.tensor(coef), DT, U_MAX)
        assert t.dtype == torch.float64
        np.testing.assert_allclose(t.numpy(), n, rtol=0, atol=1e-9)
        # the CasADi step leaves bounding to the NLP: feed it the clipped control
        uc = np.clip(u, -U_MAX, U_MAX)
        c = np.column_stack([np.asarray(fn(xi, ui, coef)).ravel() for xi, ui in zip(x, uc)]).T
        np.testing.assert_allclose(c, n, rtol=0, atol=1e-9)
        # and also evaluated column-wise in one call (map over states)
        cm = np.asarray(fn.map(len(x))(x.T, uc.T, np.repeat(coef[:, None], len(x), axis=1))).T
        np.testing.assert_allclose(cm, n, rtol=0, atol=1e-9)


def test_batch_equals_loop_numpy_and_torch():
    rng = np.random.default_rng(23)
    drifts = [d for _, _, d in random_drifts(23, per_regime=3)]
    coefs = np.stack([d.coefficients() for d in drifts])  # per-state coefficients (N, 6)
    N = len(drifts)
    x = random_states(rng, N)
    u = rng.uniform(-4, 4, size=(N, 2))
    batch = step_np(x, u, coefs, DT, U_MAX)
    loop = np.stack([step_np(x[i], u[i], coefs[i], DT, U_MAX) for i in range(N)])
    np.testing.assert_array_equal(batch.shape, (N, 2))
    np.testing.assert_allclose(batch, loop, rtol=0, atol=1e-15)
    tb = step_torch(torch.tensor(x), torch.tensor(u), torch.tensor(coefs), DT, U_MAX).numpy()
    np.testing.assert_allclose(tb, loop, rtol=0, atol=1e-12)
    # one shared coefficient vector over a (B, K, 2) batch
    xs = rng.uniform(-5, 5, size=(3, 4, 2))
    us = rng.uniform(-4, 4, size=(3, 4, 2))
    b2 = step_np(xs, us, coefs[0], DT, U_MAX)
    l2 = np.array([[step_np(xs[i, j], us[i, j], coefs[0], DT, U_MAX) for j in range(4)] for i in range(3)])
    np.testing.assert_allclose(b2, l2, rtol=0, atol=1e-15)
    t2 = step_torch(torch.tensor(xs), torch.tensor(us), torch.tensor(coefs[0]), DT, U_MAX).numpy()
    np.testing.assert_allclose(t2, l2, rtol=0, atol=1e-12)


def test_rollout_matches_repeated_steps():
    coef = Drift("sink", a=0.4, b=0.6, shear=-0.3).coefficients()
    rng = np.random.default_rng(2)
    u = rng.uniform(-4, 4, size=(30, 2))
    xs = rollout_np(np.array([5.0, 5.0]), u, coef, DT, U_MAX)
    assert xs.shape == (31, 2)
    x = np.array([5.0, 5.0])
    np.testing.assert_array_equal(xs[0], x)
    for t in range(30):
        x = x + DT * (np.clip(u[t], -U_MAX, U_MAX) + drift_np(x, coef))
        np.testing.assert_allclose(xs[t + 1], x, rtol=0, atol=1e-12)


def _jacobian_x(regime: str, p: dict, x: float, y: float) -> np.ndarray:
    """∂f/∂(x, y) from the formulas of docs/spec.md §Drift regimes, by hand."""
    sech2 = lambda v: 1.0 / math.cosh(v) ** 2  # noqa: E731
    if regime == "sink":
        a, b, s = p["a"], p["b"], p["shear"]
        return np.array([[-a * sech2(x), s * math.cos(y)], [-0.5 * s * math.cos(x), -b * sech2(y)]])
    if regime in ("rotate_cw", "rotate_ccw"):
        d, w = p["damp"], p["omega"] * (1 if regime == "rotate_cw" else -1)
        return np.array([[-d * sech2(x), w * math.cos(y)], [-w * math.cos(x), -d * sech2(y)]])
    a, b, s = p["a"], p["b"], p["shear"]
    return np.array([[-a * sech2(x), 2 * s], [0.25 * s, -b * sech2(y)]])


def test_torch_gradient_through_step():
    rng = np.random.default_rng(29)
    for regime, p, drift in random_drifts(29, per_regime=2):
        x0 = rng.uniform(-4, 4, size=2)
        u0 = np.array([rng.uniform(-2.5, 2.5), 5.0])  # u_y saturated
        x = torch.tensor(x0, requires_grad=True)
        u = torch.tensor(u0, requires_grad=True)
        c = torch.tensor(drift.coefficients(), requires_grad=True)
        jx, ju = [], []
        for k in range(2):
            out = step_torch(x, u, c, DT, U_MAX)
            gx, gu, gc = torch.autograd.grad(out[k], (x, u, c))
            assert gc is not None and torch.isfinite(gc).all() and gc.abs().sum() > 0
            jx.append(gx.numpy())
            ju.append(gu.numpy())
        np.testing.assert_allclose(np.array(jx), np.eye(2) + DT * _jacobian_x(regime, p, *x0), rtol=0, atol=1e-12)
        # inside the bounds d x'/d u = dt; on the clipped axis the gradient is zero
        np.testing.assert_allclose(np.array(ju), np.diag([DT, 0.0]), rtol=0, atol=1e-15)


def test_torch_gradcheck_and_rollout_gradient():
    drift = Drift("rotate_ccw", damp=0.5, omega=1.3)
    c = torch.tensor(drift.coefficients())
    x = torch.tensor([[1.0, -2.0], [0.3, 0.4]], dtype=torch.float64, requires_grad=True)
    u = torch.tensor([[0.5, -1.0], [2.0, 1.0]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: step_torch(a, b, c, DT, U_MAX), (x, u))
    # gradient of a multi-step rollout w.r.t. the controls is finite and non-zero
    us = torch.zeros(20, 2, dtype=torch.float64, requires_grad=True)
    s = torch.tensor([5.0, 5.0], dtype=torch.float64)
    for t in range(20):
        s = step_torch(s, us[t], c, DT, U_MAX)
    (s ** 2).sum().backward()
    assert torch.isfinite(us.grad).all() and (us.grad.abs().sum(axis=1) > 0).all()
