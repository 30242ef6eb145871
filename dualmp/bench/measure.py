"""What the S1 and S2 benchmarks share: one measured row per planned instance,
and the report's tail (failures by status, the config used) with the per-instance CSV."""
from __future__ import annotations

import math
import time
from pathlib import Path

import pandas as pd

from ..metrics import verify
from ..rollout import solve_one

# Where each planner's stats keep its per-step solver time (median, p90), in ms.
_STEP_KEYS = (("solve_ms_median", "solve_ms_p90"), ("qp_median_ms", "qp_p90_ms"))


def step_times(stats: dict) -> tuple[float, float]:
    """Median and p90 per-step solver time (ms) of one rollout, whatever the planner."""
    for med, p90 in _STEP_KEYS:
        if med in stats:
            return float(stats[med]), float(stats[p90])
    return math.nan, math.nan


def bench_rows(planner, scs: list, family: str, variant: str, budget_s: float, **extra) -> list[dict]:
    """Plan each instance once; strict success, wall and CPU time, per-step solver times.

    CPU time is the process's, so it stays comparable when other jobs share the cores."""
    rows = []
    for sc in scs:
        c0 = time.process_time()
        ro = solve_one(planner, sc, budget_s)
        cpu_ms = 1e3 * (time.process_time() - c0)
        med, p90 = step_times(ro.stats)
        rows.append({
            "family": family, "variant": variant, "instance_id": sc.instance_id,
            "success": bool(verify(sc, ro.states).success), "status": ro.status,
            "runtime_ms": 1e3 * ro.wall_time_s, "cpu_ms": cpu_ms, "steps": ro.steps,
            "step_median_ms": med, "step_p90_ms": p90, **extra,
        })
    return rows


def write_report(lines: list[str], df: pd.DataFrame, out: Path, cfg_title: str, cfg_section: dict) -> None:
    """Append failures by status and the config used; write the Markdown and the per-instance CSV."""
    import yaml

    fails = df[~df.success].groupby(["variant", "family", "status"]).size()
    lines = lines + ["", "## Failures by status", "", "| variant | family | status | count |", "| --- | --- | --- | --- |"]
    lines += [f"| {v} | {f} | {st} | {c} |" for (v, f, st), c in fails.items()]
    lines += ["", f"## {cfg_title}", "", "```yaml", yaml.safe_dump(cfg_section, sort_keys=True).strip(), "```", ""]
    out.write_text("\n".join(lines))
    df.to_csv(out.with_suffix(".csv"), index=False)
