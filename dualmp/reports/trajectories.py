"""What a planner actually did on one instance: its trajectory and scores, drawn.

Input: the evaluation's ``{results_dir}/{family}/{planner}.parquet`` (one
result row per instance, ``solve.RESULT_COLUMNS``) and
``{trajectories_dir}/{family}/{planner}.parquet`` (``solve.TRAJECTORY_COLUMNS``).
Output: ``dualmp show`` overlays, the family figures (paper appendix
"Visualising the Benchmark Families": MPC beside DMP-MPC), and the
quality-visuals figure (appendix "Visualising Trajectory Quality": NN, CBF
and MPC on one scenario with Q and its three terms).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..scenario import Scenario, read_table  # noqa: E402
from .figures import (crop_limits, draw_scenario, draw_trajectory, inflation_handle, legend_outside,  # noqa: E402
                      planner_color, save_figure, save_scenario_figure)

RUN_COLUMNS = ("instance_id", "success", "status", "quality", "eta_path", "eta_smooth", "eta_clear",
               "runtime_ms", "solved_by", "reached_goal", "collision_free")
PAPER_NAMES = {"NN": "S1-NN", "CBF": "S2-CBF", "MPC": "S2-MPC"}
FAMILY_NAMES = {"LS": "Large sparse", "DC": "Dense clutter", "SW": "Serial walls", "MB": "Maze branching",
                "LSM": "Long slalom", "BT": "Bugtrap"}


@dataclass(frozen=True)
class Run:
    """One planner's rollout on one instance, as the evaluation recorded it."""

    planner: str
    states: np.ndarray
    success: bool
    status: str
    quality: float
    eta_path: float
    eta_smooth: float
    eta_clear: float
    runtime_ms: float
    solved_by: str
    reached_goal: bool = False
    collision_free: bool = False

    def failure(self) -> str:
        """Why a rollout failed, in words (its status can say 'reached' when the strict check failed)."""
        if not self.collision_free:
            return "collision"
        if not self.reached_goal:
            return "goal not reached" if self.status in ("reached", "running") else self.status
        return self.status

    def label(self) -> str:
        if self.success:
            return f"{self.planner}: Q = {self.quality:.3f}, {self.runtime_ms:.0f} ms"
        return f"{self.planner}: failed ({self.failure()})"


def resolve_index(index: int, count: int) -> tuple[int, str]:
    """The instance index actually used: ``index`` itself, or ``index mod count``
    when the split is smaller (a tiny config); the note says which, for captions."""
    if count <= 0:
        raise ValueError("the instance set is empty")
    if index < 0:
        raise ValueError(f"instance index must be >= 0, got {index}")
    if index < count:
        return index, ""
    used = index % count
    return used, f"index {index} requested, this run has {count} eval instances: showing index {index} mod {count} = {used}"


def load_runs(results_dir: str | Path, trajectories_dir: str | Path, family: str, planners: Sequence[str],
              instance_id: str) -> dict[str, Run]:
    """planner → Run for one instance; a missing file or instance names what is missing."""
    runs = {}
    for pl in planners:
        rp = Path(results_dir) / family / f"{pl}.parquet"
        tp = Path(trajectories_dir) / family / f"{pl}.parquet"
        for p, what in ((rp, "result"), (tp, "trajectory")):
            if not p.is_file():
                raise FileNotFoundError(f"no {what} file for planner {pl} of family {family}: {p} does not exist")
        res = read_table(rp, RUN_COLUMNS, "result")
        trj = read_table(tp, ("instance_id", "x", "y"), "trajectory")
        r = res[res["instance_id"] == instance_id]
        t = trj[trj["instance_id"] == instance_id]
        if r.empty or t.empty:
            raise ValueError(f"planner {pl}: instance {instance_id} is not in {rp if r.empty else tp}")
        r, t = r.iloc[0], t.iloc[0]
        runs[pl] = Run(pl, np.stack([np.asarray(t["x"], float), np.asarray(t["y"], float)], axis=1),
                       bool(r["success"]), str(r["status"]), float(r["quality"]), float(r["eta_path"]),
                       float(r["eta_smooth"]), float(r["eta_clear"]), float(r["runtime_ms"]), str(r["solved_by"]),
                       bool(r["reached_goal"]), bool(r["collision_free"]))
    return runs


def default_trajectories_dir(results_dir: str | Path) -> Path:
    """``data/results`` → ``data/trajectories`` (the workflow's layout)."""
    return Path(results_dir).parent / "trajectories"


def show_instance(instances: str | Path, index: int, out: str | Path, results_dir: str | Path | None = None,
                  planners: Sequence[str] = (), trajectories_dir: str | Path | None = None) -> Path:
    """Draw instance ``index`` of an instance file, overlaid with the evaluated
    trajectories of ``planners`` (from ``results_dir``) — ``dualmp show`` from Python.
    ``instances`` is a Parquet instance set or a hand-written scenario file."""
    from ..userscenario import load_instances

    scenarios = load_instances(instances)
    if not 0 <= index < len(scenarios):
        raise IndexError(f"index {index} out of range: {instances} holds {len(scenarios)} instances")
    sc = scenarios[index]
    if not planners:
        return save_scenario_figure(sc, out)
    if results_dir is None:
        raise ValueError("trajectories need results_dir (e.g. data/results)")
    runs = load_runs(results_dir, trajectories_dir or default_trajectories_dir(results_dir), sc.family,
                     list(planners), sc.instance_id)
    return save_scenario_figure(sc, out, {p: r.states for p, r in runs.items()},
                                {p: r.success for p, r in runs.items()}, {p: r.label() for p, r in runs.items()})


