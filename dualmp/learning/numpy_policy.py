"""The S1 network's eval-mode forward pass in numpy: what run-time S1 calls.

At batch one, eager torch spends most of an S1 query in per-call overhead (its
``conv1d`` alone costs ~0.1 ms a call here), and so does numpy called layer by
layer: each call costs about a microsecond whatever its size, and the plain
expressions take some forty of them.  Here a query is 28 calls into buffers
allocated once per batch size:

- each convolution is one float32 matrix product over a shifted copy of its
  input (im2col) whose last column is 1, so the bias is a row of the weight;
- the average pooling is one product with the vector (1/L, …, 1/L);
- the dynamics and goal inputs, normalised as in torch, share one product with
  a block-diagonal weight;
- the situation code is constant per scenario, so its share of the first head
  layer (φ_s W₁ₛ + b₁) is computed once per scenario (``situation_bias``);
- the de-normalisation of Δu is folded into the last layer's weight and bias.

The outputs equal ``S1Policy.delta_u(S1Policy.forward(...))`` in eval mode to
float32 rounding (tests/test_numpy_policy.py: 1e-6 on random states and at
every query of a rollout); the folds change only the order of float32 sums.
Any batch size works: the MC and best-of-K rollouts may query several windows
in one pass.

The weights come from the checkpoint's state dict (numpy arrays from
``checkpoint.read_checkpoint``, or torch tensors converted with ``.numpy()``).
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


def _with_bias(w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The weight (in, out) with the bias as its last row: the product of [x, 1] with it is x w + b."""
    return np.ascontiguousarray(np.vstack([w, b[None]]), dtype=np.float32)


