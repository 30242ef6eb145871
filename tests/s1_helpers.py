"""Small scenarios and pursuit-teacher demonstrations shared by the S1 tests."""
from __future__ import annotations

import numpy as np
import pandas as pd

from dualmp.dynamics import Drift
from dualmp.learning.demos import PursuitTeacher, demos_frame
from dualmp.planners.base import run_closed_loop
from dualmp.scenario import Scenario

DRIFTS = (
    Drift("sink", a=0.5, b=0.4, shear=0.3),
    Drift("rotate_cw", damp=0.5, omega=1.0),
    Drift("rotate_ccw", damp=0.4, omega=0.9),
    Drift("weak_shear", a=0.5, b=0.6, shear=0.2),
)


def box_scenario(i: int, rects=None, drift: Drift | None = None) -> Scenario:
    """An LS-like query: [-10, 10]², start (5, 5), goal (0, 0), a few boxes."""
    if rects is None:
        rng = np.random.default_rng(100 + i)
        rects = []
        while len(rects) < 3:
            c = rng.uniform(-6, 6, 2)
            h = rng.uniform(0.6, 1.2, 2)
            r = [c[0] - h[0], c[1] - h[1], c[0] + h[0], c[1] + h[1]]
            if all(np.hypot(*(np.clip(p, r[:2], r[2:]) - p)) > 1.0 for p in (np.array([5.0, 5.0]), np.zeros(2))):
                rects.append(r)
    return Scenario(bounds=(-10, 10, -10, 10), start=(5, 5), goal=(0, 0), obstacles=rects,
                    drift=drift or DRIFTS[i % len(DRIFTS)], instance_id=f"T-{i:03d}", family="T", split="train")


def pursuit_demos(n: int, start: int = 0) -> tuple[pd.DataFrame, dict[str, Scenario]]:
    """Demonstrations of the pursuit teacher on the first successful of n scenarios."""
    frames, scs = [], {}
    i = start
    while len(frames) < n:
        sc = box_scenario(i)
        r = run_closed_loop(PursuitTeacher(), sc, 30.0, "pursuit")
        if r.status == "reached":
            frames.append(demos_frame(sc, r, "pursuit"))
            scs[sc.instance_id] = sc
        i += 1
        assert i < start + 10 * n, "the pursuit teacher fails on too many test scenarios"
    return pd.concat(frames, ignore_index=True), scs
