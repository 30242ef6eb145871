"""The S1 network's architecture settings, shared by the torch model (training) and
the numpy forward pass (run time), which must not import torch."""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from .features import CONTEXT_LEN, DYN_DIM, GRID_N


@dataclass(frozen=True)
class ModelConfig:
    context_len: int = CONTEXT_LEN
    grid_n: int = GRID_N
    dyn_dim: int = DYN_DIM
    goal_dim: int = 2
    conv_channels: tuple[int, int, int] = (64, 128, 128)
    kernel: int = 3
    sit_width: int = 128
    dyn_width: int = 128
    goal_width: int = 64
    hidden: int = 256
    dropout: float = 0.05
    hold: int = 4  # steps each action is held at run time (also defines the Δu target)
    subgoal: float = 0.0  # (ours) m: the goal input is the point this far ahead along the guidance route (0: the goal)

    @property
    def head_in(self) -> int:
        return self.conv_channels[-1] + self.sit_width + self.dyn_width + self.goal_width

    def to_dict(self) -> dict:
        d = asdict(self)
        d["conv_channels"] = list(self.conv_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        if "conv_channels" in kw:
            kw["conv_channels"] = tuple(int(c) for c in kw["conv_channels"])
        return cls(**kw)


NORM_KEYS = ("ctx_mean", "ctx_std", "dyn_mean", "dyn_std", "goal_mean", "goal_std", "du_mean", "du_std")


def layer_shapes(cfg: ModelConfig) -> dict[str, tuple[int, ...]]:
    """The shape of every tensor of the S1 network's state dict under ``cfg`` (the layers
    of ``model.S1Policy`` and its normalisation buffers), for checking a checkpoint's
    weights without torch (tests/test_numpy_policy.py holds them to the torch module's)."""
    c1, c2, c3 = cfg.conv_channels
    k, L = cfg.kernel, cfg.context_len
    shapes: dict[str, tuple[int, ...]] = {}
    for name, (n_in, n_out) in {"conv1": (2, c1), "conv2": (c1, c2), "conv3": (c2, c3)}.items():
        shapes[f"{name}.weight"], shapes[f"{name}.bias"] = (n_out, n_in, k), (n_out,)
    for name, (n_in, n_out) in {"sit": (cfg.grid_n * cfg.grid_n, cfg.sit_width), "dyn": (cfg.dyn_dim, cfg.dyn_width),
                                "goal": (cfg.goal_dim, cfg.goal_width), "head1": (cfg.head_in, cfg.hidden),
                                "head2": (cfg.hidden, cfg.hidden), "head3": (cfg.hidden, 2)}.items():
        shapes[f"{name}.weight"], shapes[f"{name}.bias"] = (n_out, n_in), (n_out,)
    for name, shape in (("ctx", (L, 2)), ("dyn", (cfg.dyn_dim,)), ("goal", (cfg.goal_dim,)), ("du", (2,))):
        shapes[f"{name}_mean"] = shapes[f"{name}_std"] = shape
    return shapes
