"""A System-1 with no learning: follow the guidance route (planner "RF").

The baseline every S1 table answers to: does the network earn its place over
steering along the route the MC already computes?  At each step the follower
aims at the point ``lookahead`` metres ahead of its projection on the
guidance route (``routing.guidance_route``, the same tracker as the
route-conditioned S1) at ``speed`` m/s and cancels the drift:

    u = speed · (c − x) / |c − x| − f(x),    clipped to the control box,

slowing down only when the carrot is closer than one step.  Everything else is
the neural S1's loop (``NeuralPlanner``): the tiered safety filter keeps the
clearance, terminal capture steers straight in near the goal, the stall rules
stop it, and the rollout is verified exactly, so RF and NN differ only in who
proposes the control, and RF plugs into every dual arm as S1 does.
"""
from __future__ import annotations

import math
import numpy as np

from ..scenario import Scenario
from .base import LoopSettings
from .neural import NeuralPlanner, SafetyFilter
from .s1_options import FollowerSettings, S1Options

class RouteFollower(NeuralPlanner):
    """S1 without a network: the route follower above, through the S1 loop."""

    name = "RF"

    def __init__(self, follower: FollowerSettings, options: S1Options, settings: LoopSettings | None = None) -> None:
        self.follower = follower
        self.policy = None
        self.ood_profile = None
        # the loop's context window only feeds the proposal: two states suffice
        self._configure(options, int(follower.hold), 2, settings)
        self.lookahead = float(follower.lookahead)
        self.speed = float(follower.speed)

    def _prepare(self, scenario: Scenario) -> dict:
        def make() -> dict:
            return {
                "coef": [float(v) for v in scenario.coef],
                "dt": float(scenario.dt),
                "goal": scenario.goal[None].astype(float),
                "filter": SafetyFilter(scenario, escape=self.escape, comfort=self.comfort_margin),
            }
        return scenario.cached(f"s1_runtime_{self._token}", make)

    def _propose(self, prep: dict, hist: np.ndarray, u_prev: np.ndarray,
                 goal: np.ndarray | None = None) -> tuple[float, float]:
        x0, x1 = float(hist[-1, 0]), float(hist[-1, 1])
        g = prep["goal"][0] if goal is None else goal
        d0, d1 = float(g[0]) - x0, float(g[1]) - x1
        n = math.hypot(d0, d1)
        c0, c1, c2, c3, c4, c5 = prep["coef"]
        fx = -c0 * math.tanh(x0) + c2 * math.sin(x1) + c3 * x1  # dynamics._field
        fy = -c1 * math.tanh(x1) + c4 * math.sin(x0) + c5 * x0
        if n < 1e-12:
            return -fx, -fy
        v = min(self.speed, n / prep["dt"]) / n  # never overshoot the carrot in one step
        return v * d0 - fx, v * d1 - fy
