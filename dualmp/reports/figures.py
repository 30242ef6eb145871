"""Pictures of scenarios and trajectories (matplotlib, headless).

Drawing conventions shared by every trajectory picture: axes in metres, the
obstacles drawn together with their inflation by the robot disc (the set the
disc *centre* must avoid, a rectangle grown by the body radius with rounded
corners), so a path that touches a shaded rim is exactly a path whose disc
touches the obstacle; the legend sits outside the workspace so it hides
nothing.  Figure sizes are fixed (no tight bounding box) so a PNG's pixel size
is known in advance.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, FancyBboxPatch, Rectangle  # noqa: E402
import numpy as np  # noqa: E402

from ..dynamics import drift_np  # noqa: E402
from ..io import atomic_path  # noqa: E402
from ..routing import reference_route  # noqa: E402
from ..scenario import Scenario  # noqa: E402

# one colour per planner, the same in every picture
PLANNER_COLORS = {
    "NN": "tab:purple", "CBF": "tab:green", "MPC": "tab:blue", "DMP-CBF": "tab:olive",
    "DMP-MPC": "tab:orange", "DMP-Warm": "tab:red", "DMP-CBF-Gate": "tab:cyan",
    "DMP-MPC-Gate": "tab:brown", "DMP-Warm-Gate": "tab:pink",
}
OBSTACLE = "0.25"
INFLATED = "#f2b8b8"
SHOW_SIZE_IN = (7.0, 5.0)  # `dualmp show`: workspace square on the left, legend on the right
SHOW_DPI = 150


# tab20b's darker shades: none of them is a colour of PLANNER_COLORS
EXTRA_COLORS = ("#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#5254a3", "#8ca252", "#bd9e39",
                "#ad494a", "#a55194", "#6b6ecf", "#b5cf6b")


def planner_color(name: str, k: int = 0) -> str:
    return PLANNER_COLORS.get(name, EXTRA_COLORS[k % len(EXTRA_COLORS)])


def planner_styles(names: Sequence[str]) -> dict[str, tuple[str, bool]]:
    """name → (colour, filled marker): a ``-paper`` configuration takes the colour of
    the one it mirrors with an open marker, so the paper profile sits visibly beside
    ours; other names without a colour of their own take the extra palette in order."""
    out, extra = {}, 0
    for n in names:
        base = n.removesuffix("-paper")
        if base in PLANNER_COLORS:
            out[n] = (PLANNER_COLORS[base], n == base)
        else:
            out[n] = (EXTRA_COLORS[extra % len(EXTRA_COLORS)], True)
            extra += 1
    return out


def save_figure(fig, out: str | Path, dpi: int = SHOW_DPI, pdf: bool = False) -> list[Path]:
    """Write the PNG (and, with ``pdf``, a PDF beside it) atomically: a killed job
    leaves no half-written picture."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = [out] + ([out.with_suffix(".pdf")] if pdf and out.suffix != ".pdf" else [])
    for p in paths:
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=dpi)
    return paths


def draw_obstacles(ax, sc: Scenario, inflate: bool = True) -> None:
    """Rectangles, and beneath them (``inflate``) the rectangles grown by the body radius."""
    r = float(sc.body_radius)
    for x1, y1, x2, y2 in sc.obstacles:
        if inflate and r > 0:
            ax.add_patch(FancyBboxPatch((x1, y1), x2 - x1, y2 - y1, boxstyle=f"round,pad={r},rounding_size={r}",
                                        facecolor=INFLATED, edgecolor="none", zorder=1.5))
        ax.add_patch(Rectangle((x1, y1), x2 - x1, y2 - y1, facecolor=OBSTACLE, edgecolor="k", lw=0.4, zorder=2))


