"""The portfolio oracle: DMP-CBF where it succeeds, MPC's call where only MPC does, no S2 where neither."""
from __future__ import annotations

import pandas as pd
import pytest

from dualmp.cli import main
from dualmp.reports.portfolio_bound import oracle, portfolio_bound


def _rows(planner: str, success, runtime, s2=None) -> pd.DataFrame:
    n = len(success)
    return pd.DataFrame({"instance_id": [f"LS-eval-{i:04d}" for i in range(n)], "family": "LS", "planner": planner,
                         "success": success, "escalated": [s is not None and s > 0 for s in (s2 or [0] * n)],
                         "runtime_ms": runtime, "s2_ms": s2 or [0.0] * n, "quality": 0.5, "quality_authors": 0.5, "solved_by": "S1",
                         "status": "reached"})


def test_oracle_per_instance():
    cbf = _rows("DMP-CBF", [True, False, False, True], [10.0, 50.0, 40.0, 30.0], [0.0, 45.0, 35.0, 20.0])
    mpc = _rows("MPC", [True, True, False, False], [100.0, 200.0, 300.0, 400.0])
    o = oracle(cbf, mpc)
    assert o["success"].tolist() == [True, True, False, True]
    # kept; CBF's 45 ms replaced by MPC's 200; no S2 call where both fail; kept
    assert o["runtime_ms"].tolist() == [10.0, 205.0, 5.0, 30.0]
    assert o["call_mpc"].tolist() == [False, True, False, False]
    with pytest.raises(ValueError, match="same instances"):
        oracle(cbf, mpc.iloc[::-1].reset_index(drop=True))


def test_portfolio_bound_table(tmp_path):
    d = tmp_path / "LS"
    d.mkdir()
    _rows("DMP-CBF", [True, False], [10.0, 50.0], [0.0, 40.0]).to_parquet(d / "DMP-CBF.parquet")
    _rows("DMP-MPC", [True, True], [30.0, 90.0], [0.0, 60.0]).to_parquet(d / "DMP-MPC.parquet")
    _rows("DMP-Portfolio", [True, True], [10.0, 150.0], [0.0, 140.0]).to_parquet(d / "DMP-Portfolio.parquet")
    _rows("MPC", [True, True], [70.0, 100.0]).to_parquet(d / "MPC.parquet")
    df = portfolio_bound(tmp_path, ["LS"])
    ls = df.set_index("family").loc["LS"]
    assert ls["oracle_success_pct"] == 100.0 and ls["oracle_rt_mean_ms"] == pytest.approx((10 + 110) / 2)
    assert ls["portfolio_x_faster"] == pytest.approx(80 / 30) and ls["oracle_x_faster"] == pytest.approx(60 / 30)
    assert ls["portfolio_x_lo"] <= ls["portfolio_x_faster"] <= ls["portfolio_x_hi"]
    assert ls["mpc_calls_needed"] == 1 and list(df["family"]) == ["LS", "macro"]
    assert main(["portfolio-bound", "--results-dir", str(tmp_path), "--families", "LS", "--out", str(tmp_path / "t")]) == 0
    assert "| LS | 2 | 50.0 / 100.0 / 100.0 / 100.0 |" in (tmp_path / "t" / "portfolio_bound.md").read_text()
    assert main(["portfolio-bound", "--results-dir", str(tmp_path), "--families", "DC", "--out", str(tmp_path)]) == 2
