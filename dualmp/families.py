"""The six benchmark families (docs/spec.md §Families), deterministic per (family, split seed, index).

Each generator draws one layout from an rng; `generate_instance` redraws until
the layout is valid (start and goal clear of every rectangle by more than the
body radius, and a collision-free path for the robot disc exists) and records
how many draws that took.  The rng of an instance depends only on
(split seed, family code, index), so instances can be generated in any order,
in parallel shards, and reproduce exactly.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .dynamics import Drift
from .geometry import min_signed_distance
from .metrics import difficulty
from .routing import reference_route
from .scenario import Scenario

FAMILIES = ("LS", "DC", "SW", "MB", "LSM", "BT")
# Stable per-family stream codes (the "per-family offset" of the seeds).
FAMILY_CODE = {f: 1000 + i for i, f in enumerate(FAMILIES)}


class GenerationError(RuntimeError):
    """No valid layout within the draw limit."""


@dataclass(frozen=True)
class Layout:
    bounds: tuple[float, float, float, float]
    start: tuple[float, float]
    goal: tuple[float, float]
    goal_tol: float
    obstacles: np.ndarray


def _u(rng: np.random.Generator, lo_hi) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi))


def _rect_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two axis-aligned rectangles (0 when they overlap)."""
    dx = max(0.0, max(a[0], b[0]) - min(a[2], b[2]))
    dy = max(0.0, max(a[1], b[1]) - min(a[3], b[3]))
    return float(np.hypot(dx, dy))


def _random_boxes(rng: np.random.Generator, p: dict, start, goal) -> np.ndarray | None:
    """Boxes placed one by one; None when one cannot be placed (the draw is rejected)."""
    n = int(rng.integers(p["n_boxes"][0], p["n_boxes"][1] + 1))
    lo, hi = p["center_range"]
    ends = np.array([start, goal], dtype=float)
    boxes: list[np.ndarray] = []
    for _ in range(n):
        for _try in range(int(p.get("place_tries", 200))):
            w, h = _u(rng, p["side"]), _u(rng, p["side"])
            cx, cy = _u(rng, (lo, hi)), _u(rng, (lo, hi))
            box = np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])
            if min_signed_distance(ends, box[None]).min() < p["keep_start_goal"]:
                continue
            if any(_rect_gap(box, o) < p["keep_between"] for o in boxes):
                continue
            boxes.append(box)
            break
        else:
            return None
    return np.array(boxes)


def _std(p: dict) -> dict:
    return dict(bounds=tuple(p["bounds"]), start=tuple(p["start"]), goal=tuple(p["goal"]), goal_tol=p["goal_tol"])


def gen_boxes(rng: np.random.Generator, p: dict) -> Layout | None:
    """LS and DC: random axis-aligned boxes."""
    obs = _random_boxes(rng, p, p["start"], p["goal"])
    return None if obs is None else Layout(obstacles=obs, **_std(p))


def _wall_with_gap_h(y: float, t: float, gap_c: float, gap_w: float, x0: float, x1: float) -> list[list[float]]:
    """A horizontal wall of thickness t from x0 to x1 with a gap centred at gap_c."""
    out = []
    if gap_c - gap_w / 2 > x0:
        out.append([x0, y - t / 2, gap_c - gap_w / 2, y + t / 2])
    if gap_c + gap_w / 2 < x1:
        out.append([gap_c + gap_w / 2, y - t / 2, x1, y + t / 2])
    return out


def gen_serial_walls(rng: np.random.Generator, p: dict) -> Layout:
    """SW: 2–4 full-width walls at fixed rows, gaps alternating left and right."""
    xmin, xmax = p["bounds"][0], p["bounds"][1]
    k = int(rng.integers(p["n_walls"][0], p["n_walls"][1] + 1))
    rows = np.sort(rng.choice(np.asarray(p["rows"], dtype=float), size=k, replace=False))[::-1]
    side = 1.0 if rng.random() < 0.5 else -1.0
    obs: list[list[float]] = []
    for y in rows:
        t, gw = _u(rng, p["thickness"]), _u(rng, p["gap_width"])
        gc = side * _u(rng, p["gap_offset"])
        obs += _wall_with_gap_h(float(y), t, gc, gw, xmin, xmax)
        side = -side
    return Layout(obstacles=np.array(obs), **_std(p))


def gen_maze(rng: np.random.Generator, p: dict) -> Layout:
    """MB: four vertical walls with one gap each, up to three horizontal walls."""
    xmin, xmax, ymin, ymax = p["bounds"]
    t = p["thickness"]
    obs: list[list[float]] = []
    for x in p["vertical_x"]:
        gh, gc = _u(rng, p["v_gap"]), _u(rng, p["gap_center"])
        if gc - gh / 2 > ymin:
            obs.append([x - t / 2, ymin, x + t / 2, gc - gh / 2])
        if gc + gh / 2 < ymax:
            obs.append([x - t / 2, gc + gh / 2, x + t / 2, ymax])
    for y in p["horizontal_y"]:
        if rng.random() < p["p_horizontal"]:
            gw, gc = _u(rng, p["h_gap"]), _u(rng, p["gap_center"])
            obs += _wall_with_gap_h(float(y), t, gc, gw, xmin, xmax)
    return Layout(obstacles=np.array(obs), **_std(p))


