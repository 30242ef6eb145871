"""Pictures of scenarios and trajectories (matplotlib, headless)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
import numpy as np  # noqa: E402

from ..dynamics import drift_np  # noqa: E402
from ..io import save_figure  # noqa: E402
from ..routing import reference_route  # noqa: E402
from ..scenario import Scenario  # noqa: E402


def draw_scenario(ax, sc: Scenario, quiver_n: int = 17, route: bool = True) -> None:
    """Workspace, rectangles, start, goal (with tolerance), drift quiver and reference route."""
    xmin, xmax, ymin, ymax = sc.bounds
    xs, ys = np.linspace(xmin, xmax, quiver_n), np.linspace(ymin, ymax, quiver_n)
    X, Y = np.meshgrid(xs, ys)
    F = drift_np(np.stack([X, Y], axis=-1), sc.coef)
    ax.quiver(X, Y, F[..., 0], F[..., 1], color="0.6", width=0.0025, zorder=1)
    for x1, y1, x2, y2 in sc.obstacles:
        ax.add_patch(Rectangle((x1, y1), x2 - x1, y2 - y1, facecolor="0.25", edgecolor="k", lw=0.5, zorder=2))
    if route:
        r = reference_route(sc)
        if r is not None:
            ax.plot(r.points[:, 0], r.points[:, 1], "--", color="tab:green", lw=1.2, zorder=3,
                    label=f"reference route, L_ref = {r.length:.2f} m")
    ax.add_patch(Circle(tuple(sc.goal), sc.goal_tol, facecolor="none", edgecolor="tab:red", lw=1.2, zorder=4))
    ax.plot(*sc.start, "o", color="tab:blue", ms=6, zorder=5, label="start")
    ax.plot(*sc.goal, "*", color="tab:red", ms=10, zorder=5, label="goal")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_title(f"{sc.instance_id}  drift: {sc.drift.regime}", fontsize=9)


def draw_trajectory(ax, states: np.ndarray, label: str, color: str = "tab:orange") -> None:
    ax.plot(states[:, 0], states[:, 1], "-", color=color, lw=1.4, zorder=6, label=label)


def save_scenario_figure(sc: Scenario, out: str | Path, trajectories: dict[str, np.ndarray] | None = None) -> None:
    """Write a PNG (and, for a .pdf name, a PDF) picture of one instance."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5.2, 5.2), dpi=130)
    draw_scenario(ax, sc)
    for (name, states), c in zip((trajectories or {}).items(), plt.cm.tab10.colors[1:]):
        draw_trajectory(ax, np.asarray(states), name, c)
    ax.legend(loc="lower right", fontsize=7, framealpha=0.85)
    fig.tight_layout()
    save_figure(fig, out)
    plt.close(fig)
