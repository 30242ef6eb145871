"""The compute table (reports/compute.py) from hand-made Snakemake benchmark files."""
from __future__ import annotations

import pandas as pd
import pytest

from dualmp.reports.compute import EVERY_CONFIGURATION, build_compute, classify, collect, machine

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def bench(root, rel, s, cpu, rss):
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(HEADER + f"{s}\t0:00:00\t{rss}\t1\t1\t1\t0\t0\t0\t{cpu}\n")


@pytest.fixture()
def run(tmp_path, test_cfg):
    # eval shards 2, bootstrap shards 2, 1 DAgger round, 2 blocks
    cfg = {**test_cfg, "families": ["LS", "BT"], "evaluate": {"shards": 2, "per_family": False},
           "s2": {**test_cfg["s2"], "bootstrap_shards": 2}, "continual": {**test_cfg["continual"], "blocks": 2}}
    b = tmp_path / "benchmarks"
    bench(b, "instances/LS/train.tsv", 1.0, 0.5, 100)
    bench(b, "instances/BT/eval.tsv", 2.0, 1.5, 120)
    bench(b, "bootstrap/LS/cbf/shard_0.tsv", 10.0, 9.0, 300)
    bench(b, "bootstrap/LS/cbf/shard_1.tsv", 12.0, 11.0, 310)
    bench(b, "models/LS/cbf/base.tsv", 30.0, 29.0, 800)
    bench(b, "models/BT/mpc/base.tsv", 50.0, 48.0, 900)
    bench(b, "dagger/LS/cbf/round1.tsv", 7.0, 6.0, 400)
    bench(b, "models/LS/cbf/dagger1.tsv", 8.0, 7.5, 700)
    bench(b, "eval/LS/MPC/shard_0.tsv", 20.0, 19.0, 500)
    bench(b, "eval/LS/MPC/shard_1.tsv", 22.0, 21.0, 520)
    bench(b, "eval/BT/NN/shard_0.tsv", 3.0, 2.0, 450)
    bench(b, "continual/LS/cbf/relabel_block0.tsv", 4.0, 3.0, 410)
    bench(b, "continual/LS/cbf/train_block1.tsv", 6.0, 5.0, 650)
    bench(b, "continual/LS/cbf/probe.tsv", 3.0, 2.0, 430)
    # left behind by other configs: not this run's jobs
    bench(b, "eval/LS/MPC/shard_3.tsv", 999.0, 999.0, 9999)
    bench(b, "eval/LS/DMP-MPC-Gate/shard_0.tsv", 999.0, 999.0, 9999)
    bench(b, "eval/DC/MPC/shard_0.tsv", 999.0, 999.0, 9999)
    bench(b, "dagger/LS/cbf/round2.tsv", 999.0, 999.0, 9999)
    bench(b, "continual/LS/cbf/probe_B4.tsv", 999.0, 999.0, 9999)  # no job of this workflow writes it
    return b, cfg


def test_stages_are_summed_and_stale_files_ignored(run, tmp_path):
    b, cfg = run
    planners = ["NN", "CBF", "MPC"]
    jobs = collect(b, cfg, planners)
    assert len(jobs) == 14 and jobs["wall_s"].max() < 999
    paths = build_compute(b, tmp_path / "t", cfg, planners)
    assert sorted(p.name for p in paths) == sorted(f"{s}.{e}" for s in ("compute", "compute_families")
                                                   for e in ("md", "csv", "tex"))
    t = pd.read_csv(tmp_path / "t/compute.csv").set_index("stage")
    assert list(t.index) == ["instances", "bootstrap", "S1 base training", "DAgger relabel", "DAgger fine-tuning",
                             "evaluation: NN", "evaluation: MPC", "continual relabel", "continual fine-tuning",
                             "continual probes", "total"]
    assert t.loc["evaluation: MPC", "jobs"] == 2 and t.loc["evaluation: MPC", "wall_s"] == pytest.approx(42.0)
    assert t.loc["S1 base training", "cpu_s"] == pytest.approx(77.0)
    assert t.loc["S1 base training", "peak_rss_mb"] == 900  # the largest job, not a sum
    # models/LS/cbf/base 30 s wall, 29 s CPU; models/BT/mpc/base 50 s, 48 s
    assert t.loc["S1 base training", "cpu_share"] == pytest.approx(77.0 / 80.0)
    assert t.loc["total", "cpu_share"] == pytest.approx(t.loc["total", "cpu_s"] / t.loc["total", "wall_s"])
    assert t.loc["total", "jobs"] == 14 and t.loc["total", "wall_s"] == pytest.approx(jobs["wall_s"].sum())
    f = pd.read_csv(tmp_path / "t/compute_families.csv").set_index("family")
    assert f.loc["LS", "DAgger collection jobs"] == 2  # the train-split round and the continual block
    assert f.loc["LS", "DAgger collection mean_s"] == pytest.approx(5.5)
    assert f.loc["BT", "baseline S1 training mean_s"] == 50.0 and f.loc["BT", "CL S1 training jobs"] == 0
    md = (tmp_path / "t/compute.md").read_text()
    assert "Machine: CPU:" in md and "torch " in md and "| evaluation: MPC | 2 | 42.0 s |" in md


def test_classify_and_machine(test_cfg):
    cfg = {**test_cfg, "families": ["LS"], "evaluate": {"shards": 2, "per_family": False}}
    assert classify("eval/LS/DMP-MPC/shard_1.tsv", cfg, ["DMP-MPC"]).stage == "evaluation: DMP-MPC"
    assert classify("eval/LS/DMP-MPC/shard_2.tsv", cfg, ["DMP-MPC"]) is None
    assert classify("eval/LS/all/shard_0.tsv", cfg, ["DMP-MPC"]) is None  # a per-family job of another run
    # evaluate.per_family: one job per (family, shard) counts, a configuration's own jobs do not
    per = {**cfg, "evaluate": {"shards": 2, "per_family": True}}
    assert classify("eval/LS/all/shard_1.tsv", per, ["DMP-MPC"]).stage == f"evaluation: {EVERY_CONFIGURATION}"
    assert classify("eval/LS/all/shard_2.tsv", per, ["DMP-MPC"]) is None
    assert classify("eval/LS/DMP-MPC/shard_0.tsv", per, ["DMP-MPC"]) is None
    assert classify("reports/whatever.tsv", cfg, []) is None
    m = machine()
    assert set(m) == {"CPU", "cores", "memory", "OS", "Python"} and "logical" in m["cores"]


def test_no_benchmarks_is_an_error(tmp_path, test_cfg):
    with pytest.raises(FileNotFoundError, match="no benchmark files"):
        build_compute(tmp_path, tmp_path / "t", test_cfg, ["NN"])
