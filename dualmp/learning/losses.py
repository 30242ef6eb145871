"""The S1 training objective (paper §Neural S1, docs/spec.md §S1 policy).

    L = λ_u ℓ_u + λ_x ℓ_x + λ_dir ℓ_dir + λ_spd ℓ_spd + λ_prog ℓ_prog        (every batch)
      + λ_roll ℓ_roll + λ_smo ℓ_smo + λ_obs ℓ_obs          (8-step rollout, every 8th batch)

Scales (the paper gives none; ours make every term dimensionless and O(1)):

* ℓ_u: Huber (δ = 1) between the predicted and the expert normalised Δu.
* ℓ_x: squared one-step position error under the true dynamics, in units of
  the largest per-axis step s = dt·u_max.
* ℓ_dir: 1 − cos between predicted and expert displacements (rows where the
  expert moved less than 1e-6 m are skipped).
* ℓ_spd: squared difference of step lengths, in units of s.
* ℓ_prog: hinge on insufficient progress, max(0, κ·p* − p̂)/s with p the
  reduction of the straight-line goal distance in one step and κ = 0.9.
* ℓ_roll: squared position error along the policy's own H-step rollout
  against the expert states, in units of s.
* ℓ_smo: squared control change per step along the rollout (the first one
  relative to the expert's previous control), in units of u_max.
* ℓ_obs: squared hinge max(0, m − (d − r))/m on the gap between the robot disc
  and the nearest rectangle, m = 0.2 m (the CBF margin of docs/spec.md §CBF).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from ..dynamics import step_torch
from .features import compute_features, to_world
from .model import S1Policy

TERMS = ("u", "x", "dir", "spd", "prog", "roll", "smo", "obs")
SUPERVISED_TERMS = TERMS[:5]
ROLLOUT_TERMS = TERMS[5:]
DEFAULT_WEIGHTS = {"u": 1.0, "x": 1.0, "dir": 0.25, "spd": 0.25, "prog": 0.5, "roll": 0.5, "smo": 0.10, "obs": 0.25}


def weighted_sum(terms: dict[str, torch.Tensor], weights: dict[str, float]) -> torch.Tensor:
    return sum(float(weights.get(k, 0.0)) * v for k, v in terms.items())


def apply_policy(model: S1Policy, out: torch.Tensor, heading: torch.Tensor, u_prev: torch.Tensor) -> torch.Tensor:
    """World-frame control from the network output: previous control + Δu."""
    return u_prev + to_world(model.delta_u(out), heading)


def supervised_terms(
    out: torch.Tensor, target: torch.Tensor, x: torch.Tensor, x_pred: torch.Tensor, x_exp: torch.Tensor,
    goal: torch.Tensor, step_scale: torch.Tensor, huber_delta: float = 1.0, progress_fraction: float = 0.9,
) -> dict[str, torch.Tensor]:
    """ℓ_u … ℓ_prog for one batch; step_scale (B, 1) = dt·u_max per row."""
    d_pred, d_exp = x_pred - x, x_exp - x
    l_u = F.huber_loss(out, target, delta=huber_delta)
    l_x = (((x_pred - x_exp) / step_scale) ** 2).sum(-1).mean()
    n_exp = torch.linalg.vector_norm(d_exp, dim=-1)
    n_pred = torch.sqrt((d_pred ** 2).sum(-1) + 1e-12)
    moving = (n_exp > 1e-6).float()
    cos = (d_pred * d_exp).sum(-1) / (n_pred * n_exp.clamp_min(1e-6))
    l_dir = ((1.0 - cos) * moving).sum() / moving.sum().clamp_min(1.0)
    s = step_scale[:, 0]
    l_spd = (((n_pred - n_exp) / s) ** 2).mean()
    dist0 = torch.linalg.vector_norm(goal - x, dim=-1)
    p_exp = dist0 - torch.linalg.vector_norm(goal - x_exp, dim=-1)
    p_pred = dist0 - torch.sqrt(((goal - x_pred) ** 2).sum(-1) + 1e-12)
    l_prog = (F.relu(progress_fraction * p_exp - p_pred) / s).mean()
    return {"u": l_u, "x": l_x, "dir": l_dir, "spd": l_spd, "prog": l_prog}


def rect_signed_distance(points: torch.Tensor, rects: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Signed distance (B, K) from points (B, K, 2) to the nearest valid rectangle of
    rects (B, M, 4) (invalid padding ignored; +1e6 when a row has none)."""
    c = 0.5 * (rects[..., :2] + rects[..., 2:])  # (B, M, 2)
    h = 0.5 * (rects[..., 2:] - rects[..., :2])
    q = (points[:, :, None, :] - c[:, None]).abs() - h[:, None]  # (B, K, M, 2)
    outside = torch.sqrt((q.clamp_min(0.0) ** 2).sum(-1) + 1e-12)
    inside = q.max(dim=-1).values.clamp_max(0.0)
    d = outside + inside
    d = torch.where(valid[:, None, :], d, torch.full_like(d, 1e6))
    if d.shape[-1] == 0:
        return torch.full(points.shape[:2], 1e6, dtype=points.dtype)
    return d.min(dim=-1).values


def policy_rollout(
    model: S1Policy, hist: torch.Tensor, u_prev: torch.Tensor, goal: torch.Tensor, coef: torch.Tensor,
    static: torch.Tensor, sit: torch.Tensor, dt: torch.Tensor, u_max: torch.Tensor, horizon: int, hold: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable closed-loop rollout of the policy (no safety filter, as the
    authors' 'policy' mode): the network is queried every ``hold`` steps and its
    action held, as at run time.  Returns states (B, H, 2) and controls (B, H, 2)."""
    xs, us = [], []
    x = hist[:, -1]
    u = u_prev
    sit_code = model.encode_situation(sit)
    for k in range(horizon):
        if k % hold == 0:
            f = compute_features(hist, goal, coef, static)
            out = model(f.ctx, None, f.dyn, f.goal, sit_code=sit_code)
            u = torch.maximum(torch.minimum(apply_policy(model, out, f.heading, u), u_max), -u_max)
        x = step_torch(x, u, coef, dt, u_max)
        hist = torch.cat([hist[:, 1:], x[:, None]], dim=1)
        xs.append(x)
        us.append(u)
    return torch.stack(xs, 1), torch.stack(us, 1)


def rollout_terms(
    xs: torch.Tensor, us: torch.Tensor, xs_exp: torch.Tensor, u_prev: torch.Tensor, rects: torch.Tensor,
    valid: torch.Tensor, body_radius: torch.Tensor, step_scale: torch.Tensor, u_max: torch.Tensor,
    obs_margin: float = 0.2,
) -> dict[str, torch.Tensor]:
    """ℓ_roll, ℓ_smo, ℓ_obs on a rollout; per-row tensors are (B, 1)."""
    l_roll = (((xs - xs_exp) / step_scale[:, None]) ** 2).sum(-1).mean()
    u_all = torch.cat([u_prev[:, None], us], 1)
    l_smo = ((torch.diff(u_all, dim=1) / u_max[:, None]) ** 2).sum(-1).mean()
    gap = rect_signed_distance(xs, rects, valid) - body_radius
    l_obs = ((F.relu(obs_margin - gap) / obs_margin) ** 2).mean()
    return {"roll": l_roll, "smo": l_smo, "obs": l_obs}