# ---------------------------------------------------------------- the family figures
def draw_family(ax, sc: Scenario, runs: dict[str, Run], fontsize: float = 8) -> None:
    name = FAMILY_NAMES.get(sc.family, sc.family)
    draw_scenario(ax, sc, quiver_n=13, title=f"{name} ({sc.family}): {sc.instance_id}", fontsize=fontsize)
    for k, (pl, r) in enumerate(runs.items()):
        draw_trajectory(ax, r.states, r.label(), planner_color(pl, k), r.success, lw=1.6 - 0.4 * k)


def family_figure(sc: Scenario, runs: dict[str, Run], out: str | Path) -> list[Path]:
    """One family's instance with its MPC and DMP-MPC trajectories (PNG + PDF)."""
    fig = plt.figure(figsize=(7.0, 5.0))
    ax = fig.add_axes((0.11, 0.10, 0.52, 0.81))
    draw_family(ax, sc, runs, fontsize=9)
    legend_outside(fig, ax, [inflation_handle(sc)], "right", fontsize=8)
    paths = save_figure(fig, out, pdf=True)
    plt.close(fig)
    return paths


def families_grid(panels: list[tuple[Scenario, dict[str, Run]]], out: str | Path) -> list[Path]:
    """The paper's appendix figure: every family's instance in a grid of up to
    three columns, one shared legend below (PNG + PDF)."""
    n = len(panels)
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    height = 2.55 * nrow + 0.6
    fig, axes = plt.subplots(nrow, ncol, figsize=(7.0, height), squeeze=False)
    for ax, (sc, runs) in zip(axes.flat, panels):
        draw_family(ax, sc, runs, fontsize=7.5)
        scores = " · ".join(f"{p} Q {r.quality:.2f}" if r.success else f"{p} failed" for p, r in runs.items())
        ax.set_title(f"{FAMILY_NAMES.get(sc.family, sc.family)} ({sc.family}), {sc.instance_id}\n{scores}",
                     fontsize=7.5)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    first = axes.flat[0]
    h, l = first.get_legend_handles_labels()
    keep = [(hh, ll.split(":")[0]) for hh, ll in zip(h, l) if not ll.startswith("reference")]
    ref = [hh for hh, ll in zip(h, l) if ll.startswith("reference")]
    hs = [k[0] for k in keep] + ref[:1] + [inflation_handle(panels[0][0])]
    ls = [k[1] for k in keep] + (["reference route"] if ref else []) + [hs[-1].get_label()]
    fig.legend(hs, ls, loc="lower center", ncol=3, fontsize=7.5, frameon=False)
    fig.subplots_adjust(left=0.09, right=0.98, top=1 - 0.38 / height, bottom=0.95 / height, wspace=0.35,
                        hspace=0.45)
    paths = save_figure(fig, out, pdf=True)
    plt.close(fig)
    return paths


# ---------------------------------------------------------------- the quality-visuals figure
TERMS = (("eta_path", "η_path"), ("eta_smooth", "η_smooth"), ("eta_clear", "η_clear"), ("quality", "Q"))


def quality_figure(sc: Scenario, runs: dict[str, Run], out: str | Path, note: str = "") -> list[Path]:
    """NN, CBF and MPC side by side on one scenario (top: trajectories in one
    shared window; bottom: Q and its three terms as bars), PNG + PDF."""
    n = len(runs)
    fig = plt.figure(figsize=(7.0, 4.6))
    gs = fig.add_gridspec(2, n, height_ratios=[3.0, 1.0], left=0.11, right=0.98, top=0.84 if note else 0.89,
                          bottom=0.08, wspace=0.28, hspace=0.42)
    win = crop_limits([sc.start[None], sc.goal[None], *[r.states for r in runs.values()]], sc.bounds, 1.5)
    letters = "abcdefgh"
    for k, (pl, r) in enumerate(runs.items()):
        ax = fig.add_subplot(gs[0, k])
        head = f"({letters[k]}) {PAPER_NAMES.get(pl, pl)}"
        head += f": Q = {r.quality:.3f}" if r.success else f": failed ({r.failure()})"
        draw_scenario(ax, sc, quiver_n=0, route=False, title=head, fontsize=8)
        draw_trajectory(ax, r.states, pl, planner_color(pl, k), r.success)
        ax.set_xlim(win[0], win[1])
        ax.set_ylim(win[2], win[3])
        if k:
            ax.set_ylabel("")
        bx = fig.add_subplot(gs[1, k])
        vals = [getattr(r, key) for key, _ in TERMS]
        bx.barh(range(len(TERMS)), [v if math.isfinite(v) else 0 for v in vals], color=planner_color(pl, k),
                height=0.65)
        for i, v in enumerate(vals):
            if not math.isfinite(v):
                bx.text(0.02, i, "n/a (failed)", va="center", fontsize=7)
            elif v > 0.8:
                bx.text(v - 0.02, i, f"{v:.3f}", va="center", ha="right", fontsize=7, color="white")
            else:
                bx.text(v + 0.02, i, f"{v:.3f}", va="center", fontsize=7)
        bx.set_yticks(range(len(TERMS)), [lab for _, lab in TERMS] if k == 0 else [""] * len(TERMS), fontsize=7.5)
        bx.invert_yaxis()
        bx.set_xlim(0, 1)
        bx.tick_params(axis="x", labelsize=7)
        bx.grid(axis="x", alpha=0.3)
    fig.suptitle(f"{sc.instance_id} ({FAMILY_NAMES.get(sc.family, sc.family)}, drift: {sc.drift.regime})"
                 + (f"\n{note}" if note else ""), fontsize=8.5)
    paths = save_figure(fig, out, pdf=True)
    plt.close(fig)
    return paths
