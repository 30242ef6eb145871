"""Reading the result files the tables are built from, checked for like-with-like.

Input: ``{results_dir}/{family}/{planner}.parquet`` (``solve.RESULT_COLUMNS``,
one row per eval instance).  Every table compares planners on the same
instances, so loading refuses a missing file, a missing column, a repeated
instance or planners that cover different instances.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd

REQUIRED = ("instance_id", "planner", "success", "solved_by", "escalated", "runtime_ms", "s2_ms", "quality",
            "quality_authors")


def result_path(results_dir: str | Path, family: str, planner: str) -> Path:
    """Where the evaluation writes a (family, planner) result file."""
    return Path(results_dir) / family / f"{planner}.parquet"


def as_bool(s: pd.Series) -> np.ndarray:
    """A flag column as booleans, also when it was stored as text ('true', '1', 'yes')."""
    if s.dtype == object:
        return s.map(lambda v: str(v).strip().lower() in ("true", "1", "yes") if isinstance(v, str) else bool(v)).to_numpy(bool)
    return s.fillna(False).astype(bool).to_numpy()


def load_results(results_dir: str | Path, families: Iterable[str], planners: Iterable[str],
                 first: int | None = None) -> dict[str, dict[str, pd.DataFrame]]:
    """family → planner → result frame, checked: every file exists, has the
    needed columns, one row per instance, the right planner, and all planners
    of a family cover the same instances (a table must compare like with like).
    ``first``: keep each file's first N instances (in instance order), for a table
    with a study evaluated on the leading eval instances only (``eval_count``)."""
    out: dict[str, dict[str, pd.DataFrame]] = {}
    for fam in families:
        out[fam] = {}
        ids0: tuple[str, set] | None = None
        for pl in planners:
            p = result_path(results_dir, fam, pl)
            if not p.is_file():
                raise FileNotFoundError(f"missing result file {p} (family {fam}, planner {pl}); "
                                        f"run the evaluation for it first")
            df = pd.read_parquet(p)
            miss = [c for c in REQUIRED if c not in df.columns]
            if miss:
                raise ValueError(f"{p}: missing result columns {miss}")
            if df["instance_id"].duplicated().any():
                dup = df.loc[df["instance_id"].duplicated(), "instance_id"].iloc[0]
                raise ValueError(f"{p}: instance {dup} appears more than once (one row per instance expected)")
            bad = set(df["planner"].astype(str)) - {pl}
            if bad:
                raise ValueError(f"{p}: rows of planner {sorted(bad)} in the file of planner {pl}")
            if len(df) == 0:
                raise ValueError(f"{p}: no rows")
            if first is not None:
                df = df.sort_values("instance_id").head(first)
            df = df.copy()
            df["success"] = as_bool(df["success"])
            df["escalated"] = as_bool(df["escalated"])
            ids = set(df["instance_id"])
            if ids0 is None:
                ids0 = (pl, ids)
            elif ids != ids0[1]:
                raise ValueError(f"family {fam}: {pl} covers {len(ids)} instances, {ids0[0]} {len(ids0[1])}, "
                                 f"{len(ids ^ ids0[1])} differ (e.g. {sorted(ids ^ ids0[1])[0]}); "
                                 f"tables need the same instances for every planner")
            out[fam][pl] = df.sort_values("instance_id").reset_index(drop=True)
    return out


def success_values(df: pd.DataFrame, column: str = "quality") -> np.ndarray:
    """The column (default Q) on successful rollouts, NaN elsewhere (a failure has no quality)."""
    return np.where(df["success"].to_numpy(bool), df[column].to_numpy(float), np.nan)


def authors_quality(df: pd.DataFrame) -> np.ndarray:
    """Q with the authors' clearance term (bare centre distance / r_body)."""
    return success_values(df, "quality_authors")

