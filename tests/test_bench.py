"""`dualmp bench s2`: variants set the CBF barrier or the MPC solver, on any split."""
from __future__ import annotations

import pytest

from dualmp.bench.s2_solvers import bench_s2, summarise_s2, variant_config, write_s2_report
from dualmp.families import generate_split
from dualmp.scenario import InstanceFileError, write_instances
from dualmp.configurations import make_planner

from conftest import step_table


def test_variant_config_sets_the_option(paper_cfg):
    name, cfg = variant_config("CBF-superellipse", paper_cfg)
    assert name == "CBF" and make_planner(name, cfg).settings.barrier == "superellipse"
    name, cfg = variant_config("CBF", paper_cfg)
    assert make_planner(name, cfg).settings.barrier == "distance"  # the config's default
    name, cfg = variant_config("MPC-ipopt", paper_cfg)
    assert name == "MPC" and cfg["s2"]["mpc"]["solver"] == "ipopt"
    assert paper_cfg["s2"]["mpc"]["solver"] == "fatrop"  # the caller's config is not changed
    with pytest.raises(ValueError, match="unknown S2 variant"):
        variant_config("RRT-star", paper_cfg)


def test_bench_s2_on_the_probe_split(tmp_path, test_cfg):
    fam = "LS"
    write_instances(generate_split(fam, "probe", test_cfg)[:1], tmp_path / fam / "probe.parquet")
    df = bench_s2(tmp_path, [fam], 1, test_cfg, ["CBF", "CBF-superellipse"], 30.0, log=lambda *_: None,
                  split="probe")
    assert list(df.variant) == ["CBF", "CBF-superellipse"]
    assert set(df.instance_id) == {f"{fam}-probe-0000"}
    assert (df.cpu_ms > 0).all() and (df.runtime_ms > 0).all()
    s = summarise_s2(df)
    assert list(s.n) == [1, 1] and s.paper_success.tolist() == [96.0, 96.0]
    out = tmp_path / "s2.md"
    write_s2_report(df, out, test_cfg, 1, 1.0, split="probe")
    text = out.read_text()
    assert "1 probe instances per family" in text and "| CBF-superellipse | LS | 1 |" in text
    with pytest.raises(InstanceFileError, match="eval.parquet does not exist"):
        bench_s2(tmp_path, [fam], 1, test_cfg, ["CBF"], 30.0, log=lambda *_: None, split="eval")
    said = []
    with pytest.raises(InstanceFileError, match="DC/probe.parquet does not exist"):  # before LS is solved
        bench_s2(tmp_path, [fam, "DC"], 1, test_cfg, ["CBF"], 30.0, log=said.append, split="probe")
    assert said == []


