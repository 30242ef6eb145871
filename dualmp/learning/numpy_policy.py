"""The S1 network's eval-mode forward pass in numpy: what run-time S1 calls.

At batch one, eager torch spends most of an S1 query in per-call overhead (its
``conv1d`` alone costs ~0.1 ms a call here), while the arithmetic (three k = 3
convolutions over a 20-step window and a 448-256-256-2 MLP, ~3.4 MFLOP) is a
few tens of microseconds.  Here each convolution is one float32 matrix product
over a shifted copy of its input (im2col), written into buffers allocated once
per batch size, so a query is a dozen numpy calls.  Any batch size works: the
MC and best-of-K rollouts query several windows in one pass.

The weights come from the checkpoint's state dict (numpy arrays from
``checkpoint.read_checkpoint``, or torch tensors converted with ``.numpy()``);
the outputs equal ``S1Policy.delta_u(S1Policy.forward(...))`` in eval mode to
float32 rounding (tests/test_numpy_policy.py: 1e-6 on random states).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from .architecture import NORM_KEYS, ModelConfig

_LAYERS = ("conv1", "conv2", "conv3", "sit", "dyn", "goal", "head1", "head2", "head3")


def _array(v) -> np.ndarray:
    """A float32 array from a numpy array or a (CPU) torch tensor, without importing torch."""
    if hasattr(v, "detach"):
        v = v.detach().cpu().numpy()
    return np.ascontiguousarray(v, dtype=np.float32)


class NumpyPolicy:
    """π_θ in numpy: ``delta_u(ctx, dyn, goal, sit_code)`` → de-normalised local-frame Δu (B, 2)."""

    def __init__(self, state_dict: Mapping[str, object], cfg: ModelConfig | None = None) -> None:
        self.cfg = cfg = cfg or ModelConfig()
        if cfg.kernel % 2 != 1:
            raise ValueError(f"kernel must be odd (same-length convolutions), got {cfg.kernel}")
        sd = {k: _array(v) for k, v in state_dict.items()}
        missing = [f"{n}.{p}" for n in _LAYERS for p in ("weight", "bias") if f"{n}.{p}" not in sd]
        missing += [k for k in NORM_KEYS if k not in sd]
        if missing:
            raise ValueError(f"the S1 state dict lacks {', '.join(missing)}")
        k = cfg.kernel
        # conv weight (out, in, k) -> im2col matrix (k * in, out): row j * in + c applies to x[t + j - k//2, c]
        self._conv = [(np.ascontiguousarray(sd[f"{n}.weight"].transpose(2, 1, 0).reshape(k * sd[f"{n}.weight"].shape[1], -1)),
                       sd[f"{n}.bias"]) for n in ("conv1", "conv2", "conv3")]
        self._lin = {n: (np.ascontiguousarray(sd[f"{n}.weight"].T), sd[f"{n}.bias"]) for n in _LAYERS[3:]}
        L = cfg.context_len
        # normalisation folded into scale and shift: (x - mean) / std = x * (1 / std) - mean / std
        self._ctx_scale = 1.0 / sd["ctx_std"].reshape(L, 2)
        self._ctx_shift = -sd["ctx_mean"].reshape(L, 2) * self._ctx_scale
        self._dyn_mean, self._dyn_std = sd["dyn_mean"], sd["dyn_std"]
        self._goal_mean, self._goal_std = sd["goal_mean"], sd["goal_std"]
        self._du_mean, self._du_std = sd["du_mean"], sd["du_std"]
        self._bufs: dict[int, list[np.ndarray]] = {}

    @classmethod
    def from_checkpoint(cls, ckpt: Mapping) -> "NumpyPolicy":
        """From a checkpoint dict (``checkpoint.read_checkpoint`` or ``train.load_checkpoint``)."""
        return cls(ckpt["state_dict"], ModelConfig.from_dict(ckpt["model_config"]))

    def encode_situation(self, sit: np.ndarray) -> np.ndarray:
        """φ_s(s) (B, sit_width): constant per scenario, computed once per query."""
        w, b = self._lin["sit"]
        return np.maximum(np.asarray(sit, dtype=np.float32).reshape(-1, w.shape[0]) @ w + b, 0.0)

    def _buffers(self, B: int) -> list[np.ndarray]:
        """Per batch size: the three im2col inputs (B, L, k·C_in) and the head input (B, head_in).
        The zero padding rows of the im2col inputs are never written, so they stay zero."""
        bufs = self._bufs.get(B)
        if bufs is None:
            L = self.cfg.context_len
            bufs = [np.zeros((B, L, w.shape[0]), dtype=np.float32) for w, _ in self._conv]
            bufs.append(np.empty((B, self.cfg.head_in), dtype=np.float32))
            self._bufs[B] = bufs
        return bufs

    def delta_u(self, ctx: np.ndarray, dyn: np.ndarray, goal: np.ndarray, sit_code: np.ndarray) -> np.ndarray:
        """Δu (B, 2) for ctx (B, L, 2), dyn (B, dyn_dim), goal (B, 2), sit_code (1 or B, sit_width)."""
        B = ctx.shape[0]
        L, k = self.cfg.context_len, self.cfg.kernel
        half = k // 2
        cols = self._buffers(B)
        x = ctx * self._ctx_scale + self._ctx_shift  # (B, L, 2) float32
        for (w, b), col in zip(self._conv, cols):
            c = x.shape[2]
            for j in range(k):  # column block j holds x[t + j - half]
                s = j - half
                if s < 0:
                    col[:, -s:, j * c:(j + 1) * c] = x[:, :L + s]
                elif s > 0:
                    col[:, :L - s, j * c:(j + 1) * c] = x[:, s:]
                else:
                    col[:, :, j * c:(j + 1) * c] = x
            x = col @ w
            x += b
            np.maximum(x, 0.0, out=x)
        h = cols[3]
        c3 = x.shape[2]
        np.mean(x, axis=1, out=h[:, :c3])
        ws, _ = self._lin["sit"]
        o = c3 + ws.shape[1]
        h[:, c3:o] = sit_code
        for name, mean, std in (("dyn", self._dyn_mean, self._dyn_std), ("goal", self._goal_mean, self._goal_std)):
            w, b = self._lin[name]
            v = (np.asarray(dyn if name == "dyn" else goal, dtype=np.float32) - mean) / std
            np.maximum(v @ w + b, 0.0, out=h[:, o:o + w.shape[1]])
            o += w.shape[1]
        w1, b1 = self._lin["head1"]
        w2, b2 = self._lin["head2"]
        w3, b3 = self._lin["head3"]
        z = np.maximum(h @ w1 + b1, 0.0)
        z = np.maximum(z @ w2 + b2, 0.0)
        return (z @ w3 + b3) * self._du_std + self._du_mean
