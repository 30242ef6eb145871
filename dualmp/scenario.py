"""The planning query (a Scenario) and its Parquet row form (docs/data.md)."""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
import pandas as pd

from .dynamics import Drift
from .geometry import Bounds, as_rects

INSTANCE_COLUMNS = (
    "instance_id", "family", "split", "seed", "index",
    "xmin", "xmax", "ymin", "ymax", "start_x", "start_y", "goal_x", "goal_y",
    "obstacles", "regime", "drift_a", "drift_b", "drift_shear", "drift_damp", "drift_omega",
    "u_max", "dt", "horizon", "goal_tol", "body_radius", "ref_length", "difficulty",
)
# Extra columns we add beyond the contract (documented in docs/data.md).
EXTRA_COLUMNS = ("draws",)


@dataclass
class Scenario:
    """One reach–avoid query: workspace, start, goal, rectangles, drift, limits."""

    bounds: Bounds
    start: np.ndarray
    goal: np.ndarray
    obstacles: np.ndarray
    drift: Drift
    u_max: float = 3.0
    dt: float = 0.075
    horizon: int = 900
    goal_tol: float = 0.5
    body_radius: float = 0.25
    instance_id: str = "custom"
    family: str = "custom"
    split: str = "none"
    seed: int = 0
    index: int = 0
    ref_length: float = math.nan
    difficulty: float = math.nan
    draws: int = 1
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.bounds = tuple(float(v) for v in self.bounds)  # type: ignore[assignment]
        self.start = np.asarray(self.start, dtype=float).reshape(2)
        self.goal = np.asarray(self.goal, dtype=float).reshape(2)
        self.obstacles = as_rects(self.obstacles)

    @property
    def coef(self) -> np.ndarray:
        """Drift coefficients of the unified field (dynamics.py)."""
        if "coef" not in self._cache:
            self._cache["coef"] = self.drift.coefficients()
        return self._cache["coef"]

    def cached(self, key: str, make):
        """Per-scenario memo (routes, grids): computed once, reused by every planner."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    # ------------------------------------------------------------ rows
    def to_row(self) -> dict:
        d = self.drift
        return {
            "instance_id": self.instance_id, "family": self.family, "split": self.split,
            "seed": int(self.seed), "index": int(self.index),
            "xmin": self.bounds[0], "xmax": self.bounds[1], "ymin": self.bounds[2], "ymax": self.bounds[3],
            "start_x": float(self.start[0]), "start_y": float(self.start[1]),
            "goal_x": float(self.goal[0]), "goal_y": float(self.goal[1]),
            "obstacles": [[float(v) for v in r] for r in self.obstacles],
            "regime": d.regime, "drift_a": d.a, "drift_b": d.b, "drift_shear": d.shear,
            "drift_damp": d.damp, "drift_omega": d.omega,
            "u_max": float(self.u_max), "dt": float(self.dt), "horizon": int(self.horizon),
            "goal_tol": float(self.goal_tol), "body_radius": float(self.body_radius),
            "ref_length": float(self.ref_length), "difficulty": float(self.difficulty),
            "draws": int(self.draws),
        }

    @classmethod
    def from_row(cls, row) -> "Scenario":
        g = row.get if hasattr(row, "get") else row.__getitem__
        obs = g("obstacles")
        obs = np.array([np.asarray(o, dtype=float) for o in obs]) if len(obs) else np.zeros((0, 4))
        return cls(
            bounds=(g("xmin"), g("xmax"), g("ymin"), g("ymax")),
            start=(g("start_x"), g("start_y")), goal=(g("goal_x"), g("goal_y")),
            obstacles=obs,
            drift=Drift(str(g("regime")), float(g("drift_a")), float(g("drift_b")), float(g("drift_shear")),
                        float(g("drift_damp")), float(g("drift_omega"))),
            u_max=float(g("u_max")), dt=float(g("dt")), horizon=int(g("horizon")),
            goal_tol=float(g("goal_tol")), body_radius=float(g("body_radius")),
            instance_id=str(g("instance_id")), family=str(g("family")), split=str(g("split")),
            seed=int(g("seed")), index=int(g("index")),
            ref_length=float(g("ref_length")), difficulty=float(g("difficulty")),
            draws=int(row["draws"]) if "draws" in row else 1,
        )


class InstanceFileError(ValueError):
    """A Parquet file that is not a readable instance set; the message names it."""


def instances_frame(scenarios: list[Scenario]) -> pd.DataFrame:
    return pd.DataFrame([s.to_row() for s in scenarios], columns=list(INSTANCE_COLUMNS + EXTRA_COLUMNS))


def write_instances(scenarios: list[Scenario], path: str | Path) -> None:
    """Write an instance set; byte-identical for identical scenarios."""
    from .io import write_parquet

    write_parquet(instances_frame(scenarios), path)  # atomic: a killed job leaves no half file


def read_table(path: str | Path, required: tuple[str, ...], what: str) -> pd.DataFrame:
    """Read a Parquet file, failing with the file name and missing columns."""
    path = Path(path)
    if not path.exists():
        raise InstanceFileError(f"{what} file {path} does not exist")
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise InstanceFileError(f"{what} file {path} is not a readable Parquet file ({exc.__class__.__name__}: {exc})") from None
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise InstanceFileError(f"{what} file {path} lacks the columns: {', '.join(missing)}")
    return df


def read_instances(path: str | Path) -> list[Scenario]:
    df = read_table(path, INSTANCE_COLUMNS, "instance")
    return [Scenario.from_row(r) for r in df.to_dict("records")]
