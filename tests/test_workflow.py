"""End-to-end: the Snakemake workflow on config/test.yaml in a temporary directory."""
from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from dualmp.families import FAMILIES
from dualmp.metrics import verify
from dualmp.reports import findings
from dualmp.scenario import INSTANCE_COLUMNS, read_instances
from dualmp.solve import RESULT_COLUMNS


def _copy_workflow(root, dest):
    shutil.copy(root / "Snakefile", dest / "Snakefile")
    shutil.copytree(root / "workflow", dest / "workflow")
    shutil.copytree(root / "config", dest / "config")
    shutil.copytree(root / "profiles", dest / "profiles")  # profiles/default: what a user's run reads


def _param_reruns(dry: str) -> set[str]:
    """The rules a dry run reruns because their params changed (Snakemake's summary; a
    job downstream of a rerun is listed under "input files updated" instead)."""
    head = "params have changed since last execution:\n"
    if head not in dry:
        return set()
    return {r.strip() for r in dry.split(head, 1)[1].split("\n", 1)[0].split(",")}


def _jobs(dry: str, rule: str) -> list[str]:
    """The wildcards lines of a dry run's jobs of one rule."""
    return re.findall(rf"rule {rule}:\n(?:.*\n)*?\s*wildcards: ([^\n]*)", dry)


def _snake(cwd, *args, check=True):
    proc = subprocess.run(["snakemake", *args], cwd=cwd, capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stdout[-3000:] + proc.stderr[-3000:])
    return proc


def _md_rows(block: str) -> list[list[str]]:
    """The body rows of the Markdown tables in a block of text (each header and separator dropped)."""
    cells = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in block.splitlines() if ln.startswith("|")]
    sep = [i for i, c in enumerate(cells) if set("".join(c)) <= set("-: ")]
    return [c for i, c in enumerate(cells) if i not in sep and i + 1 not in sep]


def assert_comparison_md(text: str, reg: dict, families: list[str], per_family: int) -> None:
    """comparison.md as `dualmp.reports.tables.write_comparison` must write it for this registry:
    in Table 2 one row per metric for each whole-split configuration with a `compare` row (and no
    other configuration), its Paper cell the paper's published number; in each Table 3 block one
    row per (such configuration, family); and the caveats for families or instance counts that
    differ from the paper's."""
    from dualmp.reports.tables import PAPER_FAMILIES, PAPER_TABLE2, PAPER_TABLE3, TABLE2_METRICS, TABLE3_METRICS

    assert text.startswith("# Our results beside the paper's\n")
    compared = {c.label: c.compare for c in reg.values() if c.compare and c.eval_count is None}
    assert compared, "no configuration of the registry is set beside a paper row"
    blocks = dict(re.findall(r"^#{2,3} (.+)\n((?:(?!#{2,3} ).*\n?)*)", text, flags=re.M))
    key_of = {head: key for key, head, *_ in TABLE2_METRICS}
    t2 = [r[:5] for r in _md_rows(blocks["Table 2 (macro-average over families)"])]
    assert sorted((r[0], r[1], r[2]) for r in t2) == sorted(
        (label, row, head) for label, row in compared.items() for head in key_of)
    for label, row, head, ours, paper in t2:
        key = "q_mean" if key_of[head] == "q_authors_mean" else key_of[head]
        assert re.match(r"[-+]?\d|—$", ours), (label, head, ours)  # a number, or — where there is none (no success)
        assert float(paper) == pytest.approx(PAPER_TABLE2[row][key], rel=1e-3), (label, head)
    for key, title in TABLE3_METRICS:
        paper_key = "q_mean" if key == "q_authors_mean" else key
        t3 = _md_rows(blocks[title])
        assert sorted((r[0], r[1]) for r in t3) == sorted((label, f) for label in compared for f in families), title
        for label, fam, ours, paper, *_ in t3:
            want = PAPER_TABLE3[paper_key].get(compared[label], {}).get(fam)
            assert (paper == "—") if want is None else float(paper) == pytest.approx(want, rel=1e-3), (title, label, fam)
    assert ("**Families differ**" in text) == (tuple(families) != PAPER_FAMILIES)
    assert (f"**Instances per family**: ours {per_family}," in text) == (per_family != 500)


