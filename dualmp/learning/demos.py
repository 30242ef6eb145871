"""Demonstrations: rows of successful teacher rollouts (docs/data.md).

``data/demos/{family}/{teacher}.parquet`` has one row per state–control pair:
instance_id, family, teacher, step (0..T-1), x, y (state at that step),
ux, uy (control applied at that step), x_next, y_next.  An optional
``traj_id`` column separates several trajectories of one instance (DAgger
relabels), an optional ``sample_weight`` column weights rows when an
epoch is drawn (bootstrap/DAgger mixing), and an optional ``sample_group``
column gives each group its exact share of every epoch (constant-size
continual-learning epochs).

``PursuitTeacher`` is a small honest teacher (pure pursuit on the guidance
route with drift compensation) for tests and development when the CBF/MPC
solvers are not at hand; it is not one of the paper's teachers.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..dynamics import drift_np
from ..rollout import InfeasibleStep, Rollout
from ..routing import arc_lengths, guidance_route, point_at, project
from ..scenario import Scenario

DEMO_COLUMNS = ("instance_id", "family", "teacher", "step", "x", "y", "ux", "uy", "x_next", "y_next")


def demo_rows(instance_id: str, family: str, teacher: str, states: np.ndarray, controls: np.ndarray) -> pd.DataFrame:
    """Demonstration rows of one trajectory: states (T+1, 2), controls (T, 2)."""
    xs, us = np.asarray(states, float).reshape(-1, 2), np.asarray(controls, float).reshape(-1, 2)
    T = len(us)
    if len(xs) != T + 1:
        raise ValueError(f"{instance_id}: {len(xs)} states for {T} controls")
    return pd.DataFrame({
        "instance_id": [instance_id] * T,
        "family": [family] * T,
        "teacher": [teacher] * T,
        "step": np.arange(T, dtype=np.int64),
        "x": xs[:-1, 0], "y": xs[:-1, 1],
        "ux": us[:, 0], "uy": us[:, 1],
        "x_next": xs[1:, 0], "y_next": xs[1:, 1],
    }, columns=list(DEMO_COLUMNS))


def teacher_demos(results: pd.DataFrame, trajectories: pd.DataFrame, family: str,
                  teacher: str) -> tuple[pd.DataFrame, int]:
    """The bootstrap demonstrations of a teacher: rows of its trajectories on the instances
    its results mark successful (strictly verified), in instance order; and how many
    instances that is.  ``trajectories`` holds one row per instance with the arrays x, y, ux, uy."""
    ok = set(results.loc[results["success"].astype(bool), "instance_id"])
    frames = [
        demo_rows(r.instance_id, family, teacher, np.stack([r.x, r.y], axis=1), np.stack([r.ux, r.uy], axis=1).reshape(-1, 2))
        for r in trajectories[trajectories["instance_id"].isin(ok)].sort_values("instance_id").itertuples(index=False)
    ]
    out = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(DEMO_COLUMNS))
    out["step"] = out["step"].astype("int64")
    return out, len(ok)


def demos_frame(scenario: Scenario, rollout: Rollout, teacher: str, require_reached: bool = True) -> pd.DataFrame:
    """Demonstration rows of one rollout (the caller keeps only verified successes;
    ``require_reached`` guards against passing a failed rollout by mistake)."""
    if require_reached and rollout.status != "reached":
        raise ValueError(f"{scenario.instance_id}: rollout status {rollout.status!r} is not a demonstration")
    return demo_rows(scenario.instance_id, scenario.family, teacher, rollout.states, rollout.controls)


class PursuitTeacher:
    """Pure pursuit on ``guidance_route`` with drift compensation (a Controller).

    Desired velocity points at a look-ahead point on the route at speed
    ``speed`` (slowing near the goal); the control cancels the local drift and
    is clipped per axis, so strong drift can defeat it.
    """

    stats: dict

    def __init__(self, lookahead: float = 0.8, speed: float = 2.5) -> None:
        self.lookahead, self.speed = lookahead, speed
        self.stats = {}

    def reset(self, scenario: Scenario, warm_start: np.ndarray | None = None) -> None:
        route = guidance_route(scenario)
        if route is None:
            raise InfeasibleStep("no guidance route")
        self.sc, self.pts = scenario, route.points
        self.cum = arc_lengths(route.points)
        self.s = 0.0

    def control(self, state: np.ndarray, t: int) -> np.ndarray:
        sc = self.sc
        self.s = max(self.s, project(self.pts, state, self.cum))
        target = point_at(self.pts, self.s + self.lookahead, self.cum)
        d = target - state
        n = float(np.linalg.norm(d))
        dist_goal = float(np.linalg.norm(sc.goal - state))
        v = d / max(n, 1e-9) * min(self.speed, 2.0 * dist_goal + 0.3)
        return np.clip(v - drift_np(state, sc.coef), -sc.u_max, sc.u_max)
