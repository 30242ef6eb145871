"""The System-1 network (paper §Neural S1, Appendix Table "S1 model parameters").

    context (B, 20, 2) ─ Conv1d 2→64→128→128 (k=3, pad 1, ReLU) ─ adaptive avg pool ─ 128
    situation (B, 625) ─ Linear → 128, ReLU ────────────────────────────────────────── 128
    dynamics (B, 13)   ─ Linear → 128, ReLU ────────────────────────────────────────── 128
    goal (B, 2)        ─ Linear → 64,  ReLU ──────────────────────────────────────────  64
    concat (448) ─ Linear 448→256, ReLU, Dropout 0.05 ─ 256→256, ReLU, Dropout 0.05 ─ 256→2

The head's input width is the sum of the four encoder widths,
128 + 128 + 128 + 64 = 448.  The paper's table says 320, which is that sum with
one of the 128-wide encoders left out (128 + 128 + 64); with all four inputs
concatenated as the paper's h_t = [φ_c, φ_s, φ_d, φ_g] states, 320 does not add up.

Inputs are raw features (``features.compute_features``); the network normalises
them with statistics stored as buffers (so they travel in the state dict) and
outputs a *normalised* control change Δu in the local frame; ``delta_u``
de-normalises it.  The caller adds it (rotated to the world frame) to the
previous control (docs/spec.md §S1 policy).

This module trains; run-time S1 runs the same weights through the numpy
forward pass of ``numpy_policy`` (no torch import, a fraction of eager
torch's per-call overhead at batch one).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .architecture import NORM_KEYS, ModelConfig


class S1Policy(nn.Module):
    """π_θ(c_t, s, d_t, g_t) → normalised local-frame Δu."""

    def __init__(self, cfg: ModelConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ModelConfig()
        c1, c2, c3 = cfg.conv_channels
        k = cfg.kernel
        self.conv1 = nn.Conv1d(2, c1, k, padding=k // 2)
        self.conv2 = nn.Conv1d(c1, c2, k, padding=k // 2)
        self.conv3 = nn.Conv1d(c2, c3, k, padding=k // 2)
        self.sit = nn.Linear(cfg.grid_n * cfg.grid_n, cfg.sit_width)
        self.dyn = nn.Linear(cfg.dyn_dim, cfg.dyn_width)
        self.goal = nn.Linear(cfg.goal_dim, cfg.goal_width)
        self.head1 = nn.Linear(cfg.head_in, cfg.hidden)
        self.head2 = nn.Linear(cfg.hidden, cfg.hidden)
        self.head3 = nn.Linear(cfg.hidden, 2)
        L = cfg.context_len
        for name, shape, fill in (
            ("ctx_mean", (L, 2), 0.0), ("ctx_std", (L, 2), 1.0),
            ("dyn_mean", (cfg.dyn_dim,), 0.0), ("dyn_std", (cfg.dyn_dim,), 1.0),
            ("goal_mean", (cfg.goal_dim,), 0.0), ("goal_std", (cfg.goal_dim,), 1.0),
            ("du_mean", (2,), 0.0), ("du_std", (2,), 1.0),
        ):
            self.register_buffer(name, torch.full(shape, fill))

    # ------------------------------------------------------------ normalisation
    def set_normalisation(self, stats: dict[str, torch.Tensor]) -> None:
        for k in NORM_KEYS:
            getattr(self, k).copy_(torch.as_tensor(stats[k], dtype=torch.float32))

    def normalisation(self) -> dict[str, torch.Tensor]:
        return {k: getattr(self, k).detach().clone() for k in NORM_KEYS}

    # ------------------------------------------------------------ forward
    def encode_situation(self, sit: torch.Tensor) -> torch.Tensor:
        """φ_s(s): constant per scenario, so run-time code computes it once."""
        return F.relu(F.linear(sit, self.sit.weight, self.sit.bias))

    def forward(self, ctx: torch.Tensor, sit: torch.Tensor | None, dyn: torch.Tensor, goal: torch.Tensor,
                sit_code: torch.Tensor | None = None) -> torch.Tensor:
        """Normalised Δu (B, 2) in the local frame; pass ``sit_code`` to skip φ_s."""
        x = ((ctx - self.ctx_mean) / self.ctx_std).transpose(1, 2)
        x = F.relu(F.conv1d(x, self.conv1.weight, self.conv1.bias, padding=self.conv1.padding))
        x = F.relu(F.conv1d(x, self.conv2.weight, self.conv2.bias, padding=self.conv2.padding))
        x = F.relu(F.conv1d(x, self.conv3.weight, self.conv3.bias, padding=self.conv3.padding))
        x = x.mean(dim=-1)  # adaptive average pooling to length 1
        s = self.encode_situation(sit) if sit_code is None else sit_code
        if s.shape[0] != x.shape[0]:
            s = s.expand(x.shape[0], -1)
        d = F.relu(F.linear((dyn - self.dyn_mean) / self.dyn_std, self.dyn.weight, self.dyn.bias))
        g = F.relu(F.linear((goal - self.goal_mean) / self.goal_std, self.goal.weight, self.goal.bias))
        h = torch.cat([x, s, d, g], dim=1)
        p, tr = self.cfg.dropout, self.training
        h = F.dropout(F.relu(F.linear(h, self.head1.weight, self.head1.bias)), p, tr)
        h = F.dropout(F.relu(F.linear(h, self.head2.weight, self.head2.bias)), p, tr)
        return F.linear(h, self.head3.weight, self.head3.bias)

    def delta_u(self, out: torch.Tensor) -> torch.Tensor:
        """De-normalise the network output to a local-frame control change."""
        return out * self.du_std + self.du_mean
