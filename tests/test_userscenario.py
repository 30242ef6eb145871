"""Hand-written scenario files (dualmp.userscenario) and the CLI around them: a user's
own benchmark through `dualmp instances --from` and `dualmp solve`."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest
import yaml

from dualmp.cli import main
from dualmp.scenario import read_instances
from dualmp.userscenario import ScenarioFileError, load_instances, load_scenario_file

GOOD = {"bounds": [0, 6, 0, 10], "start": [2.0, 2.7], "goal": [2.76, 9.3],
        "rectangles": [[1.0, 3.0, 2.5, 8.0], [3.02, 3.0, 4.5, 8.0]],
        "drift": {"regime": "rotate_ccw", "damp": 0.4, "omega": 0.5}}
# a wall across the whole workspace: no way from start to goal
CLOSED = {"bounds": [-5, 5, -5, 5], "start": [-3, 0], "goal": [3, 0], "rectangles": [[-0.5, -5, 0.5, 5]],
          "drift": "none"}


def write(path, data) -> str:
    path.write_text(json.dumps(data) if path.suffix == ".json" else yaml.safe_dump(data))
    return str(path)


def test_a_scenario_file_reads_with_defaults_and_reference(tmp_path, paper_cfg):
    sc, = load_scenario_file(write(tmp_path / "corridor.yaml", GOOD))
    assert sc.instance_id == "corridor" and sc.family == "custom"
    assert sc.bounds == (0, 6, 0, 10) and sc.obstacles.shape == (2, 4)
    # without a config: config/config.yaml's robot section
    robot = paper_cfg["robot"]
    assert sc.goal_tol == 0.5
    assert (sc.body_radius, sc.u_max, sc.dt, sc.horizon) == (robot["body_radius"], robot["u_max"], robot["dt"],
                                                             robot["horizon"])
    assert sc.drift.regime == "rotate_ccw" and sc.drift.omega == 0.5
    assert math.isfinite(sc.ref_length) and sc.ref_length > np.linalg.norm(sc.goal - sc.start) - 1e-9
    assert math.isfinite(sc.difficulty) and sc.difficulty > 0
    # robot defaults from a config's robot section; keys in the file win
    sc2, = load_scenario_file(write(tmp_path / "c2.json", {**GOOD, "horizon": 300, "name": "mine"}),
                              robot={"u_max": 2.0, "horizon": 500})
    assert (sc2.u_max, sc2.horizon, sc2.instance_id) == (2.0, 300, "mine")
    # no drift, no rectangles, a list of scenarios in one file
    many = load_scenario_file(write(tmp_path / "m.yaml", {"scenarios": [
        {"bounds": [0, 4, 0, 1], "start": [0.3, 0.5], "goal": [3.9, 0.99]}, GOOD]}))
    assert [s.instance_id for s in many] == ["m-000", "m-001"]
    assert np.array_equal(many[0].coef, np.zeros(6)) and len(many[0].obstacles) == 0
    assert many[0].ref_length == pytest.approx(np.hypot(3.6, 0.49))


@pytest.mark.parametrize("change, key", [
    ({"start": [1]}, "'start'"),
    ({"rectangles": [[1, 2, 0, 3]]}, "'rectangles[0]'"),
    ({"rectangels": []}, "unknown key 'rectangels'"),
    ({"drift": {"regime": "sink", "a": 0.5, "b": 0.5}}, "'drift.shear'"),
    ({"drift": {"regime": "gale"}}, "'drift.regime'"),
    ({"horizon": 2.5}, "'horizon'"),
    ({"goal_tol": -1}, "'goal_tol'"),
    ({"bounds": [5, 0, 0, 10]}, "'bounds'"),
])
def test_a_malformed_file_names_the_key_in_one_line(tmp_path, capsys, change, key):
    f = write(tmp_path / "s.yaml", {**GOOD, **change})
    with pytest.raises(ScenarioFileError, match=re.escape(key)):
        load_scenario_file(f)
    out = tmp_path / "x.parquet"
    assert main(["instances", "--from", f, "--out", str(out)]) == 2 and not out.exists()
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err and "s.yaml" in err


def test_missing_and_unparsable_files_are_named(tmp_path):
    with pytest.raises(ScenarioFileError, match="does not exist"):
        load_scenario_file(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.json"
    bad.write_text("{bounds: [")
    with pytest.raises(ScenarioFileError, match="bad.json is not valid JSON"):
        load_instances(bad)
    missing = write(tmp_path / "g.yaml", {k: v for k, v in GOOD.items() if k != "goal"})
    with pytest.raises(ScenarioFileError, match="key 'goal' is missing"):
        load_scenario_file(missing)


def test_instances_from_files_and_solve_through_the_cli(tmp_path, root, capsys):
    files = [write(tmp_path / "corridor.yaml", GOOD), write(tmp_path / "open.json", {**GOOD, "rectangles": []})]
    out = tmp_path / "mine" / "eval.parquet"
    assert main(["instances", "--from", *files, "--family", "MINE", "--config", str(root / "config/config.yaml"),
                 "--out", str(out)]) == 0
    scs = read_instances(out)
    assert [s.instance_id for s in scs] == ["corridor", "open"] and {s.family for s in scs} == {"MINE"}
    assert all(math.isfinite(s.ref_length) and math.isfinite(s.difficulty) for s in scs)
    twice = write(tmp_path / "again.yaml", {**GOOD, "name": "corridor"})
    assert main(["instances", "--from", files[0], twice, "--out", str(tmp_path / "t.parquet")]) == 2
    assert "names must be unique: corridor" in capsys.readouterr().err
    # the same scenario solved from the YAML file directly and from the instance set
    r1, r2 = tmp_path / "r1.parquet", tmp_path / "r2.parquet"
    assert main(["solve", "--instances", files[0], "--planner", "CBF", "--out", str(r1)]) == 0
    assert main(["solve", "--instances", str(out), "--index", "0", "--planner", "CBF", "--out", str(r2)]) == 0
    a, b = pd.read_parquet(r1), pd.read_parquet(r2)
    assert bool(a.success[0]) and a.steps[0] == b.steps[0] and a.path_length[0] == b.path_length[0]


def test_an_unsolvable_scenario_is_reported_as_such(tmp_path, capsys):
    f = write(tmp_path / "closed.json", CLOSED)
    out = tmp_path / "x.parquet"
    assert main(["instances", "--from", write(tmp_path / "ok.yaml", GOOD), f, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert not out.exists() and len(err.splitlines()) == 1
    assert "closed is unsolvable: no collision-free path for the disc" in err
    # solving it directly takes no time and says why
    res = tmp_path / "r.parquet"
    assert main(["solve", "--instances", f, "--planner", "CBF", "--out", str(res), "--timeout", "60"]) == 0
    r = pd.read_parquet(res)
    assert r.status[0] == "infeasible" and r.error[0].startswith("unsolvable") and r.runtime_ms[0] < 5000
    # a start inside a rectangle's disc band: named as well
    g = write(tmp_path / "s.yaml", {**GOOD, "start": [2.0, 2.9]})
    assert main(["instances", "--from", g, "--out", str(out)]) == 2
    assert "the start is 0.1 m from rectangle 0" in capsys.readouterr().err


def test_a_goal_by_a_wall_is_reachable_within_the_tolerance(tmp_path):
    """A goal closer than r_body to a rectangle: the exact point is out of reach for the
    disc, the goal region is not, so the scenario is solvable and solved."""
    from dualmp.metrics import verify
    from dualmp.planners.cbf import CBFPlanner

    sc, = load_scenario_file(write(tmp_path / "g.yaml", {"bounds": [0, 8, 0, 4], "start": [1, 2], "goal": [7.1, 2],
                                                          "rectangles": [[7.2, 0, 8, 4]]}))
    assert math.isfinite(sc.ref_length)
    ro = CBFPlanner().plan(sc)
    assert ro.status == "reached" and verify(sc, ro.states).success
