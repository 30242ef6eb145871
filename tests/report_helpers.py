"""Small result files whose statistics are known by hand, shared by the report tests."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from dualmp.solve import RESULT_COLUMNS


def result_frame(family: str, planner: str, success, runtime_ms, eta_path, eta_smooth, eta_clear) -> pd.DataFrame:
    """Result rows; Q = the geometric mean of the terms, NaN (all four) for failures."""
    n = len(success)
    s = np.asarray(success, bool)
    terms = {k: np.where(s, np.asarray(v, float), np.nan)
             for k, v in (("eta_path", eta_path), ("eta_smooth", eta_smooth), ("eta_clear", eta_clear))}
    d = {c: [np.nan] * n for c in RESULT_COLUMNS}
    d.update({
        "instance_id": [f"{family}-eval-{i:04d}" for i in range(n)], "family": [family] * n,
        "planner": [planner] * n, "success": list(s), "runtime_ms": list(map(float, runtime_ms)),
        "solved_by": ["S2" if x else "none" for x in s], "escalated": [False] * n, "s2_ms": [0.0] * n,
        "quality": list((terms["eta_path"] * terms["eta_smooth"] * terms["eta_clear"]) ** (1 / 3)),
        "status": ["reached" if x else "collided" for x in s], "error": [""] * n,
        **{k: list(v) for k, v in terms.items()},
    })
    return pd.DataFrame(d, columns=list(RESULT_COLUMNS))


def write_results(root: Path, frames: dict) -> None:
    for (fam, pl), df in frames.items():
        (root / fam).mkdir(parents=True, exist_ok=True)
        df.to_parquet(root / fam / f"{pl}.parquet", index=False)


def two_by_two() -> dict:
    """Families A, B; planners CBF, MPC; 10 instances each with simple, distinct numbers."""
    T, F = True, False
    f = {}
    f["A", "CBF"] = result_frame("A", "CBF", [T] * 8 + [F] * 2, range(10, 101, 10), [0.9] * 10,
                                 [0.1 * (i + 1) for i in range(10)], [0.5] * 10)
    f["B", "CBF"] = result_frame("B", "CBF", [T, F] * 5, [200] * 10, [0.8] * 10, [0.6] * 10, [1.0] * 10)
    f["A", "MPC"] = result_frame("A", "MPC", [T] * 10, [1000 + 100 * i for i in range(10)], [0.95] * 10,
                                 [0.7] * 10, [0.2 * (i % 5) + 0.1 for i in range(10)])
    f["B", "MPC"] = result_frame("B", "MPC", [T] * 9 + [F], [3000] * 10, [1.0] * 10, [0.5] * 10, [0.9] * 10)
    return f
