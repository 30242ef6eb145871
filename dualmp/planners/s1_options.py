"""The S1 planners' run-time options (config ``s1.planner``) and the route follower's
(``s1.follower``), without torch.

A module of its own so that resolving the configuration registry at DAG build,
and checking a config, import no planner code.  The
defaults are the packaged config's (``config.defaults("s1.planner")``), the
value checks the schema's: ``S1Options.from_config()`` is what a planner built
from the shipped config/config.yaml gets.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

SECTION = "s1.planner"


@dataclass(frozen=True)
class S1Options:
    """What the NeuralPlanner does around the network (planners/neural.py explains each)."""

    capture_radius: float  # (ours) terminal capture within this distance of the goal (m; 0: off, the paper)
    escape: bool  # (ours) the filter's last tier: full-authority controls in 16 directions
    progress_window: int | None  # stop when no progress_distance closer to the goal in this many steps (None: off)
    progress_distance: float  # m
    comfort_margin: float  # (ours) the filter's preferred extra disc gap (m; 0: off)
    comfort_patience: int | None  # steps without progress after which the preference is suspended (None: never)

    def __post_init__(self) -> None:
        from ..config import check_section

        check_section(SECTION, asdict(self))

    @classmethod
    def from_config(cls, *layers: Mapping | None, **overrides: Any) -> "S1Options":
        """The packaged defaults, then each layer (a config's ``s1.planner``, a registry
        entry's ``s1.planner``) and ``overrides`` over them; an unknown key is named."""
        from ..config import settings

        return settings(cls, SECTION, *layers, **overrides)


FOLLOWER_SECTION = "s1.follower"


@dataclass(frozen=True)
class FollowerSettings:
    """The route follower's gains (config ``s1.follower``)."""

    speed: float  # m/s along the route
    lookahead: float  # m: the carrot's distance ahead of the robot's projection on the route
    hold: int  # steps each control is held (1: a fresh control every step)

    def __post_init__(self) -> None:
        from ..config import check_section

        check_section(FOLLOWER_SECTION, asdict(self))

    @classmethod
    def from_config(cls, *layers: Mapping | None, **overrides: Any) -> "FollowerSettings":
        from ..config import settings

        return settings(cls, FOLLOWER_SECTION, *layers, **overrides)
