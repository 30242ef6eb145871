"""Solving batches of instances: one result row and one trajectory row per instance.

A planner that raises, hangs past its wall-clock budget or returns garbage
on one instance yields that instance's failure row (status and error text)
and the batch goes on.  The budget is cooperative (planners check it every
step) with a hard SIGALRM backstop for a solver stuck inside one call.
"""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pandas as pd

from .metrics import ROLLOUT_COLUMNS, evaluate_rollout
from .rollout import HARD_GRACE_S, PlanTimeout, Rollout, hard_timeout, solve_one  # noqa: F401  (re-exported)
from .scenario import Scenario

RESULT_COLUMNS = (
    "instance_id", "family", "planner", "config_hash", "success", "reached_goal", "collision_free", "solved_by",
    "escalated", "runtime_ms", "cpu_ms", "s1_ms", "s2_ms", "quality", "eta_path", "eta_smooth", "eta_clear",
    "quality_authors", "eta_clear_authors", "path_length", "min_clearance", "final_goal_error", "steps", "correctness", "confidence",
    "difficulty", "status", "error",
    # the MC's decision path (dual rows; single planners fill them as their one system)
    "s1_steps", "s2_steps", "repairs", "polished", "s1_status", "below_quality",
)
TRAJECTORY_COLUMNS = ("instance_id", "planner", "source", "x", "y", "ux", "uy")


def result_row(sc: Scenario, ro: Rollout, planner: str, config_hash: str = "", dual: bool = False) -> dict:
    """The result columns (docs/data.md) for one instance, strictly re-verified.

    A rollout carrying a metacognitive ``outcome`` (``DualOutcome``) gives the
    dual columns from it: escalated = S2 was called, s1_ms / s2_ms the two
    stages, runtime_ms their sum, confidence the S1 proposal's (what the MC
    judged), and the MC's note appended to the error column.  ``dual`` without
    an outcome (the hard timeout fired outside both systems) gets NaN for the
    split rather than a made-up one.  success / solved_by / correctness always
    come from the returned states.
    """
    ev = evaluate_rollout(sc, ro)
    is_s1 = ro.source == "S1"
    row = {
        "instance_id": sc.instance_id, "family": sc.family, "planner": planner, "config_hash": config_hash,
        **{k: ev[k] for k in ROLLOUT_COLUMNS},
        "solved_by": (ro.source if ev["success"] else "none"),
        "escalated": False,
        "runtime_ms": 1e3 * ro.wall_time_s,
        "cpu_ms": 1e3 * float(ro.cpu_time_s),
        "s1_ms": 1e3 * ro.wall_time_s if is_s1 else 0.0,
        "s2_ms": 0.0 if is_s1 else 1e3 * ro.wall_time_s,
        "confidence": float(ro.confidence),
        "difficulty": float(sc.difficulty),
        "s1_steps": int(ro.steps) if is_s1 else 0, "s2_steps": 0 if is_s1 else int(ro.steps),
        "repairs": 0, "polished": False, "s1_status": ro.status if is_s1 else "", "below_quality": False,
    }
    out = ro.outcome
    if out is not None:
        row.update(escalated=bool(out.escalated), s1_ms=float(out.s1_ms), s2_ms=float(out.s2_ms),
                   runtime_ms=float(out.runtime_ms), confidence=float(out.s1_confidence),
                   s1_steps=int(out.s1_steps), s2_steps=int(out.s2_steps), repairs=int(out.repairs),
                   polished=bool(out.polished), s1_status=str(out.s1_status), below_quality=bool(out.below_quality))
        if out.note:
            row["error"] = "; ".join(v for v in (row["error"], out.note) if v)
    elif dual:
        row.update(s1_ms=math.nan, s2_ms=math.nan, confidence=math.nan, s1_steps=0, s2_steps=0, s1_status="")
    return {k: row[k] for k in RESULT_COLUMNS}