def test_comparison_check_on_the_committed_paper_scale_file(root):
    """The check above on the committed paper-scale comparison.md passes, and fails on a copy
    with one configuration's row or one paper number changed."""
    import json

    from dualmp import config as cfgmod
    from dualmp.configurations import registry

    run = root / "reports/results/paper"
    reg = registry(cfgmod.load([run / "config.json"]))  # the registry that run tabulated
    families = json.loads((run / "run.json").read_text())["families"]
    text = (run / "tables/comparison.md").read_text()
    assert_comparison_md(text, reg, families, 500)
    dropped = "\n".join(ln for ln in text.splitlines() if not ln.startswith("| DMP-CBF (paper) | DMP-CBF | Mean Q |"))
    changed = text.replace("| 5708 |", "| 6708 |", 1)
    for bad in (dropped, changed):
        with pytest.raises(AssertionError):
            assert_comparison_md(bad, reg, families, 500)
    with pytest.raises(AssertionError):
        assert_comparison_md(text, reg, families, 100)  # the instance-count caveat must match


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
                        ("configurations:\n  MY-ARM: {s2: {planner: cbf}}\n", "label"),
                        ("configurations:\n  MY-ARM: {label: X, s1: {teacher: cbf, stage: base, variant: rg}}\n",
                         "s1.variant")):
        bad.write_text(text)
        proc = _snake(tmp_path, "-n", "all", "--configfile", "config/test.yaml", "config/bad.yaml", check=False)
        out = proc.stdout + proc.stderr
        assert proc.returncode != 0 and "MY-ARM" in out and field in out, out[-1500:]


def test_every_dual_evaluation_takes_the_train_splits_step_model(tmp_path, root, test_cfg):
    """The step model of a dual configuration is a declared input of its evaluation job: the
    family's portfolio table, fitted from the train split's bootstrap solves only (so every
    shard reads the same model); a system alone takes none."""
    from dualmp.configurations import registry

    _copy_workflow(root, tmp_path)
    reg = registry(test_cfg)
    targets = [f"data/eval/LS/{n}/results_0.parquet" for n in reg]
    dry = _snake(tmp_path, "-n", "-F", "--printshellcmds", *targets, "--configfile", "config/test.yaml",
                 "--config", "evaluate={shards: 2, per_family: false}").stdout
    jobs = {outs[0]: cmd.split() for outs, cmd in _shell_jobs(dry)}
    for name, conf in reg.items():
        cmd = jobs[f"data/eval/LS/{name}/results_0.parquet"]
        table = cmd[cmd.index("--portfolio") + 1] if "--portfolio" in cmd else None
        assert table == ("data/portfolio/LS.parquet" if conf.kind == "dual" else None), (name, cmd)
    fit = jobs["data/portfolio/LS.parquet"]
    assert fit[:2] == ["dualmp", "portfolio"] and fit[fit.index("--instances") + 1] == "data/instances/LS/train.parquet"
    inputs = [a for a in fit if a.endswith(".parquet")]
    assert all(a.startswith("data/bootstrap/LS/") or a.endswith("train.parquet") for a in inputs[:-1]), fit


# The e2e overlay on config/test.yaml: two families to keep CI short, two eval shards, one
# job each per (family, configuration), not the tiny config's one job per family (the gather
# and the kill-one-shard restart need them), two continual-learning blocks (block 1
# warm-starts from block 0), and a configuration that exists only in this overlay
# (DMP-MPC-SG at dagger1: the registry's route-conditioned arms evaluate the variant's base
# model; this run exercises a variant's own DAgger rounds too)
CI_OVERLAY = ("families: [LS, BT]\nevaluate: {shards: 2, per_family: false}\ncontinual: {blocks: 2}\n"
              "configurations:\n  CI-ONLY:\n    label: CBF (overlay only)\n    s2: {planner: cbf, settings: "
              "{margin: 0.15}}\n  DMP-MPC-SG: {s1: {stage: dagger1}}\n")
CI_CONFIGS = ("--configfile", "config/test.yaml", "config/ci.yaml")


def _ci_copy(root, dest):
    _copy_workflow(root, dest)
    (dest / "config/ci.yaml").write_text(CI_OVERLAY)
    return dest


@pytest.fixture(scope="module")
def e2e_run(tmp_path_factory, root):
    """One uninterrupted `snakemake all` on the e2e overlay, shared by the tests that read its tree."""
    d = _ci_copy(root, tmp_path_factory.mktemp("e2e"))
    _snake(d, "-j2", "all", *CI_CONFIGS)
    return d


