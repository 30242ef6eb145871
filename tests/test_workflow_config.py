"""The workflow's config at DAG build: strict keys, `--config` overrides, the profiles, lint."""
from __future__ import annotations

import json
import re
import shutil
import subprocess

import pandas as pd
import pytest
import yaml

from dualmp.config import merge
from dualmp.families import FAMILIES

from conftest import ROOT


def _copy_workflow(root, dest):
    shutil.copy(root / "Snakefile", dest / "Snakefile")
    for d in ("workflow", "config", "profiles"):
        shutil.copytree(root / d, dest / d)


def _snake(cwd, *args, check=True):
    proc = subprocess.run(["snakemake", *args], cwd=cwd, capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stdout[-3000:] + proc.stderr[-3000:])
    return proc


@pytest.fixture(scope="module")
def wf(tmp_path_factory, root):
    d = tmp_path_factory.mktemp("wf")
    _copy_workflow(root, d)
    return d


# (overlay, the key the error must name, its suggested spelling or None)
BAD_OVERLAYS = [
    ("famlies: [LS]\n", "famlies", "families"),
    ("splits:\n  eval: {count: 3, sede: 8}\n", "splits.eval.sede", "splits.eval.seed"),
    ("splits:\n  eval: {count: three}\n", "splits.eval.count", None),
    ("robot: {body_radius: 0.25, u_max: 3.0, dt: 0.075, horizon: 900, mass: 1}\n", "robot.mass", None),
    ("drift:\n  sink: {a: [0.2, 0.8], b: [0.2, 0.8], s: [0, 1], shear: [0, 1]}\n", "drift.sink.shear", None),
    ("family_params:\n  LS: {n_box: [3, 5]}\n", "family_params.LS.n_box", "family_params.LS.n_boxes"),
    ("family_params:\n  BT: {openning: [1.0, 1.9]}\n", "family_params.BT.openning", "family_params.BT.opening"),
    ("s2: {timeout: 30}\n", "s2.timeout", "s2.timeout_s"),
    ("s2: {timeout_s: -1}\n", "s2.timeout_s", None),
    ("s2:\n  mpc: {horizn: 10}\n", "s2.mpc.horizn", "s2.mpc.horizon"),
    ("s2:\n  mpc: {solver: ipopt2}\n", "s2.mpc.solver", None),
    ("s2:\n  cbf: {margn: 0.1}\n", "s2.cbf.margn", "s2.cbf.margin"),
    ("s1:\n  train: {epocs: 3}\n", "s1.train.epocs", "s1.train.epochs"),
    ("s1:\n  train: {epochs: 2.5}\n", "s1.train.epochs", None),
    ("s1:\n  train:\n    weights: {rol: 0.5}\n", "s1.train.weights.rol", "s1.train.weights.roll"),
    ("s1:\n  train:\n    model: {hiden: 64}\n", "s1.train.model.hiden", "s1.train.model.hidden"),
    ("s1:\n  planner: {capture_radius: -1}\n", "s1.planner.capture_radius", None),
    ("s1:\n  dagger: {round: 2}\n", "s1.dagger.round", "s1.dagger.rounds"),
    ("continual: {block: 3}\n", "continual.block", "continual.blocks"),
    ("evaluate: {planers: [NN, MPC]}\n", "evaluate.planers", None),
    ("ablation: [NN, 7]\n", "ablation.1", None),
    ("dual: {handover: swap}\n", "dual.handover", None),
    ("dual: {treshold: 0.9}\n", "dual.treshold", "dual.threshold"),
]


