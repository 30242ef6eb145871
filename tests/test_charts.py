"""Charts of Tables 2 and 3 (reports/charts.py): the plotted numbers are the tables' numbers."""
from __future__ import annotations

import pandas as pd
import pytest
from PIL import Image

from dualmp.configurations import registry
from dualmp.reports.charts import build_charts
from dualmp.reports.tables import build_tables

from report_helpers import two_by_two, write_results


def test_chart_numbers_equal_tables_2_and_3(tmp_path):
    write_results(tmp_path / "r", two_by_two())
    paths = build_charts(tmp_path / "r", tmp_path / "f" / "success_runtime.png", ["A", "B"], ["CBF", "MPC"])
    assert sorted(p.suffix for p in paths) == [".csv", ".pdf", ".png"]
    assert Image.open(paths[0]).size == (1050, 825)  # 5.3 in + one legend row of 0.2 in, at 150 dpi
    reg = registry({"configurations": {"CBF": {"label": "CBF", "s2": {"planner": "cbf"}},
                                       "MPC": {"label": "MPC", "s2": {"planner": "mpc"}}}})
    build_tables(tmp_path / "r", tmp_path / "t", ["A", "B"], reg)
    ch = pd.read_csv(tmp_path / "f" / "success_runtime.csv").set_index(["planner", "family"])
    t3 = pd.read_csv(tmp_path / "t" / "table3.csv").set_index(["planner", "family"])
    t2 = pd.read_csv(tmp_path / "t" / "table2.csv").set_index("planner")
    for key in ("success_pct", "rt_mean_ms"):
        for suffix in ("", "_lo", "_hi"):
            c = key + suffix
            for pl in ("CBF", "MPC"):
                for fam in ("A", "B"):
                    assert ch.loc[(pl, fam), c] == pytest.approx(t3.loc[(pl, fam), c], nan_ok=True), (pl, fam, c)
                assert ch.loc[(pl, "Macro"), c] == pytest.approx(t2.loc[pl, c], nan_ok=True), (pl, c)
    assert ch.loc[("CBF", "A"), "success_pct"] == 80.0 and ch.loc[("MPC", "Macro"), "rt_mean_ms"] == 2225.0


def test_cli_takes_the_registry_order_and_names_an_unknown_configuration(tmp_path, root, capsys):
    import yaml

    from dualmp import config as cfgmod
    from dualmp.cli import main

    write_results(tmp_path / "r", two_by_two())
    names = cfgmod.load(root / "config/config.yaml")["configurations"]
    over = tmp_path / "only.yaml"  # a registry of MPC and CBF, in the base config's order
    over.write_text(yaml.safe_dump({"configurations": {k: None for k in names if k not in ("CBF", "MPC")},
                                    "ablation": ["CBF", "MPC"]}))
    args = ["charts", "--results-dir", str(tmp_path / "r"), "--config", str(root / "config/config.yaml"), str(over),
            "--families", "A", "B", "--out", str(tmp_path / "c.png")]
    assert main(args) == 0
    order = list(dict.fromkeys(pd.read_csv(tmp_path / "c.csv")["planner"]))
    assert order == [n for n in names if n in ("CBF", "MPC")]
    assert main(args + ["--planners", "NOPE"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "dualmp charts: error: not in the configuration registry: NOPE"