def gen_bugtrap(rng: np.random.Generator, p: dict) -> Layout:
    """BT: a square trap around the goal region with one opening on a random side."""
    s, t = _u(rng, p["side"]), _u(rng, p["thickness"])
    cx, cy = _u(rng, p["center_x"]), _u(rng, p["center_y"])
    ow = _u(rng, p["opening"])
    x0, y0, x1, y1 = cx - s / 2, cy - s / 2, cx + s / 2, cy + s / 2
    walls = {
        "bottom": [x0, y0, x1, y0 + t], "top": [x0, y1 - t, x1, y1],
        "left": [x0, y0 + t, x0 + t, y1 - t], "right": [x1 - t, y0 + t, x1, y1 - t],
    }
    side = ("bottom", "top", "left", "right")[int(rng.integers(4))]
    # the opening lies anywhere along the inner span of its wall
    inner = s - 2 * t
    oc = _u(rng, (-(inner - ow) / 2, (inner - ow) / 2)) if inner > ow else 0.0
    w = walls.pop(side)
    if side in ("bottom", "top"):
        c = cx + oc
        pieces = [[w[0], w[1], c - ow / 2, w[3]], [c + ow / 2, w[1], w[2], w[3]]]
    else:
        c = cy + oc
        pieces = [[w[0], w[1], w[2], c - ow / 2], [w[0], c + ow / 2, w[2], w[3]]]
    obs = list(walls.values()) + [q for q in pieces if q[2] > q[0] and q[3] > q[1]]
    return Layout(obstacles=np.array(obs), **_std(p))


def gen_slalom(rng: np.random.Generator, p: dict) -> Layout:
    """LSM: ten barrier rows of alternating side, each with an offset blocker."""
    side = 1.0 if rng.random() < 0.5 else -1.0
    obs: list[list[float]] = []
    for row in p["rows"]:
        cx, w, h = side * _u(rng, p["barrier_center"]), _u(rng, p["barrier_width"]), _u(rng, p["barrier_height"])
        obs.append([cx - w / 2, row - h / 2, cx + w / 2, row + h / 2])
        bw, bh = p["blocker_size"]
        bx, by = -side * _u(rng, p["blocker_center"]), row - _u(rng, p["blocker_drop"])
        obs.append([bx - bw / 2, by - bh / 2, bx + bw / 2, by + bh / 2])
        side = -side
    return Layout(obstacles=np.array(obs), **_std(p))


GENERATORS: dict[str, Callable[[np.random.Generator, dict], Layout | None]] = {
    "LS": gen_boxes, "DC": gen_boxes, "SW": gen_serial_walls,
    "MB": gen_maze, "LSM": gen_slalom, "BT": gen_bugtrap,
}


def draw_drift(rng: np.random.Generator, regimes: list[str], p: dict) -> Drift:
    """One drift regime and its parameters (docs/spec.md §Drift regimes, ranges from the config)."""
    regime = regimes[int(rng.integers(len(regimes)))]
    q = p[regime]
    if regime == "sink":
        return Drift("sink", a=_u(rng, q["a"]), b=_u(rng, q["b"]), shear=_u(rng, q["s"]))
    if regime in ("rotate_cw", "rotate_ccw"):
        return Drift(regime, damp=_u(rng, q["d"]), omega=_u(rng, q["omega"]))
    return Drift("weak_shear", a=_u(rng, q["a"]), b=_u(rng, q["b"]), shear=_u(rng, q["s"]))


def generate_instance(family: str, split: str, seed: int, index: int, cfg: dict) -> Scenario:
    """The valid instance `index` of (family, split); `cfg` is the whole (validated) config."""
    if family not in GENERATORS:
        raise ValueError(f"unknown family {family!r}; expected one of {FAMILIES}")
    p = cfg["family_params"][family]
    robot = cfg["robot"]
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), FAMILY_CODE[family], int(index)]))
    max_draws = int(cfg["max_draws"])
    for draw in range(1, max_draws + 1):
        layout = GENERATORS[family](rng, p)
        drift = draw_drift(rng, p["regimes"], cfg["drift"])
        if layout is None:
            continue
        sc = Scenario(
            bounds=layout.bounds, start=layout.start, goal=layout.goal, obstacles=layout.obstacles,
            drift=drift, u_max=robot["u_max"], dt=robot["dt"], horizon=robot["horizon"],
            goal_tol=layout.goal_tol, body_radius=robot["body_radius"],
            instance_id=f"{family}-{split}-{index:04d}", family=family, split=split,
            seed=int(seed), index=int(index), draws=draw,
        )
        if len(sc.obstacles) and (min_signed_distance(np.stack([sc.start, sc.goal]), sc.obstacles) <= sc.body_radius).any():
            continue
        route = reference_route(sc)
        if route is None:
            continue
        sc.ref_length = route.length
        sc.difficulty = difficulty(sc)
        return sc
    raise GenerationError(f"{family} {split} index {index}: no valid layout in {max_draws} draws")


def generate_split(family: str, split: str, cfg: dict) -> list[Scenario]:
    s = cfg["splits"][split]
    return [generate_instance(family, split, s["seed"], i, cfg) for i in range(int(s["count"]))]
