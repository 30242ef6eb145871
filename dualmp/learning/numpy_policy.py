"""The S1 network's eval-mode forward pass in numpy: what run-time S1 calls.

At batch one, eager torch spends most of an S1 query in per-call overhead (its
``conv1d`` alone costs ~0.1 ms a call here), and so does numpy called layer by
layer: each call costs one to two microseconds whatever its size, and the plain
expressions take some forty of them.  Here a query is 18 calls into buffers
allocated once per batch size, of which two products (the second and third
convolutions, ~1.5 M multiply-adds) are most of the arithmetic:

- the caller writes the inputs straight into the buffers (``inputs``, the views
  ``features.WindowFeatures`` fills), so nothing is copied in;
- the first convolution is one dense product over the flattened window, with the
  window's normalisation folded into its weight and bias (the window is 20
  positions of 2 coordinates: a 41 x 1280 weight);
- the other convolutions are each one float32 product over a shifted copy of
  its input (im2col) whose last column is 1, so the bias is a row of the weight;
- the average pooling is one product with the vector (1/L, ..., 1/L);
- the dynamics and goal inputs share one product with a block-diagonal weight
  that has their normalisation folded in;
- the situation code is constant per scenario, so its share of the first head
  layer (phi_s W1s + b1, ``situation_bias``) is computed once per scenario and
  becomes that layer's bias row;
- the de-normalisation of du is folded into the last layer's weight and bias.

The folds are computed in float64 and rounded once; they change only the order
and the rounding of float32 sums: the outputs equal
``S1Policy.delta_u(S1Policy.forward(...))`` in eval mode to 1e-6
(tests/test_numpy_policy.py, on random states and at every query of a
rollout).  Any batch size works: the MC and best-of-K rollouts may query
several windows in one pass.

The weights come from the checkpoint's state dict (numpy arrays from
``checkpoint.read_checkpoint``, or torch tensors converted with ``.numpy()``).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from .architecture import ModelConfig, layer_shapes

_LINEAR = ("sit", "dyn", "goal", "head1", "head2", "head3")


def _array(v) -> np.ndarray:
    """A float32 array from a numpy array or a (CPU) torch tensor, without importing torch."""
    if hasattr(v, "detach"):
        v = v.detach().cpu().numpy()
    return np.ascontiguousarray(v, dtype=np.float32)


def _with_bias(w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The weight (in, out) with the bias as its last row: the product of [x, 1] with it is x w + b."""
    return np.ascontiguousarray(np.vstack([w, b[None]]), dtype=np.float32)


