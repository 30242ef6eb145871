"""AdamW for S1 training, without torch.optim.

``torch.optim``'s optimizers import ``torch._dynamo`` on their first parameter
group, ``zero_grad`` and ``step`` (about 1.3 CPU-s per process, more than a small
training job's own work).  This class performs torch's single-tensor AdamW
(``torch.optim.adam._single_tensor_adam`` with decoupled weight decay), the one
torch runs for CPU tensors by default (its foreach kernels are for accelerators),
operation by operation, so the parameters it produces are bit-identical to
``torch.optim.AdamW(params, lr, weight_decay=weight_decay)`` with the default
betas, eps, ``amsgrad=False`` and ``maximize=False`` (tests/test_optimizer.py).
"""
from __future__ import annotations

from collections.abc import Iterable

import torch


class AdamW:
    """AdamW on CPU tensors: ``zero_grad`` (gradients set to None) and ``step``.

    A parameter without a gradient at a step is skipped, its moments and step
    count left as they are, as torch does.
    """

    def __init__(self, params: Iterable[torch.Tensor], lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8, weight_decay: float = 1e-2) -> None:
        if not 0.0 <= lr:
            raise ValueError(f"invalid learning rate: {lr}")
        if not 0.0 <= eps:
            raise ValueError(f"invalid epsilon: {eps}")
        if not (0.0 <= betas[0] < 1.0 and 0.0 <= betas[1] < 1.0):
            raise ValueError(f"invalid betas: {betas}")
        if not 0.0 <= weight_decay:
            raise ValueError(f"invalid weight decay: {weight_decay}")
        self.params = list(params)
        if not self.params:
            raise ValueError("AdamW got an empty parameter list")
        if any(torch.is_complex(p) for p in self.params):
            raise ValueError("AdamW takes real parameters only")
        self.lr, self.betas, self.eps, self.weight_decay = lr, tuple(betas), eps, weight_decay
        # per parameter: [step count, first moment, second moment]
        self.state: dict[torch.Tensor, list] = {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Drop the gradients (``set_to_none=False``: zero them in place)."""
        for p in self.params:
            if p.grad is not None:
                if set_to_none:
                    p.grad = None
                else:
                    if p.grad.grad_fn is not None:
                        p.grad.detach_()
                    else:
                        p.grad.requires_grad_(False)
                    p.grad.zero_()

    @torch.no_grad()
    def step(self) -> None:
        """One AdamW update of every parameter that has a gradient."""
        lr, eps, wd = self.lr, self.eps, self.weight_decay
        beta1, beta2 = self.betas
        for param in self.params:
            grad = param.grad
            if grad is None:
                continue
            if grad.is_sparse:
                raise RuntimeError("AdamW does not support sparse gradients")
            st = self.state.get(param)
            if st is None:
                st = self.state[param] = [0, torch.zeros_like(param, memory_format=torch.preserve_format),
                                          torch.zeros_like(param, memory_format=torch.preserve_format)]
            st[0] += 1
            _, exp_avg, exp_avg_sq = st
            if wd != 0:
                param.mul_(1 - lr * wd)
            exp_avg.lerp_(grad, 1 - beta1)
            exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            step = float(st[0])  # torch's float32 count read back as a Python float (exact below 2**24)
            bias_correction1 = 1 - beta1 ** step
            bias_correction2 = 1 - beta2 ** step
            step_size = lr / bias_correction1
            bias_correction2_sqrt = bias_correction2 ** 0.5
            denom = (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(eps)
            param.addcdiv_(exp_avg, denom, value=-step_size)