def test_bench_paired_and_s1_step_on_the_probe_split(tmp_path, test_cfg):
    """The paired harness writes one row per instance with all three runs; the S1 step
    cost reports CPU per control step of an S1 configuration."""
    from types import SimpleNamespace

    from dualmp.bench.paired_timing import run_paired
    from dualmp.bench.s1_step_cost import run_s1_step

    fam = "LS"
    write_instances(generate_split(fam, "probe", test_cfg)[:2], tmp_path / fam / "probe.parquet")
    (tmp_path / "portfolio").mkdir()
    step_table(fam, [(1.0, 60, True)]).to_parquet(tmp_path / "portfolio" / f"{fam}.parquet")
    a = SimpleNamespace(variants=["DMP-CBF-RF", "DMP-CBF"], families=[fam], split="probe", n=2,
                        instances_dir=tmp_path, timeout=30.0, models_dir=str(tmp_path / "models"),
                        portfolio_dir=str(tmp_path / "portfolio"), out=tmp_path / "paired.md")
    with pytest.raises(FileNotFoundError, match="DMP-CBF on LS needs the S1 checkpoint"):
        run_paired(a, test_cfg, log=lambda *_: None)
    a.variants = ["DMP-CBF-RF", "RF"]
    with pytest.raises(ValueError, match="RF has no S2-alone partner"):
        run_paired(a, test_cfg, log=lambda *_: None)
    a.variants = ["DMP-CBF-RF"]
    df = run_paired(a, test_cfg, log=lambda *_: None)
    assert list(df.instance_id) == [f"{fam}-probe-0000", f"{fam}-probe-0001"] and set(df.s2) == {"CBF"}
    assert (df[["arm_cpu_ms", "s2_cpu_ms", "repeat_cpu_ms"]] > 0).all().all()
    assert df.loc[df.arm_success & df.s2_success, ["arm_quality", "s2_quality"]].gt(0).all().all()
    assert "| LS | 2 |" in a.out.read_text() and "Q ratio" in a.out.read_text()
    a.variants, a.out = ["RF"], tmp_path / "step.md"
    steps = run_s1_step(a, test_cfg, log=lambda *_: None)
    assert list(steps.variant) == ["RF", "RF"] and (steps.steps > 0).all()
    # the repeated call (the preparation cached) is timed on its own and reported
    assert (steps.loop_cpu_ms > 0).all() and "preparation CPU ms per query" in a.out.read_text()
    assert "| RF | LS | 2 |" in a.out.read_text()
    with pytest.raises(ValueError, match="not S1 configurations"):
        run_s1_step(SimpleNamespace(**{**vars(a), "variants": ["CBF"]}), test_cfg)


def test_bench_mpc_tail_pairs_the_variants_with_the_config_mpc(tmp_path, test_cfg):
    """Every variant and the baseline (twice) run on the same instances; the report
    has a row per family and an overall one; a variant that is not a JSON object is named."""
    from types import SimpleNamespace

    from dualmp.bench.mpc_tail import BASELINE, REPEAT, parse_variant, run_mpc_tail

    fam = "LS"
    write_instances(generate_split(fam, "probe", test_cfg)[:1], tmp_path / fam / "probe.parquet")
    cfg = {**test_cfg, "s2": {**test_cfg["s2"], "mpc": {"solver": "fatrop", "jit": False}}}
    a = SimpleNamespace(variants=['{"rescue_cap": false}'], families=[fam], split="probe", n=1,
                        instances_dir=tmp_path, timeout=30.0, out=tmp_path / "tail.md")
    df = run_mpc_tail(a, cfg, log=lambda *_: None)
    assert list(df.variant) == [BASELINE, REPEAT, "rescue_cap=False"]
    assert (df.steps > 0).all() and (df.cpu_ms > 0).all()
    text = a.out.read_text()
    assert "| rescue_cap=False | LS | 1 |" in text and "| rescue_cap=False | all | 1 |" in text
    with pytest.raises(ValueError, match="must be a JSON object"):
        parse_variant("[1, 2]")


def test_the_skip_predictor_skips_where_it_pays_and_nowhere_else():
    """``fit_skip`` learns a feature that separates S1's finishes and skips the queries where
    the S2 alone is cheaper than the arm; where a skip never pays, its threshold skips nothing."""
    import numpy as np

    from dualmp.bench.skip_predictor import fit_skip, instance_features

    from s1_helpers import box_scenario

    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 5))
    finished = X[:, 1] < 0.5  # a long detour: S1 does not finish alone
    s2 = np.full(200, 100.0)
    arm = np.where(finished, 10.0, 150.0)  # a failed attempt costs more than the S2 alone
    model = fit_skip(X, finished, arm, s2)
    skip = model.skip(X)
    assert skip[~finished].mean() > 0.9 and skip[finished].mean() < 0.05
    assert np.where(skip, s2, arm).sum() < arm.sum()
    cheap = np.where(finished, 10.0, 90.0)  # the failed attempts are cheaper than S2: never skip
    assert not fit_skip(X, finished, cheap, s2).skip(X).any()
    f = instance_features(box_scenario(0))
    assert f.shape == (5,) and np.isfinite(f).all() and f[1] >= 1.0  # a route is at least the straight line
