"""How far an instance lies outside the instances an S1 model was trained on.

A cross-family S1 (trained on one family, run on another) fails often and
costs the MC its rollout before S2 is called.  The MC's guard
(``dual.ood_threshold``, docs/dual.md) asks *before* running S1 whether the
query looks like the training instances, per instance, so the decision is
the same whatever order or shard the instance is solved in.

The descriptor is a handful of layout and drift features that do not depend
on where the obstacles are (a family draws its boxes anywhere; what differs
between families is how many, how large, how elongated, the workspace size
and the drift regimes).  At training time the per-feature mean and standard
deviation over the training instances are stored in the checkpoint
(``profile``); an instance's score is its largest |z| over the features.  A
standard deviation below ``STD_FLOOR`` (a constant feature, a regime absent
from training) is floored, so a value the model never saw scores large.
"""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from ..scenario import Scenario

FORMAT = "dualmp-s1-ood"
REGIMES = ("sink", "rotate_cw", "rotate_ccw", "weak_shear")
FEATURES = ("log_extent", "n_obstacles", "area_fraction", "log_aspect", "short_side", "long_side",
            "start_goal", "log_detour", *(f"regime_{r}" for r in REGIMES))
STD_FLOOR = 0.05


def descriptor(sc: Scenario) -> np.ndarray:
    """The instance's features, in ``FEATURES`` order (workspace-relative lengths)."""
    xmin, xmax, ymin, ymax = sc.bounds
    extent = max(xmax - xmin, ymax - ymin)
    obs = np.asarray(sc.obstacles, dtype=float).reshape(-1, 4)
    w, h = obs[:, 2] - obs[:, 0], obs[:, 3] - obs[:, 1]
    short, long_ = np.minimum(w, h), np.maximum(w, h)
    area = float(np.sum(w * h)) / ((xmax - xmin) * (ymax - ymin))
    aspect = float(np.median(np.log(long_ / np.maximum(short, 1e-9)))) if len(obs) else 0.0
    sg = float(np.linalg.norm(np.asarray(sc.goal) - np.asarray(sc.start)))
    ref = float(sc.ref_length)
    detour = math.log(ref / sg) if math.isfinite(ref) and ref > 0 and sg > 0 else 0.0
    regime = getattr(sc.drift, "regime", "")
    return np.array([
        math.log(extent), float(len(obs)), area, aspect,
        float(np.median(short)) / extent if len(obs) else 0.0,
        float(np.max(long_)) / extent if len(obs) else 0.0,
        sg / extent, detour, *(float(regime == r) for r in REGIMES),
    ], dtype=float)


def fit_profile(scenarios: Iterable[Scenario]) -> dict:
    """Per-feature statistics of the training instances (plain types: checkpoint-safe)."""
    scs = list(scenarios)
    if not scs:
        raise ValueError("an OOD profile needs at least one training instance")
    X = np.stack([descriptor(s) for s in scs])
    families = sorted({str(s.family) for s in scs})
    return {"format": FORMAT, "features": list(FEATURES), "mean": X.mean(0).tolist(), "std": X.std(0).tolist(),
            "std_floor": STD_FLOOR, "instances": len(scs), "families": families}


def score(profile: dict, sc: Scenario) -> float:
    """The largest |z| of the instance's features against the profile (0: the training mean)."""
    if profile.get("format") != FORMAT or list(profile.get("features", [])) != list(FEATURES):
        raise ValueError("the checkpoint's OOD profile is of another format; retrain the model")
    mean, std = np.asarray(profile["mean"]), np.asarray(profile["std"])
    z = np.abs(descriptor(sc) - mean) / np.maximum(std, float(profile["std_floor"]))
    return float(z.max())
