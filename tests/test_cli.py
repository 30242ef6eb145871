"""The `dualmp` CLI: real files out, one-line errors for bad input."""
from __future__ import annotations

import subprocess
import sys

import pandas as pd
import yaml

from dualmp.cli import main


def test_instances_and_show(tmp_path, root):
    out = tmp_path / "LS" / "eval.parquet"
    rc = main(["instances", "--family", "LS", "--split", "eval", "--config",
               str(root / "config/config.yaml"), str(root / "config/test.yaml"), "--out", str(out)])
    assert rc == 0
    df = pd.read_parquet(out)
    assert list(df["instance_id"]) == ["LS-eval-0000", "LS-eval-0001", "LS-eval-0002"]
    png = tmp_path / "fig.png"
    assert main(["show", "--instances", str(out), "--index", "2", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_bad_config_fails_before_work(tmp_path, root, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"splits": {"eval": {"count": -5, "seed": 8}}}))
    out = tmp_path / "x.parquet"
    rc = main(["instances", "--family", "LS", "--split", "eval", "--config",
               str(root / "config/config.yaml"), str(bad), "--out", str(out)])
    assert rc == 2 and not out.exists()
    assert "splits.eval.count" in capsys.readouterr().err


def test_foreign_parquet_is_named(tmp_path):
    f = tmp_path / "foreign.parquet"
    pd.DataFrame({"a": [1]}).to_parquet(f)
    proc = subprocess.run([sys.executable, "-m", "dualmp.cli", "show", "--instances", str(f), "--out", str(tmp_path / "p.png")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "foreign.parquet" in proc.stderr and "instance_id" in proc.stderr and "Traceback" not in proc.stderr