def trajectory_row(sc: Scenario, ro: Rollout, planner: str) -> dict:
    return {
        "instance_id": sc.instance_id, "planner": planner, "source": ro.source,
        "x": ro.states[:, 0].tolist(), "y": ro.states[:, 1].tolist(),
        "ux": ro.controls[:, 0].tolist(), "uy": ro.controls[:, 1].tolist(),
    }


def solve_batch(planner, scenarios: list[Scenario], budget_s: float, label: str | None = None,
                log=None, config_hash: str = "") -> tuple[pd.DataFrame, pd.DataFrame, list[Rollout]]:
    """Results and trajectories frames (one row each per instance) and the rollouts.

    ``config_hash`` ties every row to the registry entry that built the planner
    (``configurations.Configuration.settings_hash``)."""
    label = label or getattr(planner, "name", "planner")
    return solve_paired({label: (planner, scenarios, config_hash)}, budget_s, log)[label]


def solve_paired(arms: dict[str, tuple], budget_s: float, log=None) -> dict[str, tuple[pd.DataFrame, pd.DataFrame, list[Rollout]]]:
    """``solve_batch`` for several planners in one process, instance by instance.

    ``arms``: label -> (planner, its scenarios, config_hash); a planner may have fewer
    instances than another (a study on the first N).  At every instance the planners
    that have it run one after the other, in the arms' order at even positions and in
    the reverse order at odd ones, each on a fresh copy of the instance (no route or
    grid another planner cached): a load change on the machine hits both sides of a
    comparison alike, and neither inherits the other's per-instance work.  The rows of
    each planner are the ones ``solve_batch`` would give it alone (timings aside)."""
    from .progress import Progress

    # every instance id once, in the order the arms list them
    order = list(dict.fromkeys(sc.instance_id for _, scenarios, _ in arms.values() for sc in scenarios))
    index = {label: {sc.instance_id: sc for sc in scenarios} for label, (_, scenarios, _) in arms.items()}
    out = {label: ([], [], []) for label in arms}
    progress = Progress(len(order), "solve " + ", ".join(arms))
    for i, iid in enumerate(order):
        labels = [lab for lab in arms if iid in index[lab]]
        for label in (labels if i % 2 == 0 else labels[::-1]):
            planner, _, config_hash = arms[label]
            sc = replace(index[label][iid], _cache={})
            ro = solve_one(planner, sc, budget_s)
            r = result_row(sc, ro, label, config_hash, callable(getattr(planner, "plan_with_outcome", None)))
            rows, trajs, rollouts = out[label]
            rows.append(r)
            trajs.append(trajectory_row(sc, ro, label))
            rollouts.append(ro)
            if log:
                log(f"{sc.instance_id} {label}: success={r['success']} solved_by={r['solved_by']} "
                    f"escalated={r['escalated']} status={r['status']} {r['runtime_ms']:.0f} ms {r['error']}")
        progress.step(iid)
    return {label: (pd.DataFrame(rows, columns=list(RESULT_COLUMNS)),
                    pd.DataFrame(trajs, columns=list(TRAJECTORY_COLUMNS)), rollouts)
            for label, (rows, trajs, rollouts) in out.items()}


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


def unshard(shards: pd.DataFrame, ids: list[str], what: str, source: str) -> pd.DataFrame:
    """The rows of ``shards`` (the concatenated shards of ``source``) in the order of ``ids``,
    checked to cover every instance exactly once: the inverse of ``shard``."""
    dup = shards["instance_id"][shards["instance_id"].duplicated()].tolist()
    missing = sorted(set(ids) - set(shards["instance_id"]))
    extra = sorted(set(shards["instance_id"]) - set(ids))
    if dup or missing or extra:
        raise ValueError(f"{what} shards do not cover {source} exactly once: "
                         f"{len(missing)} missing {missing[:3]}, {len(dup)} duplicated {dup[:3]}, "
                         f"{len(extra)} unknown {extra[:3]}")
    return shards.set_index("instance_id").loc[ids].reset_index()
