"""Benchmark of the MPC System-2 across NLP solvers (not a test: it measures).

`bench_mpc` runs every scenario with every solver and scores each rollout with
the strict check (`metrics.verify`: exact swept-disc distance >= body radius on
every segment, in the workspace, final state within goal_tol).  NLP build and
compile time is paid once per solver before any clock starts and is reported in
its own column, never inside `planning_ms`.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
import time

import numpy as np
import pandas as pd

from ..scenario import Scenario
from .mpc import MPCPlanner


def _strict(scenario: Scenario, states: np.ndarray) -> tuple[bool, float, float]:
    """(success, min clearance, final goal error) under the strict check."""
    from ..metrics import verify

    v = verify(scenario, states)
    return bool(v.success), float(v.min_clearance), float(v.final_goal_error)


def bench_mpc(
    scenarios: Iterable[Scenario],
    solvers: Sequence[str] = ("fatrop", "ipopt", "sqp_rti"),
    budget_s: float = 60.0,
    **settings,
) -> pd.DataFrame:
    """One row per (scenario, solver): strict success, status, planning time,
    per-step median/p90 solve time, iterations, solver failures, build time."""
    scenarios = list(scenarios)
    rows = []
    for solver in solvers:
        planner = MPCPlanner(solver, **settings)
        build_s = planner.prepare(scenarios[0].dt if scenarios else 0.075)
        for sc in scenarios:
            c0, t0 = time.process_time(), time.perf_counter()
            ro = planner.plan(sc, budget_s=budget_s)
            planning_ms = 1e3 * (time.perf_counter() - t0)
            cpu_ms = 1e3 * (time.process_time() - c0)
            ok, clear, gerr = _strict(sc, ro.states)
            st = ro.stats
            rows.append({
                "instance_id": sc.instance_id, "family": sc.family, "solver": solver,
                "success": ok, "status": ro.status, "error": ro.error, "steps": ro.steps,
                "planning_ms": planning_ms, "cpu_ms": cpu_ms, "rollout_wall_ms": 1e3 * ro.wall_time_s,
                "solve_ms_median": st.get("solve_ms_median", np.nan),
                "solve_ms_p90": st.get("solve_ms_p90", np.nan),
                "solve_ms_total": st.get("solve_ms_total", np.nan),
                "iters_mean": st.get("iters_mean", np.nan),
                "n_solver_failures": st.get("n_solver_failures", 0),
                "n_fallback_steps": st.get("n_fallback_steps", 0),
                "n_inexact": st.get("n_inexact", 0), "n_unsafe_rejected": st.get("n_unsafe_rejected", 0),
                "n_replans": st.get("n_replans", 0),
                "min_clearance": clear, "final_goal_error": gerr,
                "build_s": build_s,
            })
    return pd.DataFrame(rows)


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per (family, solver): success %, mean planning ms, pooled per-step median/p90 ms."""
    g = df.groupby(["family", "solver"], sort=False)
    return pd.DataFrame({
        "n": g.size(),
        "success_pct": 100.0 * g["success"].mean(),
        "planning_ms_mean": g["planning_ms"].mean(),
        "cpu_ms_mean": g["cpu_ms"].mean(),
        "step_ms_median": g["solve_ms_median"].median(),
        "step_ms_p90": g["solve_ms_p90"].median(),
        "steps_mean": g["steps"].mean(),
        "fail_steps": g["n_solver_failures"].sum(),
    }).reset_index()
