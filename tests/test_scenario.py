"""Parquet rows: lossless Scenario -> row -> Scenario, and clear errors for bad files."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from dualmp.families import FAMILIES, generate_instance
from dualmp.scenario import INSTANCE_COLUMNS, InstanceFileError, Scenario, read_instances, write_instances


def _same(a: Scenario, b: Scenario) -> bool:
    ra, rb = a.to_row(), b.to_row()
    for k in ra:
        va, vb = ra[k], rb[k]
        if isinstance(va, float) and math.isnan(va):
            if not (isinstance(vb, float) and math.isnan(vb)):
                return False
        elif va != vb:
            return False
    return True


def test_round_trip_every_family(tmp_path, paper_cfg):
    scs = [generate_instance(f, "eval", 8, i, paper_cfg) for f in FAMILIES for i in range(2)]
    path = tmp_path / "x.parquet"
    write_instances(scs, path)
    back = read_instances(path)
    assert len(back) == len(scs)
    for a, b in zip(scs, back):
        assert _same(a, b)
        assert np.array_equal(a.obstacles, b.obstacles) and np.array_equal(a.coef, b.coef)
    df = pd.read_parquet(path)
    assert set(INSTANCE_COLUMNS) <= set(df.columns)
    assert df["instance_id"].is_unique


def test_write_is_byte_identical(tmp_path, paper_cfg):
    scs = [generate_instance("SW", "train", 7, i, paper_cfg) for i in range(3)]
    write_instances(scs, tmp_path / "a.parquet")
    write_instances([generate_instance("SW", "train", 7, i, paper_cfg) for i in range(3)], tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def test_corrupt_and_foreign_files_name_the_problem(tmp_path):
    bad = tmp_path / "corrupt.parquet"
    bad.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(InstanceFileError, match="corrupt.parquet"):
        read_instances(bad)
    foreign = tmp_path / "foreign.parquet"
    pd.DataFrame({"instance_id": ["a"], "x": [1.0]}).to_parquet(foreign)
    with pytest.raises(InstanceFileError, match=r"foreign.parquet lacks the columns: family, split"):
        read_instances(foreign)
    with pytest.raises(InstanceFileError, match="does not exist"):
        read_instances(tmp_path / "missing.parquet")