class NumpyPolicy:
    """π_θ in numpy: ``delta_u(ctx, dyn, goal, situation_bias(sit))`` → de-normalised local-frame Δu (B, 2)."""

    def __init__(self, state_dict: Mapping[str, object], cfg: ModelConfig | None = None) -> None:
        self.cfg = cfg = cfg or ModelConfig()
        if cfg.kernel % 2 != 1:
            raise ValueError(f"kernel must be odd (same-length convolutions), got {cfg.kernel}")
        sd = {k: _array(v) for k, v in state_dict.items()}
        missing = [f"{n}.{p}" for n in _LAYERS for p in ("weight", "bias") if f"{n}.{p}" not in sd]
        missing += [k for k in NORM_KEYS if k not in sd]
        if missing:
            raise ValueError(f"the S1 state dict lacks {', '.join(missing)}")
        k, L = cfg.kernel, cfg.context_len
        # conv weight (out, in, k) -> im2col matrix (k * in + 1, out): row j * in + c applies to
        # x[t + j - k//2, c], the last row is the bias
        self._conv = []
        for n in ("conv1", "conv2", "conv3"):
            w = sd[f"{n}.weight"]
            self._conv.append(_with_bias(w.transpose(2, 1, 0).reshape(k * w.shape[1], -1), sd[f"{n}.bias"]))
        lin = {n: (sd[f"{n}.weight"].T, sd[f"{n}.bias"]) for n in _LAYERS[3:]}
        # normalisation of the window folded into scale and shift: (x - mean) / std = x * (1 / std) - mean / std
        self._ctx_scale = 1.0 / sd["ctx_std"].reshape(L, 2)
        self._ctx_shift = -sd["ctx_mean"].reshape(L, 2) * self._ctx_scale
        self._avg = np.full(L, 1.0 / L, dtype=np.float32)
        # dynamics and goal: normalised as in torch, then one block-diagonal product (bias last)
        (wd, bd), (wg, bg) = lin["dyn"], lin["goal"]
        D, G, Wd, Wg = wd.shape[0], wg.shape[0], wd.shape[1], wg.shape[1]
        wdg = np.zeros((D + G, Wd + Wg), dtype=np.float32)
        wdg[:D, :Wd], wdg[D:, Wd:] = wd, wg
        self._dg = _with_bias(wdg, np.concatenate([bd, bg]))
        self._dg_mean = np.concatenate([sd["dyn_mean"], sd["goal_mean"]])
        self._dg_std = np.concatenate([sd["dyn_std"], sd["goal_std"]])
        # head 1's input is [conv, situation, dynamics, goal]; the situation rows go to situation_bias
        w1, b1 = lin["head1"]
        c3, S = self._conv[2].shape[1], lin["sit"][0].shape[1]
        self._head1 = np.ascontiguousarray(np.vstack([w1[:c3], w1[c3 + S:]]))
        self._sit = (np.ascontiguousarray(lin["sit"][0]), lin["sit"][1], np.ascontiguousarray(w1[c3:c3 + S]), b1)
        self._head2 = _with_bias(*lin["head2"])
        # Δu = (z w3 + b3) * std + mean, folded (in float64, then rounded once)
        w3, b3 = (a.astype(np.float64) for a in lin["head3"])
        std, mean = sd["du_std"].astype(np.float64), sd["du_mean"].astype(np.float64)
        self._head3 = _with_bias(w3 * std, b3 * std + mean)
        self._sizes = (D, G, c3, Wd + Wg, cfg.hidden)
        self._bufs: dict[int, tuple] = {}

    @classmethod
    def from_checkpoint(cls, ckpt: Mapping) -> "NumpyPolicy":
        """From a checkpoint dict (``checkpoint.read_checkpoint`` or ``train.load_checkpoint``)."""
        return cls(ckpt["state_dict"], ModelConfig.from_dict(ckpt["model_config"]))

    def situation_bias(self, sit: np.ndarray) -> np.ndarray:
        """φ_s(s) W₁ₛ + b₁ (B, hidden): the situation grid's share of the first head layer,
        constant per scenario, so computed once per scenario instead of at every query."""
        ws, bs, w1s, b1 = self._sit
        code = np.maximum(np.asarray(sit, dtype=np.float32).reshape(-1, ws.shape[0]) @ ws + bs, 0.0)
        return code @ w1s + b1

    def _buffers(self, B: int) -> tuple:
        """Per batch size, allocated once: the im2col inputs (B, L, k·C_in + 1) with their last
        column 1 and their copy plans (the centre block x[t] and the shifted copies (dst, src)),
        the last convolution's output, the head input, the normalised dynamics and goal with a
        last column 1, the hidden layers (a last column 1) and the output.  The zero padding rows
        of the im2col inputs are never written, so they stay zero."""
        bufs = self._bufs.get(B)
        if bufs is None:
            cfg = self.cfg
            L, k = cfg.context_len, cfg.kernel
            half = k // 2
            D, G, c3, wdg, hidden = self._sizes
            f32 = np.float32
            cols, plans = [], []
            for w in self._conv:
                col = np.zeros((B, L, w.shape[0]), dtype=f32)
                col[:, :, -1] = 1.0
                c = (w.shape[0] - 1) // k
                centre = col[:, :, half * c:(half + 1) * c]
                shifts = []
                for j in range(k):  # column block j holds x[t + j - half]
                    s = j - half
                    if s < 0:
                        shifts.append((col[:, -s:, j * c:(j + 1) * c], centre[:, :L + s]))
                    elif s > 0:
                        shifts.append((col[:, :L - s, j * c:(j + 1) * c], centre[:, s:]))
                cols.append(col)
                plans.append((centre, shifts))
            # the products' outputs (B·L, C_out), contiguous: np.dot on the 2-D views of the im2col
            # inputs (about half a 3-D matmul's per-call cost at these sizes)
            ys = [np.empty((B * L, w.shape[1]), dtype=f32) for w in self._conv]
            h = np.empty((B, c3 + wdg), dtype=f32)
            dg = np.ones((B, D + G + 1), dtype=f32)
            z1, z2 = np.ones((B, hidden + 1), dtype=f32), np.ones((B, hidden + 1), dtype=f32)
            y3 = ys[-1].reshape(B, L, c3)
            bufs = ([c.reshape(B * L, -1) for c in cols], plans, ys, y3, h, h[:, :c3], h[:, c3:], dg, dg[:, :D], dg[:, D:D + G], dg[:, :D + G],
                    z1, z1[:, :hidden], z2, z2[:, :hidden], np.empty((B, 2), dtype=f32))
            self._bufs[B] = bufs
        return bufs

    def delta_u(self, ctx: np.ndarray, dyn: np.ndarray, goal: np.ndarray, sit_bias: np.ndarray) -> np.ndarray:
        """Δu (B, 2) for ctx (B, L, 2), dyn (B, dyn_dim), goal (B, 2) and ``situation_bias``
        (1 or B, hidden), the inputs cast to float32; a new array (the buffers are reused)."""
        ctx = np.asarray(ctx, dtype=np.float32)
        B = ctx.shape[0]
        cols, plans, ys, y3, h, h_conv, h_dg, dg, dg_dyn, dg_goal, dg_in, z1, z1_in, z2, z2_in, out = (
            self._bufs.get(B) or self._buffers(B))
        maximum, matmul, copyto = np.maximum, np.matmul, np.copyto
        centre = plans[0][0]
        np.multiply(ctx, self._ctx_scale, out=centre)
        np.add(centre, self._ctx_shift, out=centre)
        for i, (w, col, y) in enumerate(zip(self._conv, cols, ys)):
            for dst, src in plans[i][1]:
                copyto(dst, src)
            np.dot(col, w, out=y)
            # the ReLU lands in the next im2col input's centre block (the last: in place)
            maximum(y.reshape(centre.shape[0], centre.shape[1], -1), 0.0,
                    out=plans[i + 1][0] if i + 1 < len(plans) else y3)
        matmul(self._avg, y3, out=h_conv)  # the average pooling
        copyto(dg_dyn, dyn)
        copyto(dg_goal, goal)
        np.subtract(dg_in, self._dg_mean, out=dg_in)
        np.true_divide(dg_in, self._dg_std, out=dg_in)
        matmul(dg, self._dg, out=h_dg)
        maximum(h_dg, 0.0, out=h_dg)
        matmul(h, self._head1, out=z1_in)
        np.add(z1_in, sit_bias, out=z1_in)
        maximum(z1_in, 0.0, out=z1_in)
        matmul(z1, self._head2, out=z2_in)
        maximum(z2_in, 0.0, out=z2_in)
        matmul(z2, self._head3, out=out)
        return out.copy()