class NumpyPolicy:
    """pi_theta in numpy: ``delta_u(ctx, dyn, goal, situation_bias(sit))`` -> de-normalised local-frame du (B, 2).

    A caller querying often writes the inputs into ``inputs(B)`` and calls ``run``
    (no copies in or out); ``delta_u`` is the same pass on given arrays."""

    def __init__(self, state_dict: Mapping[str, object], cfg: ModelConfig | None = None) -> None:
        self.cfg = cfg = cfg or ModelConfig()
        if cfg.kernel % 2 != 1:
            raise ValueError(f"kernel must be odd (same-length convolutions), got {cfg.kernel}")
        sd = {k: _array(v) for k, v in state_dict.items()}
        shapes = layer_shapes(cfg)
        missing = [k for k in shapes if k not in sd]
        if missing:
            raise ValueError(f"the S1 state dict lacks {', '.join(missing)}")
        wrong = [f"{k} {tuple(sd[k].shape)} (the model config wants {want})"
                 for k, want in shapes.items() if tuple(sd[k].shape) != want]
        if wrong:
            more = f"; and {len(wrong) - 3} more" if len(wrong) > 3 else ""
            raise ValueError(f"the S1 weights do not fit the checkpoint's model config: {'; '.join(wrong[:3])}{more}")
        k, L = cfg.kernel, cfg.context_len
        f64 = np.float64
        self._conv1 = _dense_conv(sd["conv1.weight"].astype(f64), sd["conv1.bias"].astype(f64),
                                  1.0 / sd["ctx_std"].astype(f64).reshape(L, -1),
                                  sd["ctx_mean"].astype(f64).reshape(L, -1))
        # conv weight (out, in, k) -> im2col matrix (k * in + 1, out): row j * in + c applies to
        # x[t + j - k//2, c], the last row is the bias
        self._conv = []
        for n in ("conv2", "conv3"):
            w = sd[f"{n}.weight"]
            self._conv.append(_with_bias(w.transpose(2, 1, 0).reshape(k * w.shape[1], -1), sd[f"{n}.bias"]))
        lin = {n: (sd[f"{n}.weight"].T.astype(f64), sd[f"{n}.bias"].astype(f64)) for n in _LINEAR}
        self._avg = np.full(L, 1.0 / L, dtype=np.float32)
        # dynamics and goal: one block-diagonal product, (x - mean) / std folded into it
        (wd, bd), (wg, bg) = lin["dyn"], lin["goal"]
        D, G, Wd, Wg = wd.shape[0], wg.shape[0], wd.shape[1], wg.shape[1]
        wdg = np.zeros((D + G, Wd + Wg))
        wdg[:D, :Wd], wdg[D:, Wd:] = wd, wg
        mean = np.concatenate([sd["dyn_mean"], sd["goal_mean"]]).astype(f64)
        std = np.concatenate([sd["dyn_std"], sd["goal_std"]]).astype(f64)
        wdg /= std[:, None]
        self._dg = _with_bias(wdg, np.concatenate([bd, bg]) - mean @ wdg)
        # head 1's input is [conv, dynamics, goal, 1]: the situation rows go to situation_bias,
        # whose result is the last (bias) row, set per scenario (``run``)
        w1, b1 = lin["head1"]
        c3, S = self._conv[-1].shape[1], lin["sit"][0].shape[1]
        self._head1 = _with_bias(np.vstack([w1[:c3], w1[c3 + S:]]), np.zeros(w1.shape[1]))
        self._sit_bias: np.ndarray | None = None  # the situation_bias array in the bias row
        self._sit = tuple(np.ascontiguousarray(a, dtype=np.float32) for a in (lin["sit"][0], lin["sit"][1],
                                                                             w1[c3:c3 + S], b1))
        self._head2 = _with_bias(*lin["head2"])
        # du = (z w3 + b3) * std + mean, folded
        w3, b3 = lin["head3"]
        std, mean = sd["du_std"].astype(f64), sd["du_mean"].astype(f64)
        self._head3 = _with_bias(w3 * std, b3 * std + mean)
        self._sizes = (D, G, cfg.conv_channels[0], c3, Wd + Wg, cfg.hidden)
        self._bufs: dict[int, tuple] = {}

    @classmethod
    def from_checkpoint(cls, ckpt: Mapping) -> "NumpyPolicy":
        """From a checkpoint dict (``checkpoint.read_checkpoint`` or ``train.load_checkpoint``)."""
        return cls(ckpt["state_dict"], ModelConfig.from_dict(ckpt["model_config"]))

    def situation_bias(self, sit: np.ndarray) -> np.ndarray:
        """phi_s(s) W1s + b1 (B, hidden): the situation grid's share of the first head layer,
        constant per scenario, so computed once per scenario instead of at every query.
        ``run`` reads an array it has seen before by identity: do not change one in place."""
        ws, bs, w1s, b1 = self._sit
        code = np.maximum(np.asarray(sit, dtype=np.float32).reshape(-1, ws.shape[0]) @ ws + bs, 0.0)
        return code @ w1s + b1

    def _buffers(self, B: int) -> tuple:
        """Per batch size, allocated once: the flattened window (B, 2L + 1) and the dynamics
        and goal (B, D + G + 1), each with a last column 1 (the inputs); the first
        convolution's output; the im2col inputs of the others (B, L, k*C_in + 1) with their
        last column 1 and their copy plans (the centre block x[t] and the shifted copies
        (dst, src)); the last convolution's output; the head input [conv, dynamics, goal, 1];
        the hidden layers (a last column 1) and the output.  The zero padding rows of the
        im2col inputs are never written, so they stay zero."""
        bufs = self._bufs.get(B)
        if bufs is None:
            cfg = self.cfg
            L, k = cfg.context_len, cfg.kernel
            half = k // 2
            D, G, c1, c3, wdg, hidden = self._sizes
            f32 = np.float32
            win = np.ones((B, self._conv1.shape[0]), dtype=f32)
            dg = np.ones((B, D + G + 1), dtype=f32)
            y1 = np.empty((B, self._conv1.shape[1]), dtype=f32)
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
            # the products' outputs (B*L, C_out), contiguous: np.dot on the 2-D views of the im2col
            # inputs (about half a 3-D matmul's per-call cost at these sizes)
            ys = [np.empty((B * L, w.shape[1]), dtype=f32) for w in self._conv]
            h = np.ones((B, c3 + wdg + 1), dtype=f32)
            z1, z2 = np.ones((B, hidden + 1), dtype=f32), np.ones((B, hidden + 1), dtype=f32)
            inputs = (win[:, :-1].reshape(B, L, -1), dg[:, :D], dg[:, D:D + G])
            bufs = (inputs, win, y1, y1.reshape(B, L, c1), dg, [c.reshape(B * L, -1) for c in cols], plans, ys,
                    ys[-1].reshape(B, L, c3), h, h[:, :c3], h[:, c3:c3 + wdg], z1, z1[:, :hidden], z2,
                    z2[:, :hidden], np.empty((B, 2), dtype=f32),
                    # the 2-D products: np.dot costs a microsecond less a call than matmul, but
                    # writes only into contiguous outputs (the column slices are, at one row)
                    np.dot if B == 1 else np.matmul)
            self._bufs[B] = bufs
        return bufs

    def inputs(self, B: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The float32 views (ctx (B, L, 2), dyn (B, D), goal (B, G)) that ``run(…, B)`` reads:
        the same arrays at every call, so a caller writes its features into them once per query."""
        return self._buffers(B)[0]

    def run(self, sit_bias: np.ndarray, B: int = 1) -> np.ndarray:
        """du (B, 2) of the inputs written into ``inputs(B)``, with ``situation_bias`` (1 or B
        rows).  The returned array is a buffer the next call of the same B overwrites."""
        (_, win, y1, y1_3d, dg, cols, plans, ys, y3, h, h_conv, h_dg, z1, z1_in, z2, z2_in, out, prod) = (
            self._bufs.get(B) or self._buffers(B))
        maximum, copyto, dot = np.maximum, np.copyto, np.dot
        one_row = sit_bias.shape[0] == 1
        if sit_bias is not self._sit_bias:  # a new scenario: its situation code becomes head 1's bias row
            self._head1[-1] = sit_bias[0] if one_row else 0.0
            self._sit_bias = sit_bias
        dot(win, self._conv1, out=y1)
        maximum(y1_3d, 0.0, out=plans[0][0])  # the ReLU lands in the next im2col input's centre block
        for i, (w, col, y) in enumerate(zip(self._conv, cols, ys)):
            for dst, src in plans[i][1]:
                copyto(dst, src)
            dot(col, w, out=y)
            maximum(y.reshape(B, -1, w.shape[1]), 0.0, out=plans[i + 1][0] if i + 1 < len(plans) else y3)
        np.matmul(self._avg, y3, out=h_conv)  # the average pooling
        prod(dg, self._dg, out=h_dg)
        maximum(h_dg, 0.0, out=h_dg)
        prod(h, self._head1, out=z1_in)
        if not one_row:
            np.add(z1_in, sit_bias, out=z1_in)
        maximum(z1_in, 0.0, out=z1_in)
        prod(z1, self._head2, out=z2_in)
        maximum(z2_in, 0.0, out=z2_in)
        prod(z2, self._head3, out=out)
        return out

    def delta_u(self, ctx: np.ndarray, dyn: np.ndarray, goal: np.ndarray, sit_bias: np.ndarray) -> np.ndarray:
        """du (B, 2) for ctx (B, L, 2), dyn (B, dyn_dim), goal (B, 2) and ``situation_bias``
        (1 or B, hidden), the inputs cast to float32; a new array (the buffers are reused)."""
        ctx = np.asarray(ctx, dtype=np.float32)
        B = ctx.shape[0]
        c, d, g = self.inputs(B)
        np.copyto(c, ctx)
        np.copyto(d, dyn)
        np.copyto(g, goal)
        return self.run(sit_bias, B).copy()


def _dense_conv(w: np.ndarray, b: np.ndarray, scale: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """The first convolution (weight (C_out, C_in, k), zero-padded to the window's length L)
    applied to the normalised window (x - mean) * scale (L, C_in) as one dense product: a
    float32 matrix (L*C_in + 1, L*C_out) taking the flattened window with a last 1 to the
    flattened output (position-major), folded in float64."""
    c_out, c_in, k = w.shape
    L, half = scale.shape[0], k // 2
    dense = np.zeros((L * c_in, L * c_out))
    for t in range(L):
        for j in range(k):
            p = t + j - half
            if 0 <= p < L:
                dense[p * c_in:(p + 1) * c_in, t * c_out:(t + 1) * c_out] = w[:, :, j].T
    bias = np.tile(b, L) - (mean * scale).reshape(-1) @ dense
    return _with_bias(dense * scale.reshape(-1)[:, None], bias)