def draw_scenario(ax, sc: Scenario, quiver_n: int = 15, route: bool = True, inflate: bool = True,
                  title: str | None = None, fontsize: float = 9) -> None:
    """Workspace, obstacles (inflated by the disc), start, goal (with tolerance),
    drift quiver and reference route; axis labels in metres."""
    xmin, xmax, ymin, ymax = sc.bounds
    if quiver_n:
        xs, ys = np.linspace(xmin, xmax, quiver_n), np.linspace(ymin, ymax, quiver_n)
        X, Y = np.meshgrid(xs, ys)
        F = drift_np(np.stack([X, Y], axis=-1), sc.coef)
        ax.quiver(X, Y, F[..., 0], F[..., 1], color="0.72", width=0.003, zorder=1)
    draw_obstacles(ax, sc, inflate)
    if route:
        r = reference_route(sc)
        if r is not None:
            ax.plot(r.points[:, 0], r.points[:, 1], "--", color="0.35", lw=1.0, zorder=3,
                    label=f"reference route ({r.length:.1f} m)")
    ax.add_patch(Circle(tuple(sc.goal), sc.goal_tol, facecolor="none", edgecolor="tab:red", lw=1.0, zorder=4))
    ax.plot(*sc.start, "o", color="k", ms=5, zorder=7, label="start")
    ax.plot(*sc.goal, "*", color="tab:red", ms=9, zorder=7, label="goal")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)", fontsize=fontsize)
    ax.set_ylabel("y (m)", fontsize=fontsize)
    ax.tick_params(labelsize=fontsize - 1)
    ax.set_title(title if title is not None else f"{sc.instance_id}, drift: {sc.drift.regime}", fontsize=fontsize)


def draw_trajectory(ax, states: np.ndarray, label: str, color: str = "tab:orange", success: bool | None = None,
                    lw: float = 1.5) -> None:
    """The executed path; a failed one ends in a cross."""
    s = np.asarray(states, dtype=float).reshape(-1, 2)
    ax.plot(s[:, 0], s[:, 1], "-", color=color, lw=lw, zorder=6, label=label)
    if success is False and len(s):
        ax.plot(*s[-1], "x", color=color, ms=7, mew=2, zorder=6)


def inflation_handle(sc: Scenario):
    """A legend entry for the inflated rims."""
    return Rectangle((0, 0), 1, 1, facecolor=INFLATED, edgecolor="none",
                     label=f"obstacle grown by the disc ({sc.body_radius:g} m)")


def legend_outside(fig, ax, handles: Sequence | None = None, where: str = "right", fontsize: float = 8,
                   ncol: int = 1) -> None:
    """The legend beside (``right``) or below (``bottom``) the workspace, never on it."""
    h, l = ax.get_legend_handles_labels()
    if handles:
        h, l = h + list(handles), l + [x.get_label() for x in handles]
    if where == "right":
        fig.legend(h, l, loc="center left", bbox_to_anchor=(0.65, 0.5), fontsize=fontsize, frameon=False)
    else:
        fig.legend(h, l, loc="lower center", ncol=ncol, fontsize=fontsize, frameon=False)


def save_scenario_figure(sc: Scenario, out: str | Path, trajectories: Mapping[str, np.ndarray] | None = None,
                         success: Mapping[str, bool] | None = None, labels: Mapping[str, str] | None = None,
                         title: str | None = None) -> Path:
    """One instance, optionally with planners' trajectories, as a PNG of
    SHOW_SIZE_IN × SHOW_DPI pixels (1050 × 750): workspace left, legend right."""
    fig = plt.figure(figsize=SHOW_SIZE_IN)
    ax = fig.add_axes((0.11, 0.10, 0.52, 0.81))
    draw_scenario(ax, sc, title=title)
    for k, (name, states) in enumerate((trajectories or {}).items()):
        draw_trajectory(ax, states, (labels or {}).get(name, name), planner_color(name, k),
                        (success or {}).get(name))
    legend_outside(fig, ax, [inflation_handle(sc)], "right")
    path = save_figure(fig, out)[0]
    plt.close(fig)
    return path


def crop_limits(points: Iterable[np.ndarray], bounds: Sequence[float], margin: float = 1.5) -> tuple[float, ...]:
    """A square window around ``points`` (plus ``margin`` m), inside the workspace."""
    p = np.vstack([np.asarray(q, dtype=float).reshape(-1, 2) for q in points])
    p = p[np.isfinite(p).all(axis=1)]
    lo, hi = p.min(axis=0) - margin, p.max(axis=0) + margin
    side = float(max(hi - lo))
    c = (lo + hi) / 2
    xmin, xmax, ymin, ymax = bounds
    side = min(side, xmax - xmin, ymax - ymin)
    cx = float(np.clip(c[0], xmin + side / 2, xmax - side / 2))
    cy = float(np.clip(c[1], ymin + side / 2, ymax - side / 2))
    return cx - side / 2, cx + side / 2, cy - side / 2, cy + side / 2
