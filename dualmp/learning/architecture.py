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
