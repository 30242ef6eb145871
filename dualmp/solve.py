"""Solving batches of instances: one result row and one trajectory row per instance.

A planner that raises, hangs past its wall-clock budget or returns garbage
on one instance yields that instance's failure row (status and error text)
and the batch goes on.  The budget is cooperative (planners check it every
step) with a hard SIGALRM backstop for a solver stuck inside one call.
"""
from __future__ import annotations

from contextlib import contextmanager
import math
import signal
import threading
import time
import traceback
from dataclasses import fields
from typing import Any, Iterator

import numpy as np
import pandas as pd

from .metrics import evaluate_rollout
from .planners.base import Rollout
from .scenario import Scenario

RESULT_COLUMNS = (
    "instance_id", "family", "planner", "success", "reached_goal", "collision_free", "solved_by",
    "escalated", "runtime_ms", "s1_ms", "s2_ms", "quality", "eta_path", "eta_smooth", "eta_clear",
    "path_length", "min_clearance", "final_goal_error", "steps", "correctness", "confidence",
    "difficulty", "status", "error",
)
TRAJECTORY_COLUMNS = ("instance_id", "planner", "source", "x", "y", "ux", "uy")
HARD_GRACE_S = 5.0  # the SIGALRM backstop fires this long after the cooperative budget


class PlanTimeout(Exception):
    pass


@contextmanager
def hard_timeout(seconds: float) -> Iterator[None]:
    """Raise PlanTimeout in the main thread after `seconds` (no-op off the main thread)."""
    if seconds <= 0 or not math.isfinite(seconds) or threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise PlanTimeout(f"hard wall-clock limit of {seconds:g} s hit inside the solver")

    old = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _settings(cls, values: dict | None, where: str):
    """Build a settings dataclass from a config dict, naming an unknown key."""
    values = dict(values or {})
    known = {f.name for f in fields(cls)}
    bad = sorted(set(values) - known)
    if bad:
        raise ValueError(f"config key '{where}.{bad[0]}' is not a setting of {cls.__name__} (known: {', '.join(sorted(known))})")
    return cls(**values)


# NeuralPlanner options settable from config section s1.planner
S1_PLANNER_KEYS = ("capture_radius", "escape", "progress_window", "progress_distance")


def make_planner(name: str, cfg: dict | None = None, model: str | None = None):
    """A planner by its Table-1 name, configured from the `s2` / `s1` config sections."""
    cfg = cfg or {}
    s2 = cfg.get("s2", {})
    if name == "CBF":
        from .planners.cbf import CBFPlanner, CBFSettings

        return CBFPlanner(_settings(CBFSettings, s2.get("cbf"), "s2.cbf"))
    if name == "MPC":
        from .planners.mpc import MPCPlanner, MPCSettings

        m = dict(s2.get("mpc", {}))
        solver = m.pop("solver", "fatrop")
        _settings(MPCSettings, m, "s2.mpc")  # validates the keys
        return MPCPlanner(solver=solver, **m)
    if name == "NN":
        from .planners.neural import NeuralPlanner

        if not model:
            raise ValueError("planner NN needs --model PATH (a trained S1 checkpoint)")
        opts = dict((cfg.get("s1") or {}).get("planner") or {})
        bad = sorted(set(opts) - set(S1_PLANNER_KEYS))
        if bad:
            raise ValueError(f"config key 's1.planner.{bad[0]}' is not an S1 planner option "
                             f"(known: {', '.join(S1_PLANNER_KEYS)})")
        return NeuralPlanner(model, **opts)
    raise ValueError(f"unknown planner {name!r}; expected one of CBF, MPC, NN")


def _failure_rollout(sc: Scenario, planner: str, status: str, error: str, wall: float) -> Rollout:
    return Rollout(sc.start[None], np.zeros((0, 2)), status, planner, wall, {}, error)


