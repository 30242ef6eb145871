"""The route-conditioned goal input of S1 (ours; ``ModelConfig.subgoal`` > 0).

The paper's S1 sees the goal and a grid of the straight-line corridor: in front
of a wall whose gap lies off that line, the goal direction points into the wall
and the policy stalls.  A neural planner conditioned on a global path (MPNet)
does not need to find the gap itself.  With ``subgoal = a`` metres, S1's goal
input is the point ``a`` metres further along the guidance route
(``routing.guidance_route``) than the robot's own projection on it: the same
definition in training (along every demonstrated trajectory) and at run time
(tracked query by query), so the network learns to steer at a carrot that is
always reachable in a straight line.  The route is the one the MC already
uses, computed once per query and counted in S1's time; near its end the
carrot is the goal itself.
"""
from __future__ import annotations

import numpy as np

from ..routing import RouteProgress, guidance_route
from ..scenario import Scenario


def route_points(sc: Scenario) -> np.ndarray:
    """The guidance route's polyline, or the straight segment start-goal when there is none."""
    route = guidance_route(sc)
    if route is None:
        return np.vstack([sc.start, sc.goal]).astype(float)
    return np.asarray(route.points, dtype=float)


class SubgoalTracker:
    """The carrot for a robot moving along one query, updated at each S1 query."""

    def __init__(self, sc: Scenario, lookahead: float) -> None:
        if not lookahead > 0:
            raise ValueError(f"the sub-goal lookahead must be > 0 m, got {lookahead}")
        self.progress = RouteProgress(route_points(sc))
        self.lookahead = float(lookahead)

    def __call__(self, x) -> np.ndarray:
        """The sub-goal (2,) for position x (advances the tracked arc length)."""
        return self.progress.point(self.progress.update(x) + self.lookahead)


def trajectory_subgoals(sc: Scenario, states: np.ndarray, lookahead: float) -> np.ndarray:
    """The sub-goal (N, 2) at each of a trajectory's states (N, 2), tracked in order from its first."""
    track = SubgoalTracker(sc, lookahead)
    return np.array([track(x) for x in np.asarray(states, dtype=float).reshape(-1, 2)])
