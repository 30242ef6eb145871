"""End-to-end: the Snakemake workflow on config/test.yaml in a temporary directory."""
from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from dualmp.families import FAMILIES
from dualmp.metrics import verify
from dualmp.scenario import INSTANCE_COLUMNS, read_instances
from dualmp.solve import RESULT_COLUMNS


def _copy_workflow(root, dest):
    shutil.copy(root / "Snakefile", dest / "Snakefile")
    shutil.copytree(root / "workflow", dest / "workflow")
    shutil.copytree(root / "config", dest / "config")


def _snake(cwd, *args, check=True):
    proc = subprocess.run(["snakemake", *args], cwd=cwd, capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stdout[-3000:] + proc.stderr[-3000:])
    return proc


@pytest.mark.slow
def test_instances_stage_end_to_end(tmp_path, root, test_cfg):
    _copy_workflow(root, tmp_path)
    _snake(tmp_path, "-j2", "instances", "--configfile", "config/test.yaml")
    for fam in FAMILIES:
        for split in ("train", "eval", "probe"):
            df = pd.read_parquet(tmp_path / f"data/instances/{fam}/{split}.parquet")
            assert len(df) == test_cfg["splits"][split]["count"]
            assert set(INSTANCE_COLUMNS) <= set(df.columns)
            assert (df["family"] == fam).all() and (df["split"] == split).all()
            assert (tmp_path / f"logs/instances/{fam}/{split}.log").exists()
    # nothing left to do, and a changed family parameter reruns only that family
    assert "Nothing to be done" in _snake(tmp_path, "-n", "instances", "--configfile", "config/test.yaml").stdout
    over = tmp_path / "config/over.yaml"
    over.write_text((tmp_path / "config/test.yaml").read_text() + "family_params:\n  BT:\n    opening: [1.1, 1.9]\n")
    dry = _snake(tmp_path, "-n", "instances", "--configfile", "config/over.yaml").stdout
    assert "instance_set 3" in " ".join(dry.split())
    assert "output: data/instances/BT/eval.parquet" in dry and "output: data/instances/LS/" not in dry


def test_dry_run_all_and_bad_config(tmp_path, root, test_cfg):
    from dualmp.configurations import registry

    _copy_workflow(root, tmp_path)
    dry = _snake(tmp_path, "-n", "all", "--configfile", "config/test.yaml").stdout
    # the workflow evaluates exactly the registry's configurations
    planners = set(re.findall(r"data/results/[A-Z]+/([A-Za-z0-9-]+)\.parquet", dry))
    assert planners == set(registry(test_cfg))
    bad = tmp_path / "config/bad.yaml"
    bad.write_text("families: [LS, XX]\n")
    proc = _snake(tmp_path, "-n", "all", "--configfile", "config/bad.yaml", check=False)
    assert proc.returncode != 0
    assert "XX" in proc.stdout + proc.stderr
    # a bad registry entry fails at DAG build, naming the configuration and the field
    for text, field in (("configurations:\n  MY-ARM: {label: X, s1: {teacher: cbf, stage: dagger9}}\n", "s1.stage"),
                        ("configurations:\n  MY-ARM: {label: X, s1: {teacher: cbf, stage: base}, "
                         "s2: {planner: cbf}, mc: {mode: mc, warm: false}}\n", "mc.handover"),
                        ("configurations:\n  MY-ARM: {s2: {planner: cbf}}\n", "label")):
        bad.write_text(text)
        proc = _snake(tmp_path, "-n", "all", "--configfile", "config/test.yaml", "config/bad.yaml", check=False)
        out = proc.stdout + proc.stderr
        assert proc.returncode != 0 and "MY-ARM" in out and field in out, out[-1500:]