def solve_one(planner, sc: Scenario, budget_s: float) -> Rollout:
    """Plan one instance; every failure becomes a Rollout with status and reason."""
    t0 = time.perf_counter()
    name = getattr(planner, "name", type(planner).__name__)
    try:
        with hard_timeout(budget_s + HARD_GRACE_S):
            ro = planner.plan(sc, budget_s=budget_s)
    except PlanTimeout as exc:
        return _failure_rollout(sc, name, "timeout", str(exc), time.perf_counter() - t0)
    except Exception as exc:  # one bad instance must not stop the batch
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return _failure_rollout(sc, name, "error", tb, time.perf_counter() - t0)
    if not isinstance(ro, Rollout):
        return _failure_rollout(sc, name, "error", f"planner returned {type(ro).__name__}, not a Rollout",
                                time.perf_counter() - t0)
    return ro


def result_row(sc: Scenario, ro: Rollout, planner: str, extra: dict[str, Any] | None = None) -> dict:
    """The result columns of DESIGN §7 for one instance (strictly re-verified)."""
    ev = evaluate_rollout(sc, ro)
    is_s1 = ro.source == "S1"
    row = {
        "instance_id": sc.instance_id, "family": sc.family, "planner": planner,
        **{k: ev[k] for k in ("success", "reached_goal", "collision_free", "quality", "eta_path",
                              "eta_smooth", "eta_clear", "path_length", "min_clearance",
                              "final_goal_error", "steps", "correctness", "status", "error")},
        "solved_by": (ro.source if ev["success"] else "none"),
        "escalated": False,
        "runtime_ms": 1e3 * ro.wall_time_s,
        "s1_ms": 1e3 * ro.wall_time_s if is_s1 else 0.0,
        "s2_ms": 0.0 if is_s1 else 1e3 * ro.wall_time_s,
        "confidence": float(ro.confidence),
        "difficulty": float(sc.difficulty),
    }
    row.update(extra or {})
    return {k: row[k] for k in RESULT_COLUMNS}


def trajectory_row(sc: Scenario, ro: Rollout, planner: str) -> dict:
    return {
        "instance_id": sc.instance_id, "planner": planner, "source": ro.source,
        "x": ro.states[:, 0].tolist(), "y": ro.states[:, 1].tolist(),
        "ux": ro.controls[:, 0].tolist(), "uy": ro.controls[:, 1].tolist(),
    }


def solve_batch(planner, scenarios: list[Scenario], budget_s: float, label: str | None = None,
                log=None, row=None) -> tuple[pd.DataFrame, pd.DataFrame, list[Rollout]]:
    """Results and trajectories frames (one row each per instance) and the rollouts.

    `row(sc, rollout, label) -> dict` builds the result row (default `result_row`;
    the dual configurations pass one that fills the S1/S2 split)."""
    from .progress import Progress

    label = label or getattr(planner, "name", "planner")
    row = row or result_row
    rows, trajs, rollouts = [], [], []
    progress = Progress(len(scenarios), f"solve {label}")
    for sc in scenarios:
        ro = solve_one(planner, sc, budget_s)
        r = row(sc, ro, label)
        rows.append(r)
        trajs.append(trajectory_row(sc, ro, label))
        rollouts.append(ro)
        if log:
            log(f"{sc.instance_id} {label}: success={r['success']} solved_by={r['solved_by']} "
                f"escalated={r['escalated']} status={r['status']} {r['runtime_ms']:.0f} ms {r['error']}")
        progress.step(sc.instance_id)
    return (pd.DataFrame(rows, columns=list(RESULT_COLUMNS)),
            pd.DataFrame(trajs, columns=list(TRAJECTORY_COLUMNS)), rollouts)


def shard(items: list, spec: str | None) -> list:
    """Items of shard 'k/n' (k counted from 0): every n-th item from k, so shards are balanced."""
    if not spec:
        return items
    try:
        k, n = (int(v) for v in spec.split("/"))
    except ValueError:
        raise ValueError(f"shard must look like k/n, got {spec!r}") from None
    if not (n >= 1 and 0 <= k < n):
        raise ValueError(f"shard {spec!r}: need 0 <= k < n")
    return items[k::n]