@pytest.mark.parametrize("overlay, key, suggestion", BAD_OVERLAYS, ids=[k for _, k, _ in BAD_OVERLAYS])
def test_bad_overlay_fails_at_dag_build_naming_the_key(wf, overlay, key, suggestion):
    bad = wf / "config/bad.yaml"
    bad.write_text(overlay)
    proc = _snake(wf, "-n", "all", "--configfile", "config/test.yaml", "config/bad.yaml", check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert f"key '{key}'" in out, out[-2000:]
    if suggestion:
        assert f"did you mean '{suggestion}'" in out, out[-2000:]
    assert "Job stats" not in out  # stopped before any DAG was listed


def test_bad_registry_entry_fails_at_dag_build_naming_the_field(wf):
    """A registry entry is checked field by field at DAG build (dualmp.configurations)."""
    bad = wf / "config/bad.yaml"
    bad.write_text("configurations:\n  DMP-MPC:\n    label: DMP-MPC\n    s1: {teacher: mpc, stage: base}\n"
                   "    s2: {planner: mpc}\n    mc: {mode: mc, warm: false, handover: interleave, repair_stepz: 3}\n")
    proc = _snake(wf, "-n", "all", "--configfile", "config/test.yaml", "config/bad.yaml", check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "Job stats" not in out
    assert "configuration 'DMP-MPC', field 'mc.repair_stepz'" in out and "did you mean 'mc.repair_steps'" in out, \
        out[-2000:]


def test_bad_override_on_the_command_line_is_named(wf):
    proc = _snake(wf, "-n", "all", "--configfile", "config/test.yaml", "--config", "s2={timout_s: 30}", check=False)
    assert proc.returncode != 0 and "did you mean 's2.timeout_s'" in proc.stdout + proc.stderr


def test_config_override_reaches_the_steps_and_reruns_only_affected_jobs(tmp_path, root):
    """`--config` (nested YAML values, typed) is merged into the one config file the
    steps read; only the jobs whose values changed rerun, for "Params have changed"."""
    _copy_workflow(root, tmp_path)
    cfg = ("--configfile", "config/test.yaml")
    over = ("--config", "families=[LS, BT]")
    _snake(tmp_path, "-j2", "instances", *cfg, *over)
    assert "Nothing to be done" in _snake(tmp_path, "-n", "instances", *cfg, *over).stdout
    # a nested override: only the probe split's count changes
    changed = (*over, "splits={probe: {count: 1}}")
    dry = _snake(tmp_path, "-n", "instances", *cfg, *changed).stdout
    flat = " ".join(dry.split())
    assert "instance_set 2" in flat, flat[-1500:]
    assert "output: data/instances/LS/probe.parquet" in dry and "output: data/instances/BT/probe.parquet" in dry
    assert "output: data/instances/LS/eval.parquet" not in dry and "output: data/instances/BT/train.parquet" not in dry
    assert flat.count("Params have changed since last execution") == 2, flat[-1500:]
    _snake(tmp_path, "-j2", "instances", *cfg, *changed)
    for fam in ("LS", "BT"):
        assert len(pd.read_parquet(tmp_path / f"data/instances/{fam}/probe.parquet")) == 1
        assert len(pd.read_parquet(tmp_path / f"data/instances/{fam}/eval.parquet")) == 3
    # the config the steps read is the merged one, overrides typed as YAML (1, not "1")
    written = [json.loads(p.read_text()) for p in (tmp_path / "logs/config").glob("*.json")]
    assert any(c["splits"]["probe"] == {"count": 1, "seed": 700} and c["families"] == ["LS", "BT"] for c in written)
    # the default profile: a plain `snakemake instances` is the same run (nothing to do)
    assert "Nothing to be done" in _snake(tmp_path, "-n", "instances", *cfg, *changed).stdout


def test_lint_is_clean(wf):
    proc = _snake(wf, "--lint", check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "Congratulations" in proc.stdout + proc.stderr


CONFIGS = sorted(p.name for p in (ROOT / "config").glob("*.yaml"))


@pytest.mark.parametrize("name", CONFIGS)
def test_slurm_profile_dry_run_sizes_every_heavy_job(wf, name):
    """The SLURM profile's settings (executor aside) with the dry-run executor, on every
    config: every cluster job has memory, runtime and cpus (its threads); the small rules
    are local; the profile's evaluate.shards yields to a config's evaluate.per_family."""
    pytest.importorskip("snakemake_executor_plugin_slurm")
    proc = _snake(wf, "-n", "all", "--workflow-profile", "profiles/slurm", "--configfile", f"config/{name}")
    jobs = re.findall(r"rule (\w+):\n(?:.*\n)*?\s*resources: ([^\n]*)", proc.stdout)
    local = {"demos", "gather_eval", "gather_family", "table4", "tables", "families_figure", "all"}
    heavy = [(rule, res) for rule, res in jobs if rule not in local]
    stats = proc.stdout.split("Job stats:", 1)[1].split("total", 1)[0]
    counts = {m[0]: int(m[1]) for m in re.findall(r"^(\w+)\s+(\d+)$", stats, re.M)}
    assert len(heavy) == sum(n for rule, n in counts.items() if rule not in local) > 100  # each one listed
    for rule, res in heavy:
        assert re.search(r"mem_mb=\d+", res) and re.search(r"runtime=\d+", res), (rule, res)
        assert "cpus_per_task=1" in res, (rule, res)  # the rule's threads
    assert "Group job instances" in proc.stdout  # the instance sets go to the cluster in groups
    cfg = yaml.safe_load((wf / f"config/{name}").read_text())
    merged = merge(yaml.safe_load((wf / "config/config.yaml").read_text()), cfg)
    n_fam = len(merged["families"])
    shards = min(8, merged["splits"]["eval"]["count"])  # the profile's 8, at most one per eval instance
    if merged["evaluate"]["per_family"]:  # one job per (family, shard) solves every configuration
        assert counts["evaluate_family"] == shards * n_fam and "evaluate_shard" not in counts
        assert counts["gather_family"] == n_fam and "gather_eval" not in counts
    else:  # the profile's 8 shards per (family, configuration)
        assert counts["evaluate_shard"] == 8 * counts["gather_eval"]


def test_profiles_parse(root):
    for name in ("default", "slurm"):
        prof = yaml.safe_load((root / f"profiles/{name}/config.yaml").read_text())
        assert prof["rerun-incomplete"] is True and prof["printshellcmds"] is False
    assert yaml.safe_load((root / "profiles/slurm/config.yaml").read_text())["executor"] == "slurm"