@pytest.mark.slow
def test_all_end_to_end_two_families(e2e_run, root, test_cfg):
    """`snakemake all` on the tiny config (two families to keep CI short): tables with a
    row per registry configuration (the paper profile's beside ours, and one defined only
    in an overlay), and every result file covering its eval instances exactly once."""
    from dualmp import config as cfgmod
    from dualmp.configurations import registry

    tmp_path = e2e_run
    over = tmp_path / "config/ci.yaml"
    merged = cfgmod.load([tmp_path / "config/config.yaml", tmp_path / "config/test.yaml", over])
    reg = registry(merged)
    planners = list(reg)
    assert {"NN-paper", "DMP-MPC-paper", "DMP-Warm-paper", "CI-ONLY", "DMP-CBF-Gate"} <= set(planners)
    t2 = pd.read_csv(tmp_path / "reports/tables/table2.csv")
    # Tables 2 and 3: every configuration but the studies (eval_count, here the tau sweep and
    # the paper's warm start), which are set against their S2 on their own instances in
    # table2_versus_s2.csv (and a warm-start study beside its cold arm in Table 5)
    whole = [n for n, c in reg.items() if c.eval_count is None]
    studies = [n for n in planners if n not in whole]
    assert sorted(studies) == ["DMP-MPC-e60", "DMP-MPC-e70", "DMP-Warm-paper"]
    assert list(t2["planner"]) == whole and list(t2["label"]) == [reg[n].label for n in whole]
    vs = pd.read_csv(tmp_path / "reports/tables/table2_versus_s2.csv")
    assert set(studies) <= set(vs["planner"]) and set(vs.loc[vs["planner"].isin(studies), "versus"]) == {"MPC"}
    for name in ("table1", "table2", "table3", "table5", "ablation"):
        for ext in ("md", "csv", "tex"):
            assert (tmp_path / f"reports/tables/{name}.{ext}").stat().st_size > 0
    assert "| CBF (overlay only) |" in (tmp_path / "reports/tables/table2.md").read_text()
    # the headline numbers the docs quote, derived from exactly these tables
    assert findings.disagreements(tmp_path / "reports/tables/findings.json") == []
    t5 = pd.read_csv(tmp_path / "reports/tables/table5.csv")
    assert set(zip(t5["cold"], t5["warm"])) == {("DMP-MPC", "DMP-Warm"), ("DMP-MPC-paper", "DMP-Warm-paper")}
    ab = pd.read_csv(tmp_path / "reports/tables/ablation.csv")
    assert list(dict.fromkeys(ab["planner"])) == list(test_cfg["ablation"])
    t1 = pd.read_csv(tmp_path / "reports/tables/table1.csv").set_index("name")
    assert list(t1.index) == planners
    assert_comparison_md((tmp_path / "reports/tables/comparison.md").read_text(), reg, merged["families"],
                         merged["splits"]["eval"]["count"])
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
    # the model variant sg beside the default model: its own base model and DAgger round,
    # trained for the teacher of the configuration that names it (DMP-MPC-SG) only
    from dualmp.learning.train import load_checkpoint

    sg = merged["s1"]["variants"]["sg"]["subgoal"]
    for fam in ("LS", "BT"):
        for stage in ("base", f"dagger{rounds}"):
            assert load_checkpoint(tmp_path / f"data/models/{fam}/mpc-sg/{stage}.pt")["model_config"]["subgoal"] == sg
            assert load_checkpoint(tmp_path / f"data/models/{fam}/mpc/{stage}.pt")["model_config"]["subgoal"] == 0.0
        assert (tmp_path / f"data/dagger/{fam}/mpc-sg/round{rounds}_summary.parquet").exists()
        assert not (tmp_path / f"data/models/{fam}/cbf-sg").exists()
    shell = " ".join(_snake(tmp_path, "-n", "-F", "--printshellcmds", "data/eval/BT/DMP-MPC-SG/results_0.parquet",
                            "--configfile", "config/test.yaml", "config/ci.yaml").stdout.split())
    assert f"--model data/models/BT/mpc-sg/dagger{rounds}.pt" in shell, shell[-800:]
    assert "s1.variant: None → sg" in set(ab.loc[ab["planner"] == "DMP-MPC-SG", "change"])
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
    blocks = 2  # config/ci.yaml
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
    _check_report_artefacts(tmp_path, merged, planners, ("LS", "BT"), whole)
    _check_generalisation(tmp_path, merged, ("LS", "BT"))
    # restarting after completion redoes nothing
    cfgs = CI_CONFIGS
    assert "Nothing to be done" in _snake(tmp_path, "-n", "all", *cfgs).stdout
    _check_reruns_follow_the_declarations(tmp_path, cfgs, merged)
    # a --config override reruns exactly the steps that read the value (and what follows
    # them): the metacognitive controller's threshold only the DMP evaluations ...
    # (and the hyperparameter tables, which print both sections)
    shards = merged["evaluate"]["shards"]
    duals = [n for n, c in reg.items() if c.kind == "dual"]
    dry = _snake(tmp_path, "-n", "all", *cfgs, "--config", "dual={threshold: 0.9}").stdout
    # (and the generalisation matrix, whose dual arms are DMP-MPC with other S1s)
    assert _param_reruns(dry) == {"evaluate_shard", "hyper_tables", "generalise"}, dry[-2000:]
    evals = _jobs(dry, "evaluate_shard")
    assert len(evals) == len(duals) * 2 * shards and all(
        any(f"planner={n}," in w or w.endswith(f"planner={n}") for n in duals) for w in evals), evals
    assert not _jobs(dry, "train_base") and not _jobs(dry, "continual_train")
    # ... the S2 timeout every solve from the bootstrap on, never the instance sets
    dry = _snake(tmp_path, "-n", "all", *cfgs, "--config", "s2={timeout_s: 30}").stdout
    # (the tables and the matrix downstream of them rerun as "input files updated")
    assert _param_reruns(dry) == {"bootstrap_shard", "evaluate_shard"}, dry[-2000:]
    assert not _jobs(dry, "instance_set") and len(_jobs(dry, "evaluate_shard")) == len(reg) * 2 * shards
    # ... a model variant's architecture its own models and the configurations that evaluate
    # them (and the generalisation table, which reads the registry), never the default models
    dry = _snake(tmp_path, "-n", "all", *cfgs, "--config", 's1={"variants": {"sg": {"subgoal": 1.0}}}').stdout
    assert _param_reruns(dry) == {"train_base_variant", "generalisation"}, dry[-2000:]
    evals = _jobs(dry, "evaluate_shard")
    assert len(evals) == 2 * shards and all("planner=DMP-MPC-SG" in w for w in evals), evals
    assert len(_jobs(dry, "dagger_train_variant")) == 2 and not _jobs(dry, "train_base") and not _jobs(dry, "dagger_train")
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
    timing = ["runtime_ms", "cpu_ms", "s1_ms", "s2_ms"]
    pd.testing.assert_frame_equal(before.drop(columns=timing), after.drop(columns=timing))
    # the HTML report of the finished run holds every table and figure with its caption
    _snake(tmp_path, "--report", "report.html", *cfgs)
    page = (tmp_path / "report.html").read_text()
    for name in ("table1.html", "ablation.html", "table2.html", "table3.html", "table4.html", "table5.html",
                 "comparison.html", "qcomponents.html",
                 "compute.html", "compute_families.html", "hyper_s1.html", "hyper_settings.html",
                 "success_runtime.png", "continual_success.png", "continual_quality.png", "families.png",
                 "LS.png", "BT.png", "quality_visuals_BT_6.png", "generalisation.html", "generalisation.png"):
        assert name in page, name
    for caption in ("Visualising Trajectory Quality", "appendix_compute", "log axis", "Wilson 95 % intervals",
                    "dual-process motion planning, reproduced"):
        assert caption in page, caption
    # the paired evaluation (evaluate.per_family: one job per (family, shard) solving every
    # configuration) gives every configuration the rows its own jobs gave
    before = {(f, p): pd.read_parquet(tmp_path / f"data/results/{f}/{p}.parquet") for f in ("LS", "BT") for p in planners}
    per_family = ("--config", "evaluate={shards: 2, per_family: true}")
    dry = " ".join(_snake(tmp_path, "-n", "results", *cfgs, *per_family).stdout.split())
    assert "evaluate_family 4" in dry and "evaluate_shard" not in dry and "train_base" not in dry, dry[-1500:]
    assert "gather_family 2" in dry and "gather_eval" not in dry, dry[-1500:]
    _snake(tmp_path, "-j2", "results", *cfgs, *per_family)
    for (f, p), rows in before.items():
        again = pd.read_parquet(tmp_path / f"data/results/{f}/{p}.parquet")
        pd.testing.assert_frame_equal(rows.drop(columns=timing), again.drop(columns=timing), obj=f"{f}/{p}")
    assert "Nothing to be done" in _snake(tmp_path, "-n", "results", *cfgs, *per_family).stdout


