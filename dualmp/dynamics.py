"""Drift dynamics x' = u + f(x), one definition for numpy, CasADi and torch.

Every regime of docs/spec.md §Drift regimes is a special case of one parametric field

    f(x, y) = (-a·tanh x + c_sy·sin y + c_y·y,
               -b·tanh y + c_sx·sin x + c_x·x)

so a scenario's drift is a 6-vector of coefficients.  The MPC takes it as an
NLP parameter (no rebuild per regime) and S1 training batches scenarios of
different regimes without branching.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

REGIMES = ("sink", "rotate_cw", "rotate_ccw", "weak_shear")
N_COEF = 6  # a, b, c_sy, c_y, c_sx, c_x


@dataclass(frozen=True)
class Drift:
    """A drift regime and its sampled parameters (NaN where a regime has none)."""

    regime: str
    a: float = math.nan
    b: float = math.nan
    shear: float = math.nan
    damp: float = math.nan
    omega: float = math.nan

    def __post_init__(self) -> None:
        if self.regime not in REGIMES:
            raise ValueError(f"unknown drift regime {self.regime!r}; expected one of {REGIMES}")

    def coefficients(self) -> np.ndarray:
        """The 6 coefficients (a, b, c_sy, c_y, c_sx, c_x) of the unified field."""
        r = self.regime
        if r == "sink":
            return np.array([self.a, self.b, self.shear, 0.0, -0.5 * self.shear, 0.0])
        if r == "rotate_cw":
            return np.array([self.damp, self.damp, self.omega, 0.0, -self.omega, 0.0])
        if r == "rotate_ccw":
            return np.array([self.damp, self.damp, -self.omega, 0.0, self.omega, 0.0])
        return np.array([self.a, self.b, 0.0, 2.0 * self.shear, 0.0, 0.25 * self.shear])

    def one_hot(self) -> np.ndarray:
        v = np.zeros(len(REGIMES))
        v[REGIMES.index(self.regime)] = 1.0
        return v

    def params_vector(self) -> np.ndarray:
        """(a, b, shear, damp, omega) with NaN replaced by 0, for learned features."""
        return np.nan_to_num(np.array([self.a, self.b, self.shear, self.damp, self.omega]))


def _field(x: Any, y: Any, c: Any, tanh, sin) -> tuple[Any, Any]:
    fx = -c[0] * tanh(x) + c[2] * sin(y) + c[3] * y
    fy = -c[1] * tanh(y) + c[4] * sin(x) + c[5] * x
    return fx, fy


# ---------------------------------------------------------------- numpy
def drift_np(states: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """f(x) for states (..., 2) and coefficients (6,) or broadcastable (..., 6)."""
    s = np.asarray(states, dtype=float)
    c = np.moveaxis(np.asarray(coef, dtype=float), -1, 0)
    fx, fy = _field(s[..., 0], s[..., 1], c, np.tanh, np.sin)
    return np.stack([fx, fy], axis=-1)


def step_np(states: np.ndarray, controls: np.ndarray, coef: np.ndarray, dt: float, u_max: float) -> np.ndarray:
    """One Euler step with per-axis clipping; vectorised over leading axes."""
    u = np.clip(controls, -u_max, u_max)
    return states + dt * (u + drift_np(states, coef))


def rollout_np(x0: np.ndarray, controls: np.ndarray, coef: np.ndarray, dt: float, u_max: float) -> np.ndarray:
    """States (T+1, 2) from x0 under a control sequence (T, 2)."""
    xs = np.empty((len(controls) + 1, 2))
    xs[0] = x0
    for t, u in enumerate(controls):
        xs[t + 1] = step_np(xs[t], u, coef, dt, u_max)
    return xs


# ---------------------------------------------------------------- casadi
def drift_casadi(state, coef):
    """Symbolic f(x) for a CasADi 2-vector state and a 6-vector of coefficients."""
    import casadi as ca

    fx, fy = _field(state[0], state[1], coef, ca.tanh, ca.sin)
    return ca.vertcat(fx, fy)


def step_casadi(state, control, coef, dt: float):
    """Symbolic Euler step; the caller bounds the control (the NLP has box bounds)."""
    return state + dt * (control + drift_casadi(state, coef))


# ---------------------------------------------------------------- torch
def drift_torch(states, coef):
    """Differentiable f(x) for states (..., 2) and coefficients (..., 6)."""
    import torch

    c = torch.movedim(coef, -1, 0)
    fx, fy = _field(states[..., 0], states[..., 1], c, torch.tanh, torch.sin)
    return torch.stack([fx, fy], dim=-1)


def step_torch(states, controls, coef, dt: float, u_max: float):
    """Differentiable Euler step; clamp keeps the gradient inside the bounds."""
    import torch

    u = torch.clamp(controls, -u_max, u_max)
    return states + dt * (u + drift_torch(states, coef))