@pytest.mark.slow
def test_all_end_to_end_two_families(tmp_path, root, test_cfg):
    """`snakemake all` on the tiny config (two families to keep CI short): tables with a
    row per registry configuration (the paper profile's beside ours, and one defined only
    in an overlay), and every result file covering its eval instances exactly once."""
    from dualmp import config as cfgmod
    from dualmp.configurations import registry

    _copy_workflow(root, tmp_path)
    over = tmp_path / "config/ci.yaml"
    over.write_text("families: [LS, BT]\ns2: {bootstrap_shards: 1}\n"
                    "configurations:\n  CI-ONLY:\n    label: CBF (overlay only)\n    s2: {planner: cbf, settings: "
                    "{margin: 0.15}}\n")
    _snake(tmp_path, "-j2", "all", "--configfile", "config/test.yaml", "config/ci.yaml")
    reg = registry(cfgmod.load([tmp_path / "config/config.yaml", tmp_path / "config/test.yaml", over]))
    planners = list(reg)
    assert {"NN-paper", "DMP-MPC-paper", "DMP-Warm-paper", "CI-ONLY", "DMP-CBF-Gate"} <= set(planners)
    t2 = pd.read_csv(tmp_path / "reports/tables/table2.csv")
    assert list(t2["planner"]) == planners and list(t2["label"]) == [c.label for c in reg.values()]
    for name in ("table1", "table2", "table3", "table5", "ablation"):
        for ext in ("md", "csv", "tex"):
            assert (tmp_path / f"reports/tables/{name}.{ext}").stat().st_size > 0
    assert "| CBF (overlay only) |" in (tmp_path / "reports/tables/table2.md").read_text()
    t5 = pd.read_csv(tmp_path / "reports/tables/table5.csv")
    assert set(zip(t5["cold"], t5["warm"])) == {("DMP-MPC", "DMP-Warm"), ("DMP-MPC-paper", "DMP-Warm-paper")}
    ab = pd.read_csv(tmp_path / "reports/tables/ablation.csv")
    assert list(dict.fromkeys(ab["planner"])) == list(test_cfg["ablation"])
    t1 = pd.read_csv(tmp_path / "reports/tables/table1.csv").set_index("name")
    assert list(t1.index) == planners
    assert (tmp_path / "reports/tables/comparison.md").exists()
    # the runtime-quality figure: one row per configuration, the test overlay's tau sweep joined
    pareto = pd.read_csv(tmp_path / "reports/tables/pareto.csv")
    assert list(pareto["planner"]) == planners
    assert set(pareto.loc[pareto["sweep"].notna(), "planner"]) == {"DMP-MPC-e60", "DMP-MPC-e70"}
    assert pareto["on_front"].any() and (tmp_path / "reports/figures/pareto.png").stat().st_size > 1000
    # the configured DAgger round: one summary row per train instance, a fine-tuned model
    # per (family, teacher), and that model is the one the S1 configurations evaluate
    rounds = test_cfg["s1"]["dagger"]["rounds"]
    assert rounds >= 1
    for fam in ("LS", "BT"):
        train_ids = set(pd.read_parquet(tmp_path / f"data/instances/{fam}/train.parquet")["instance_id"])
        for t in ("cbf", "mpc"):
            summ = pd.read_parquet(tmp_path / f"data/dagger/{fam}/{t}/round{rounds}_summary.parquet")
            assert sorted(summ["instance_id"]) == sorted(train_ids)
            assert (tmp_path / f"data/models/{fam}/{t}/dagger{rounds}.pt").stat().st_size > 0
    shell = " ".join(_snake(tmp_path, "-n", "-F", "--printshellcmds", "data/eval/BT/DMP-MPC/results_0.parquet",
                            "--configfile", "config/test.yaml", "config/ci.yaml").stdout.split())
    assert f"--model data/models/BT/mpc/dagger{rounds}.pt" in shell, shell[-800:]
    for fam in ("LS", "BT"):
        ids = list(pd.read_parquet(tmp_path / f"data/instances/{fam}/eval.parquet")["instance_id"])
        for p in planners:
            res = pd.read_parquet(tmp_path / f"data/results/{fam}/{p}.parquet")
            trj = pd.read_parquet(tmp_path / f"data/trajectories/{fam}/{p}.parquet")
            assert list(res["instance_id"]) == ids and list(trj["instance_id"]) == ids
            assert (res["planner"] == p).all() and (res["config_hash"] == reg[p].settings_hash).all()
            assert set(RESULT_COLUMNS) <= set(res.columns)
            # every success recorded passes the strict check again
            scs = {s.instance_id: s for s in read_instances(tmp_path / f"data/instances/{fam}/eval.parquet")}
            for r, t in zip(res.itertuples(), trj.itertuples()):
                if r.success:
                    assert verify(scs[r.instance_id], np.stack([t.x, t.y], axis=1)).success
    # continual learning: one probe row per (stage, probe instance), Table 4 and its figures
    blocks = test_cfg["continual"]["blocks"]
    for fam in ("LS", "BT"):
        n_probe = len(pd.read_parquet(tmp_path / f"data/instances/{fam}/probe.parquet"))
        for t in ("cbf", "mpc"):
            pr = pd.read_parquet(tmp_path / f"data/continual/{fam}/{t}/probe.parquet")
            assert sorted(pr["stage"].unique()) == sorted(["Base"] + [f"B{k}" for k in range(blocks)])
            assert len(pr) == (blocks + 1) * n_probe
            assert (tmp_path / f"data/continual/{fam}/{t}/block{blocks - 1}.pt").stat().st_size > 0
    t4 = pd.read_csv(tmp_path / "reports/tables/table4.csv")
    assert sorted(zip(t4["family"], t4["teacher"])) == sorted((f, t) for f in ("LS", "BT") for t in ("cbf", "mpc"))
    for what in ("success", "quality"):
        assert (tmp_path / f"reports/figures/continual_{what}.png").stat().st_size > 1000
    # restarting after completion redoes nothing
    cfgs = ("--configfile", "config/test.yaml", "config/ci.yaml")
    assert "Nothing to be done" in _snake(tmp_path, "-n", "all", *cfgs).stdout
    # a run killed mid-evaluation (one shard unwritten, nothing gathered yet) redoes only
    # that shard and what follows it, with the same non-timing results
    before = pd.read_parquet(tmp_path / "data/results/BT/DMP-MPC.parquet")
    for f in ("data/eval/BT/DMP-MPC/results_1.parquet", "data/results/BT/DMP-MPC.parquet",
              "data/trajectories/BT/DMP-MPC.parquet", *(str(p.relative_to(tmp_path)) for p in (tmp_path / "reports/tables").iterdir())):
        (tmp_path / f).unlink()
    dry = " ".join(_snake(tmp_path, "-n", "all", *cfgs).stdout.split())
    assert "evaluate_shard 1" in dry and "gather_eval 1" in dry, dry[-1500:]
    assert "train_base" not in dry and "bootstrap_shard" not in dry
    assert "dagger_relabel" not in dry and "dagger_train" not in dry
    _snake(tmp_path, "-j2", "all", *cfgs)
    after = pd.read_parquet(tmp_path / "data/results/BT/DMP-MPC.parquet")
    timing = ["runtime_ms", "s1_ms", "s2_ms"]
    pd.testing.assert_frame_equal(before.drop(columns=timing), after.drop(columns=timing))
