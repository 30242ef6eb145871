"""Trajectory pictures (reports/trajectories.py) and `dualmp show` with overlays."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from dualmp.cli import main
from dualmp.planners.base import Rollout
from dualmp.reports.trajectories import (families_grid, family_figure, load_runs, quality_figure, resolve_index,
                                         show_instance)
from dualmp.routing import reference_route
from dualmp.scenario import read_instances
from dualmp.solve import RESULT_COLUMNS, TRAJECTORY_COLUMNS, result_row, trajectory_row


def _densify(points: np.ndarray, step: float = 0.2) -> np.ndarray:
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (b - a) * np.linspace(0, 1, n + 1)[1:, None])
    return np.vstack(out)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, root):
    """An LS eval file (3 instances) and results/trajectories of two made-up planners:
    'MPC' follows the reference route, 'NN' drives straight at the goal."""
    d = tmp_path_factory.mktemp("run")
    inst = d / "instances/LS/eval.parquet"
    assert main(["instances", "--family", "LS", "--split", "eval", "--config", str(root / "config/config.yaml"),
                 str(root / "config/test.yaml"), "--out", str(inst)]) == 0
    scs = read_instances(inst)
    for pl in ("MPC", "NN"):
        rows, trajs = [], []
        for sc in scs:
            pts = reference_route(sc).points if pl == "MPC" else np.stack([sc.start, sc.goal])
            states = _densify(np.asarray(pts, float))
            ro = Rollout(states, np.zeros((len(states) - 1, 2)), "reached", pl, 0.05)
            rows.append(result_row(sc, ro, pl))
            trajs.append(trajectory_row(sc, ro, pl))
        for sub, data, cols in (("results", rows, RESULT_COLUMNS), ("trajectories", trajs, TRAJECTORY_COLUMNS)):
            (d / sub / "LS").mkdir(parents=True, exist_ok=True)
            pd.DataFrame(data, columns=list(cols)).to_parquet(d / sub / "LS" / f"{pl}.parquet")
    return d


def test_load_runs_reads_the_recorded_scores(run_dir):
    runs = load_runs(run_dir / "results", run_dir / "trajectories", "LS", ["MPC", "NN"], "LS-eval-0001")
    res = pd.read_parquet(run_dir / "results/LS/MPC.parquet").set_index("instance_id").loc["LS-eval-0001"]
    r = runs["MPC"]
    assert r.success == bool(res["success"]) and r.quality == pytest.approx(res["quality"], nan_ok=True)
    assert r.states.shape[1] == 2 and np.allclose(r.states[0], read_instances(run_dir / "instances/LS/eval.parquet")[1].start)
    with pytest.raises(FileNotFoundError, match="planner CBF"):
        load_runs(run_dir / "results", run_dir / "trajectories", "LS", ["CBF"], "LS-eval-0001")
    with pytest.raises(ValueError, match="LS-eval-0099"):
        load_runs(run_dir / "results", run_dir / "trajectories", "LS", ["MPC"], "LS-eval-0099")


def test_show_with_trajectories_has_the_expected_size(run_dir, tmp_path):
    out = tmp_path / "show.png"
    assert main(["show", "--instances", str(run_dir / "instances/LS/eval.parquet"), "--index", "2",
                 "--results-dir", str(run_dir / "results"), "--planners", "MPC", "NN", "--out", str(out)]) == 0
    assert Image.open(out).size == (1050, 750)
    plain = show_instance(run_dir / "instances/LS/eval.parquet", 0, tmp_path / "plain.png")  # from Python
    assert Image.open(plain).size == (1050, 750)
    # the overlay draws something: the pictures differ
    assert np.asarray(Image.open(out)).tobytes() != np.asarray(Image.open(tmp_path / "plain.png")).tobytes()


@pytest.mark.parametrize("extra, message", [
    (["--planners", "CBF"], "no result file for planner CBF"),
    (["--planners", "MPC", "--index", "7"], "index 7 out of range"),
])
def test_show_bad_planner_or_index_is_one_line_exit_2(run_dir, tmp_path, extra, message):
    args = ["--instances", str(run_dir / "instances/LS/eval.parquet"), "--results-dir", str(run_dir / "results"),
            "--out", str(tmp_path / "x.png"), *extra]
    proc = subprocess.run([sys.executable, "-m", "dualmp.cli", "show", *args], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.png").exists()


def test_family_grid_and_quality_figures(run_dir, tmp_path):
    sc = read_instances(run_dir / "instances/LS/eval.parquet")[0]
    runs = load_runs(run_dir / "results", run_dir / "trajectories", "LS", ["MPC", "NN"], sc.instance_id)
    for paths in (family_figure(sc, runs, tmp_path / "f.png"), families_grid([(sc, runs)] * 4, tmp_path / "g.png"),
                  quality_figure(sc, runs, tmp_path / "q.png", "a note")):
        assert [p.suffix for p in paths] == [".png", ".pdf"] and all(p.stat().st_size > 10_000 for p in paths)
    assert Image.open(tmp_path / "f.png").size == (1050, 750)
    assert Image.open(tmp_path / "g.png").size[0] == 1050
    assert Image.open(tmp_path / "q.png").size == (1050, 690)


def test_resolve_index():
    assert resolve_index(2, 3) == (2, "")
    used, note = resolve_index(6, 3)
    assert used == 0 and "6 mod 3 = 0" in note
    with pytest.raises(ValueError):
        resolve_index(0, 0)
