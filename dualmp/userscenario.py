"""Scenarios written by hand (YAML or JSON), read like an instance set.

A file holds one scenario (a mapping), a list of them, or a mapping with a
`scenarios:` list.  Keys of a scenario (README "Your own scenarios"):

    bounds: [xmin, xmax, ymin, ymax]        required
    start: [x, y]                           required
    goal: [x, y]                            required
    rectangles: [[x1, y1, x2, y2], ...]     optional (default none)
    drift: none | {regime: sink | rotate_cw | rotate_ccw | weak_shear, <its parameters>}
    goal_tol, body_radius, u_max, dt, horizon    optional: config `robot` section
                                                 (goal_tol 0.5, the families')
    name                                    optional instance id

Drift parameters: sink and weak_shear take a, b, shear; rotate_cw/ccw take
damp, omega (dynamics.Drift).  Malformed input raises ScenarioFileError, one
line naming the file and the key, so the CLI exits with status 2.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .config import defaults
from .dynamics import REGIMES, Drift
from .scenario import InstanceFileError, Scenario, read_instances

SCENARIO_SUFFIXES = (".yaml", ".yml", ".json")
KEYS = ("bounds", "start", "goal", "rectangles", "drift", "goal_tol", "body_radius", "u_max", "dt", "horizon", "name")
DRIFT_PARAMS = {"sink": ("a", "b", "shear"), "weak_shear": ("a", "b", "shear"),
                "rotate_cw": ("damp", "omega"), "rotate_ccw": ("damp", "omega")}
GOAL_TOL = 0.5


class ScenarioFileError(InstanceFileError):
    """A scenario file that cannot be read; the message names the file and the key."""


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _number(v: Any, key: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"key '{key}': expected a number, got {v!r}")
    if positive and not v > 0:
        raise ValueError(f"key '{key}': must be > 0, got {v!r}")
    return float(v)


def _numbers(v: Any, key: str, n: int, what: str) -> list[float]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ValueError(f"key '{key}': expected {what}, got {v!r}")
    return [_number(x, key) for x in v]


def _drift(v: Any) -> Drift:
    if v is None or (isinstance(v, str) and v.lower() == "none"):
        return Drift("sink", a=0.0, b=0.0, shear=0.0)  # the zero field
    if not isinstance(v, dict):
        raise ValueError(f"key 'drift': expected none or a mapping with a regime, got {v!r}")
    regime = v.get("regime")
    if regime not in REGIMES:
        raise ValueError(f"key 'drift.regime': expected one of {', '.join(REGIMES)}, got {regime!r}")
    params = DRIFT_PARAMS[regime]
    bad = sorted(set(v) - set(params) - {"regime"})
    if bad:
        raise ValueError(f"key 'drift.{bad[0]}' is not a parameter of {regime} (known: {', '.join(params)})")
    missing = [k for k in params if k not in v]
    if missing:
        raise ValueError(f"key 'drift.{missing[0]}' is missing ({regime} needs {', '.join(params)})")
    return Drift(regime, **{k: _number(v[k], f"drift.{k}") for k in params})


def scenario_from_dict(d: Any, robot: dict | None = None, instance_id: str = "custom",
                       family: str = "custom", split: str = "eval", index: int = 0) -> Scenario:
    """One Scenario from a hand-written mapping; ValueError naming the bad key."""
    if not isinstance(d, dict):
        raise ValueError(f"a scenario must be a mapping of keys, got {type(d).__name__}")
    bad = sorted(set(map(str, d)) - set(KEYS))
    if bad:
        raise ValueError(f"unknown key '{bad[0]}' (known: {', '.join(KEYS)})")
    for k in ("bounds", "start", "goal"):
        if k not in d:
            raise ValueError(f"key '{k}' is missing")
    b = _numbers(d["bounds"], "bounds", 4, "[xmin, xmax, ymin, ymax]")
    if not (b[0] < b[1] and b[2] < b[3]):
        raise ValueError(f"key 'bounds': need xmin < xmax and ymin < ymax, got {b}")
    start = _numbers(d["start"], "start", 2, "[x, y]")
    goal = _numbers(d["goal"], "goal", 2, "[x, y]")
    rects_in = d.get("rectangles") or []
    if not isinstance(rects_in, (list, tuple)):
        raise ValueError(f"key 'rectangles': expected a list of [x1, y1, x2, y2], got {rects_in!r}")
    rects = []
    for i, q in enumerate(rects_in):
        q = _numbers(q, f"rectangles[{i}]", 4, "[x1, y1, x2, y2]")
        if not (q[0] < q[2] and q[1] < q[3]):
            raise ValueError(f"key 'rectangles[{i}]': need x1 < x2 and y1 < y2, got {q}")
        rects.append(q)
    base = defaults("robot")  # the packaged config's robot, under the given config's
    robot = {**base, **{k: v for k, v in (robot or {}).items() if k in base}}
    vals = {k: _number(d.get(k, robot.get(k, GOAL_TOL)), k, positive=True)
            for k in ("goal_tol", "body_radius", "u_max", "dt")}
    horizon = d.get("horizon", robot["horizon"])
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"key 'horizon': expected a whole number of steps >= 1, got {horizon!r}")
    name = d.get("name", instance_id)
    if not isinstance(name, (str, int)) or not str(name):
        raise ValueError(f"key 'name': expected a non-empty string, got {name!r}")
    return Scenario(bounds=tuple(b), start=start, goal=goal, obstacles=np.array(rects, dtype=float).reshape(-1, 4),
                    drift=_drift(d.get("drift")), horizon=int(horizon), instance_id=str(name), family=family,
                    split=split, index=index, **vals)


def load_scenario_file(path: str | Path, robot: dict | None = None, family: str = "custom",
                       split: str = "eval", start_index: int = 0) -> list[Scenario]:
    """The scenarios of one YAML/JSON file (ids: `name`, else the file stem, numbered
    when the file holds several), with ref_length and difficulty filled in."""
    import yaml

    path = Path(path)
    if not path.exists():
        raise ScenarioFileError(f"scenario file {path} does not exist")
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (OSError, UnicodeDecodeError, ValueError, yaml.YAMLError) as exc:
        kind = "JSON" if path.suffix.lower() == ".json" else "YAML"
        raise ScenarioFileError(f"scenario file {path} is not valid {kind}: {_one_line(exc)}") from None
    items = data.get("scenarios") if isinstance(data, dict) and "scenarios" in data else data
    many = isinstance(items, list)
    items = items if many else [items]
    if not items:
        raise ScenarioFileError(f"scenario file {path} holds no scenario")
    out = []
    for i, d in enumerate(items):
        where = f"{path}" + (f" scenario {i}" if many else "")
        try:
            sc = scenario_from_dict(d, robot, f"{path.stem}-{i:03d}" if many else path.stem, family, split,
                                    start_index + i)
        except ValueError as exc:
            raise ScenarioFileError(f"{where}: {exc}") from None
        out.append(fill_reference(sc))
    return out


def instances_from_files(paths: list[str | Path], robot: dict | None = None, family: str = "custom",
                         split: str = "eval") -> list[Scenario]:
    """The scenarios of several files as one instance set; ScenarioFileError (one line)
    for duplicate names or a scenario without a path for the disc (`routing.path_problem`):
    a benchmark with an impossible query in it is not written at all."""
    from .routing import path_problem

    scenarios: list[Scenario] = []
    for path in paths:
        scenarios += load_scenario_file(path, robot, family, split, start_index=len(scenarios))
    ids = [s.instance_id for s in scenarios]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ScenarioFileError(f"scenario names must be unique: {', '.join(dup[:5])} occur more than once")
    bad = [(s.instance_id, why) for s in scenarios if (why := path_problem(s))]
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise ScenarioFileError(f"scenario {bad[0][0]} is unsolvable: {bad[0][1]}{more}; nothing written")
    return scenarios


def fill_reference(sc: Scenario) -> Scenario:
    """Set ref_length (NaN when the disc has no path into the goal region) and difficulty,
    as the families do."""
    from .metrics import difficulty
    from .routing import goal_region_route

    route = goal_region_route(sc)
    sc.ref_length = route.length if route is not None else math.nan
    sc.difficulty = difficulty(sc)
    return sc


def is_scenario_file(path: str | Path) -> bool:
    return Path(path).suffix.lower() in SCENARIO_SUFFIXES


def load_instances(path: str | Path, robot: dict | None = None) -> list[Scenario]:
    """An instance set (Parquet) or a hand-written scenario file (YAML/JSON), by suffix."""
    return load_scenario_file(path, robot) if is_scenario_file(path) else read_instances(path)
