"""`dualmp bench s1-step`: what a System-1 costs per control step, over the families.

An S1 configuration of the registry (NN-type with its checkpoint, or the route
follower) on the first N instances of a split per family, one thread: CPU time
of the whole call (the per-query preparation: situation grid, guidance route;
the features, the network, the filter, the stall rules and the final exact
verification) over the control steps it executed, pooled per family, with the
median of the per-instance values beside it and the mean per query.

Before each configuration's measurement on a family, its first instances are planned
once untimed, on copies of their own (the process's first calls pay one-time costs).  Each instance is then
planned on three fresh copies, each copy twice: the preparation is cached on the
scenario, and the rollout is the same (checked), so a second call's CPU time is the
step loop alone (features, network, filter, verification) and the difference is the
preparation's, reported per query.  Of the three, the least CPU time of each kind is
kept: on a shared machine the same call's CPU time varies from one minute to the
next, and interference only ever adds time.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..configurations import registry
from ..reports.render import md_table
from ..rollout import solve_one
from ..scenario import read_instances
from .measure import bench_rows, write_report

WARMUP = 3  # instances planned untimed (on their own copies) before each configuration's measurement
REPEATS = 3  # timed copies of each instance: the least CPU time of each kind is kept


def run_s1_step(a, cfg: dict, log=print) -> pd.DataFrame:
    reg = registry(cfg)
    names = a.variants or ["RF"]
    bad = [n for n in names if n not in reg or reg[n].kind != "S1"]
    if bad:
        raise ValueError(f"not S1 configurations of the registry: {', '.join(bad)}")
    families = a.families or list(cfg["families"])
    split = a.split or "probe"
    rows = []
    path = lambda fam: Path(a.instances_dir) / fam / f"{split}.parquet"  # noqa: E731
    for fam in families:
        for name in names:
            conf = reg[name]
            model = conf.model_path(fam, a.models_dir)
            if model is not None and not Path(model).is_file():
                log(f"{name} on {fam}: no checkpoint {model}, skipped")
                continue
            planner = conf.build(model, conf.portfolio_path(fam, a.portfolio_dir))
            for sc in read_instances(path(fam))[:WARMUP]:
                solve_one(planner, sc, a.timeout)  # untimed: the process's first calls pay one-time costs
            # fresh scenarios per configuration and repeat: the preparation cached on them (the
            # guidance route is shared by every planner of a process) must not carry over
            copies = [read_instances(path(fam))[: a.n] for _ in range(REPEATS)]
            for k in range(len(copies[0])):
                timed = [[bench_rows(planner, [c[k]], fam, name, a.timeout)[0] for _ in range(2)] for c in copies]
                if len({(r["steps"], r["status"]) for pair in timed for r in pair}) != 1:
                    raise RuntimeError(f"{name} on {copies[0][k].instance_id}: a repeated call gave another rollout")
                rows.append({**timed[0][0], "cpu_ms": min(p[0]["cpu_ms"] for p in timed),
                             "loop_cpu_ms": min(p[1]["cpu_ms"] for p in timed)})
    df = pd.DataFrame(rows)
    table = []
    for (name, fam), g in df.groupby(["variant", "family"], sort=False):
        moved = g[g.steps > 0]
        table.append([name, fam, str(len(g)), f"{100 * g.success.mean():.0f}",
                      f"{1e3 * moved.cpu_ms.sum() / moved.steps.sum():.0f}",
                      f"{1e3 * np.median(moved.cpu_ms / moved.steps):.0f}",
                      f"{1e3 * moved.loop_cpu_ms.sum() / moved.steps.sum():.0f}",
                      f"{(g.cpu_ms - g.loop_cpu_ms).mean():.2f}", f"{g.cpu_ms.mean():.1f}"])
        log(f"{name} {fam}: {table[-1][4]} us of CPU per step, {table[-1][6]} in the step loop")
    lines = ["# S1 cost per control step", "",
             f"First {a.n} {split} instances per family, one thread; CPU time of the whole planning call "
             "(preparation, features, network, filter, verification) over the steps executed "
             "(`dualmp bench s1-step`).", "",
             "The step loop alone (features, network, filter, verification) is the same call "
             "repeated with the preparation (situation grid, guidance route) cached; the preparation "
             "column is the difference, per query.", "",
             md_table(["S1", "family", "n", "success %", "CPU µs per step (pooled)", "median µs per step",
                       "step loop µs per step (pooled)", "preparation CPU ms per query",
                       "mean CPU ms per query"], table)]
    write_report(lines, df, Path(a.out), "Config", {"families": families, "split": split, "n": a.n})
    return df
