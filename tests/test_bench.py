"""`dualmp bench s2`: variants set the CBF barrier or the MPC solver, on any split."""
from __future__ import annotations

import pytest

from dualmp.bench.s2_solvers import bench_s2, summarise_s2, variant_config, write_s2_report
from dualmp.families import generate_split
from dualmp.scenario import InstanceFileError, write_instances
from dualmp.configurations import make_planner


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
    a = SimpleNamespace(variants=["DMP-CBF-RF"], families=[fam], split="probe", n=2, instances_dir=tmp_path,
                        timeout=30.0, models_dir=str(tmp_path / "models"), out=tmp_path / "paired.md")
    df = run_paired(a, test_cfg, log=lambda *_: None)
    assert list(df.instance_id) == [f"{fam}-probe-0000", f"{fam}-probe-0001"] and set(df.s2) == {"CBF"}
    assert (df[["arm_cpu_ms", "s2_cpu_ms", "repeat_cpu_ms"]] > 0).all().all()
    assert "| LS | 2 |" in a.out.read_text()
    a.variants, a.out = ["RF"], tmp_path / "step.md"
    steps = run_s1_step(a, test_cfg, log=lambda *_: None)
    assert list(steps.variant) == ["RF", "RF"] and (steps.steps > 0).all()
    assert "| RF | LS | 2 |" in a.out.read_text()
    with pytest.raises(ValueError, match="not S1 configurations"):
        run_s1_step(SimpleNamespace(**{**vars(a), "variants": ["CBF"]}), test_cfg)