@pytest.mark.slow
def test_a_killed_run_resumes_with_the_readme_commands(e2e_run, root, tmp_path):
    """The README's promise: a run killed at any point (here: Snakemake and its jobs killed
    hard, SIGKILL to the process group, while an S1 model trains after the instance set,
    bootstrap and demonstrations are done) finishes with `snakemake --unlock` and the same
    command, redoes only the killed job, and gives what an uninterrupted run gives (the e2e
    run's files, same config): `dualmp compare` on the Parquet files, equal model weights."""
    import os
    import signal
    import time

    import torch

    from dualmp.cli import main

    _ci_copy(root, tmp_path)
    target = "data/models/LS/cbf/base.pt"
    cmd = ["snakemake", "-j2", target, *CI_CONFIGS]
    run = subprocess.Popen(cmd, cwd=tmp_path, start_new_session=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    started = tmp_path / "logs/models/LS/cbf/base.log"  # the training job's log: it is running
    deadline = time.monotonic() + 120
    while not started.exists() and run.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.3)  # inside the job's process, before it could have written its model
    os.killpg(run.pid, signal.SIGKILL)
    run.wait()
    assert not (tmp_path / target).exists(), "the run finished before it was killed"
    done = tmp_path / "data/demos/LS/cbf.parquet"
    assert done.exists() and list((tmp_path / ".snakemake/locks").iterdir()), "no finished job, or no stale lock"
    finished_at = done.stat().st_mtime_ns
    _snake(tmp_path, "--unlock")
    rerun = _snake(tmp_path, *cmd[1:])
    stats = re.search(r"Job stats:\n(.*?)\n\n", rerun.stdout + rerun.stderr, re.S).group(1)
    assert re.search(r"train_base\s+1\b", stats) and re.search(r"total\s+1\b", stats), stats
    assert done.stat().st_mtime_ns == finished_at  # the finished jobs kept
    # the uninterrupted run's files at the same paths (it holds more: every family and stage)
    ref = tmp_path / "ref"
    parquets = [p.relative_to(tmp_path) for p in (tmp_path / "data").rglob("*.parquet")]
    assert len(parquets) >= 4, parquets  # instances, bootstrap results and trajectories, demos
    for rel in parquets:
        (ref / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(e2e_run / rel, ref / rel)
    assert main(["compare", str(tmp_path / "data"), str(ref / "data")]) == 0
    weights = [torch.load(d / target, map_location="cpu", weights_only=True)["state_dict"] for d in (tmp_path, e2e_run)]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


# --config overrides of keys outside the registry (where a job's trigger is the selection
# its command reads, with no configuration's resolved settings beside it)
OVERRIDES = [
    {"s1": {"train": {"epochs": 3}}},
    {"s1": {"dagger": {"replay": 0.5}}},
    {"continual": {"lr": 5.0e-5}},
    {"splits": {"probe": {"seed": 701}}},
    {"generalisation": {"eval_count": 1}},
    {"s2": {"timeout_s": 30}},
]


def _shell_jobs(dry: str) -> list[tuple[list[str], str]]:
    """(output files, `dualmp` shell command) of each job a dry run with --printshellcmds lists."""
    jobs = []
    for block in re.split(r"\n(?=\[[^\n]*\d\d:\d\d:\d\d \d{4}\]\n)", dry):
        out = re.search(r"\n\s*output: ([^\n]*)", block)
        cmd = re.search(r"Shell command: (dualmp [^>]*)", block)
        if out and cmd:
            jobs.append((out.group(1).split(", "), cmd.group(1)))
    return jobs


def _check_reruns_follow_the_declarations(tmp_path, cfgs, merged):
    """A changed config value reruns exactly the jobs whose command reads it: the outputs
    whose params changed (`snakemake --summary`: every job's, downstream ones too) are
    those of the jobs whose `dualmp` command, parsed by the CLI itself, is handed a
    different selection of the config (dualmp/config_reads.py)."""
    import shlex

    from dualmp.cli import build_parser
    from dualmp.config import merge
    from dualmp.config_reads import select

    parser = build_parser()
    jobs = []
    for outputs, cmd in _shell_jobs(_snake(tmp_path, "-n", "-F", "--printshellcmds", "all", *cfgs).stdout):
        a = parser.parse_args(shlex.split(cmd)[1:])
        if getattr(a, "config", None):
            jobs.append((outputs, a.command, vars(a)))
    assert {c for _, c, _ in jobs} >= {"instances", "solve", "train", "dagger", "cross-family-solve", "hyper", "tables"}
    for over in OVERRIDES:
        (top, value), = over.items()
        flag = f"{top}={json.dumps(value)}"
        after = merge(merged, over)
        want = {f for outputs, command, args in jobs
                if select(merged, command, args) != select(after, command, args) for f in outputs}
        summary = _snake(tmp_path, "--summary", "all", *cfgs, "--config", flag).stdout
        got = {row[0] for row in (line.split("\t") for line in summary.splitlines()) if row[-2:-1] == ["params changed"]}
        assert want and got == want, (flag, sorted(got - want)[:5], sorted(want - got)[:5])
    # adding a DAgger round redoes no earlier round: only round 2's two jobs per
    # (family, teacher) are new, and no DAgger or evaluation job reruns for its params
    dry = _snake(tmp_path, "-n", "all", *cfgs, "--config", 's1={"dagger": {"rounds": 2}}').stdout
    rounds = _jobs(dry, "dagger_relabel") + _jobs(dry, "dagger_train")
    assert len(rounds) == 2 * 2 * 2 and all(w.endswith("round=2") for w in rounds), rounds
    # (the model variant's DAgger rounds stop at the round its configuration evaluates, dagger1)
    assert not _jobs(dry, "dagger_relabel_variant") and not _jobs(dry, "dagger_train_variant")
    assert not _jobs(dry, "evaluate_shard") and not _jobs(dry, "train_base") and not _jobs(dry, "continual_train")
    assert not _jobs(dry, "train_base_variant")


def _check_generalisation(tmp_path, cfg, fams):
    """The matrix: the generalist trained on every matrix family's rows, one row per (arm,
    instance) of the first eval_count eval instances, a table row per (teacher, S1, family)."""
    from dualmp.cross_family import ARMS
    from dualmp.learning.train import load_checkpoint

    g, n = cfg["generalisation"], cfg["generalisation"]["eval_count"]
    assert list(g["families"]) == list(fams)
    for t in ("cbf", "mpc"):
        ck = load_checkpoint(tmp_path / f"data/generalisation/models/{t}/base.pt")
        assert set(ck["info"]["train_rows_by_family"]) == set(fams)
        for src in (*fams, "ALL"):
            rows = pd.read_parquet(tmp_path / f"data/generalisation/{t}/{src}.parquet")
            assert len(rows) == len(ARMS) * len(fams) * n
            for f in fams:
                first = list(pd.read_parquet(tmp_path / f"data/instances/{f}/eval.parquet")["instance_id"][:n])
                for arm in ARMS:
                    assert list(rows[(rows["family"] == f) & (rows["arm"] == arm)]["instance_id"]) == first
            assert (rows["train_family"] == src).all() and (rows["teacher"] == t).all()
    m = pd.read_csv(tmp_path / "reports/tables/generalisation.csv")
    assert len(m) == 2 * (len(fams) + 1) * len(fams) and (m["n"] == n).all()
    assert _png_size(tmp_path / "reports/figures/generalisation.png")[0] > 500


def _png_size(path):
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def _check_report_artefacts(tmp_path, cfg, planners, fams, whole):
    """The report artefacts of `all` beyond the tables: present, well-formed, and equal to a
    recomputation.  `planners`: the registry; `whole`: those without eval_count (the charts
    and the Q components hold these, as Tables 2 and 3 do)."""
    r = tmp_path / "reports"
    n_eval = cfg["splits"]["eval"]["count"]
    # family figures (MPC and DMP-MPC trajectories), the paper's grid, the quality visuals
    for fam in fams:
        assert _png_size(r / f"figures/families/{fam}.png") == (1050, 750)
        assert (r / f"figures/families/{fam}.pdf").stat().st_size > 5000
    assert _png_size(r / "figures/families.png")[0] == 1050
    (fam, idx), = cfg["figures"]["quality_visuals"]
    assert _png_size(r / f"figures/quality_visuals_{fam}_{idx}.png") == (1050, 690)
    log = (tmp_path / f"logs/figures/quality_visuals_{fam}_{idx}.log").read_text()
    assert f"index {idx} mod {n_eval} = {idx % n_eval}" in log  # the fallback is said, not silent
    # the CL figures are a grid (one row for two families), not a strip
    assert _png_size(r / "figures/continual_success.png") == (1050, 450)
    # charts: the paper's Table-1 rows (a `compare` entry), with Table 3's numbers
    ch = pd.read_csv(r / "figures/success_runtime.csv").set_index(["planner", "family"])
    t3 = pd.read_csv(r / "tables/table3.csv").set_index(["planner", "family"])
    from dualmp.configurations import registry

    reg = registry(cfg)
    charted = [p for p in whole if reg[p].compare]
    assert 0 < len(charted) < len(whole) and len(ch) == len(charted) * (len(fams) + 1)
    assert list(dict.fromkeys(ch.index.get_level_values("planner"))) == charted  # Table 2's row order
    for key in ("success_pct", "success_pct_lo", "rt_mean_ms", "rt_mean_ms_hi"):
        for pl in charted:
            for f in fams:
                assert ch.loc[(pl, f), key] == pytest.approx(t3.loc[(pl, f), key], nan_ok=True), (pl, f, key)
    # Q components: one row per (planner, family) plus the macro rows; means recomputed from the results
    qc = pd.read_csv(r / "tables/qcomponents.csv").set_index(["planner", "family"])
    assert len(qc) == len(whole) * (len(fams) + 1)
    for pl in whole:
        for f in fams:
            res = pd.read_parquet(tmp_path / f"data/results/{f}/{pl}.parquet")
            ok = res[res["success"].astype(bool)]
            for col in ("eta_path", "eta_smooth", "eta_clear", "quality"):
                want = ok[col].mean() if len(ok) else np.nan
                assert qc.loc[(pl, f), col] == pytest.approx(want, nan_ok=True), (pl, f, col)
            assert qc.loc[(pl, f), "n_success"] == len(ok)
    # compute: every job of this run's stages, from the benchmark files
    cp = pd.read_csv(r / "tables/compute.csv").set_index("stage")
    shards = cfg["evaluate"]["shards"]
    for pl in planners:
        assert cp.loc[f"evaluation: {pl}", "jobs"] == len(fams) * shards
    assert cp.loc["instances", "jobs"] == 3 * len(fams)
    # each teacher's base model, and those of the model variants the registry evaluates
    from dualmp.configurations import S1Spec, registry

    variants = {(c.s1.teacher, c.s1.variant) for c in registry(cfg).values() if isinstance(c.s1, S1Spec) and c.s1.variant}
    assert variants == {("mpc", "sg")}
    assert cp.loc["S1 base training", "jobs"] == (2 + len(variants)) * len(fams)
    assert cp.loc["total", "wall_s"] == pytest.approx(cp.drop("total")["wall_s"].sum())
    assert "Machine: CPU:" in (r / "tables/compute.md").read_text()
    # hyperparameters from the checkpoint and the config actually used
    hs = pd.read_csv(r / "tables/hyper_s1.csv", keep_default_na=False).set_index("description")
    assert hs.loc["Dimensions of the MLP prediction head", "ours"] == "448→256→256→2"
    st = pd.read_csv(r / "tables/hyper_settings.csv", keep_default_na=False).set_index("description")
    assert st.loc["Baseline training epochs", "ours"] == str(cfg["s1"]["train"]["epochs"])
    # every table as an HTML page for the report
    for t in ("table1", "table2", "table3", "table4", "table5", "ablation", "comparison", "qcomponents", "compute",
              "compute_families",
              "hyper_s1", "hyper_settings"):
        page = (r / f"html/{t}.html").read_text()
        assert page.count("<table>") >= 1 and "<td>" in page, t
    # progress lines in the rules' logs; the training CSV has every epoch
    ev = (tmp_path / "logs/eval/LS/MPC/shard_0.log").read_text()
    assert "solve MPC 1/" in ev and "ETA" in ev
    tr = (tmp_path / "logs/models/LS/cbf/base.log").read_text()
    n_ep = cfg["s1"]["train"]["epochs"]
    assert f"train epoch {n_ep}/{n_ep}" in tr
    assert len(pd.read_csv(tmp_path / "data/models/LS/cbf/base_training.csv")) == n_ep
    dg = (tmp_path / "logs/dagger/LS/cbf/round1.log").read_text()
    assert f"dagger cbf {cfg['splits']['train']['count']}/{cfg['splits']['train']['count']}" in dg
