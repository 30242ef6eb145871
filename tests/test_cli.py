"""The `dualmp` CLI: real files out, one-line errors for bad input."""
from __future__ import annotations

import subprocess
from pathlib import Path
import sys

import pandas as pd
from pandas.testing import assert_frame_equal
import pytest
import yaml

from dualmp.cli import main

from conftest import step_table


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


def test_dagger_relabels_without_init_and_bad_dagger_config_are_named(tmp_path, root, capsys):
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    inst = tmp_path / "train.parquet"
    assert main(["instances", "--family", "LS", "--split", "train", "--config", *cfgs, "--out", str(inst)]) == 0
    demos = tmp_path / "demos.parquet"
    pd.DataFrame({"instance_id": ["LS-train-0000"] * 2, "family": "LS", "teacher": "cbf", "step": [0, 1],
                  "x": [5.0, 4.9], "y": [5.0, 4.9], "ux": [-1.0, -1.0], "uy": [-1.0, -1.0],
                  "x_next": [4.9, 4.8], "y_next": [4.9, 4.8]}).to_parquet(demos)
    out = tmp_path / "m.pt"
    rc = main(["train", "--demos", str(demos), "--instances", str(inst), "--config", *cfgs,
               "--dagger", str(demos), "--out", str(out)])
    assert rc == 2 and not out.exists()
    assert "--dagger needs --init" in capsys.readouterr().err
    # a model variant: one of s1.variants, for a new model only
    for extra, msg in ((["--variant", "rg"], "'rg' is not a model variant"),
                       (["--variant", "sg", "--init", str(out)], "--variant sets the architecture of a new model")):
        rc = main(["train", "--demos", str(demos), "--instances", str(inst), "--config", *cfgs, *extra, "--out", str(out)])
        assert rc == 2 and not out.exists() and msg in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"s1": {"dagger": {"replay": 1.5}}}))
    rc = main(["dagger", "--model", str(out), "--teacher", "cbf", "--instances", str(inst),
               "--config", *cfgs, str(bad), "--out", str(tmp_path / "d.parquet")])
    assert rc == 2 and "s1.dagger.replay" in capsys.readouterr().err


def test_version_and_help_on_every_option(capsys):
    import argparse

    from dualmp import __version__
    from dualmp.cli import build_parser

    proc = subprocess.run([sys.executable, "-m", "dualmp.cli", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"dualmp {__version__}"
    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    undocumented = [f"{name} {a.option_strings or a.dest}" for name, sp in subs.choices.items()
                    for a in sp._actions if not isinstance(a, argparse._HelpAction) and not a.help]
    assert undocumented == []
    assert {c.dest for c in subs._choices_actions} == set(subs.choices)  # every subcommand has help text
    assert all(c.help for c in subs._choices_actions)


def test_cli_start_up_does_not_load_the_heavy_libraries():
    """Each Snakemake job is one CLI call: parsing arguments must not import pandas,
    torch or CasADi (each step imports what it uses)."""
    code = "import sys, dualmp.cli; dualmp.cli.build_parser(); print(sorted(m for m in ('pandas', 'torch', 'casadi', 'matplotlib') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def test_an_s2_solve_does_not_import_torch(tmp_path, root):
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    inst = tmp_path / "eval.parquet"
    assert main(["instances", "--family", "LS", "--split", "eval", "--config", *cfgs, "--out", str(inst)]) == 0
    code = ("import sys; from dualmp.cli import main; "
            f"rc = main(['solve', '--instances', {str(inst)!r}, '--planner', 'CBF', '--index', '0', '--config', "
            f"{cfgs[0]!r}, {cfgs[1]!r}, '--out', {str(tmp_path / 'r.parquet')!r}]); print(rc, 'torch' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.split() == ["0", "False"], proc.stderr[-2000:]


def test_a_dagger_relabel_does_not_import_torch(tmp_path, root, checkpoint):
    """S1's rollouts run on the numpy forward pass, so relabelling pays no torch import."""
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    inst = tmp_path / "train.parquet"
    assert main(["instances", "--family", "LS", "--split", "train", "--config", *cfgs, "--out", str(inst)]) == 0
    code = ("import sys; from dualmp.cli import main; "
            f"rc = main(['dagger', '--model', {str(checkpoint)!r}, '--teacher', 'cbf', '--instances', {str(inst)!r}, "
            f"'--config', {cfgs[0]!r}, {cfgs[1]!r}, '--out', {str(tmp_path / 'r.parquet')!r}, "
            f"'--summary', {str(tmp_path / 's.parquet')!r}]); print(rc, 'torch' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert proc.stdout.split()[-2:] == ["0", "False"], proc.stderr[-2000:]
    assert len(pd.read_parquet(tmp_path / "s.parquet")) == 3  # every instance has its summary row


def test_solve_several_planners_in_one_call(tmp_path, root, checkpoint, capsys):
    """`solve --planner A B ...` (evaluate.per_family): each configuration's rows are the ones
    a call of its own gives (non-timing columns), its S1 checkpoint is filled into the
    --model template from its registry entry, and --eval-counts gives a study its first N."""
    import shutil

    from dualmp import config as cfgmod
    from dualmp.configurations import registry

    over = tmp_path / "study.yaml"
    over.write_text("configurations:\n  DMP-MPC-e60: {eval_count: 2}\n"
                    "  NN-SG: {label: NN-SG, s1: {teacher: cbf, stage: base, variant: sg}}\n")  # cbf-sg/base.pt alone
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml"), str(over)]
    inst = tmp_path / "eval.parquet"
    assert main(["instances", "--family", "LS", "--split", "eval", "--config", *cfgs, "--out", str(inst)]) == 0
    names = ["NN", "NN-SG", "CBF", "DMP-CBF", "DMP-MPC-e60"]
    reg = registry(cfgmod.load(cfgs))
    models = tmp_path / "models"
    for n in names:
        if reg[n].s1 is not None:
            path = Path(reg[n].model_path("LS", str(models)))
            path.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(checkpoint, path)
    table = tmp_path / "portfolio.parquet"  # the dual configurations' step model
    step_table("LS", [(1.0, 60, True)]).to_parquet(table)
    template = str(models / "LS" / "{teacher}" / "{stage}.pt")  # the default model's directory only
    assert main(["solve", "--instances", str(inst), "--planner", *names, "--model", template,
                 "--portfolio", str(table), "--config", *cfgs, "--out", str(tmp_path / "x_{planner}.parquet")]) == 2
    assert "NN-SG evaluates model variant sg; use {model}" in capsys.readouterr().err
    template = str(models / "LS" / "{model}" / "{stage}.pt")
    assert main(["solve", "--instances", str(inst), "--planner", *names, "--model", template, "--eval-counts",
                 "--portfolio", str(table), "--config", *cfgs, "--out", str(tmp_path / "all_{planner}.parquet"),
                 "--trajectories", str(tmp_path / "traj_{planner}.parquet")]) == 0
    timing = ["runtime_ms", "s1_ms", "s2_ms", "cpu_ms"]
    for n in names:
        alone = tmp_path / f"alone_{n}.parquet"
        model = ["--model", reg[n].model_path("LS", str(models))] if reg[n].s1 is not None else []
        first = ["--first", "2"] if n == "DMP-MPC-e60" else []
        assert main(["solve", "--instances", str(inst), "--planner", n, *model, *first, "--portfolio", str(table),
                     "--config", *cfgs,
                     "--out", str(alone)]) == 0
        together = pd.read_parquet(tmp_path / f"all_{n}.parquet")
        assert len(together) == (2 if n == "DMP-MPC-e60" else 3)
        assert_frame_equal(together.drop(columns=timing), pd.read_parquet(alone).drop(columns=timing))
        assert list(pd.read_parquet(tmp_path / f"traj_{n}.parquet")["instance_id"]) == list(together["instance_id"])
    assert (pd.read_parquet(tmp_path / "all_DMP-CBF.parquet")["escalated"]).any()  # both systems ran
    capsys.readouterr()
    assert main(["solve", "--instances", str(inst), "--planner", "CBF", "MPC", "--config", *cfgs,
                 "--out", str(tmp_path / "one.parquet")]) == 2
    assert "--out must hold {planner}" in capsys.readouterr().err
    assert main(["solve", "--instances", str(inst), "--planner", "CBF", "CBF", "--config", *cfgs,
                 "--out", str(tmp_path / "{planner}.parquet")]) == 2
    assert "names a planner twice" in capsys.readouterr().err


def test_solve_and_gather_first_n(tmp_path, root, capsys):
    """A study's `--first N`: the shards split the first N instances, and gather checks
    exactly those (the others are not expected)."""
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    inst = tmp_path / "eval.parquet"
    assert main(["instances", "--family", "LS", "--split", "eval", "--config", *cfgs, "--out", str(inst)]) == 0
    shards = []
    for k in range(2):
        out = tmp_path / f"r{k}.parquet"
        assert main(["solve", "--instances", str(inst), "--planner", "CBF", "--first", "2", "--shard", f"{k}/2",
                     "--config", *cfgs, "--out", str(out)]) == 0
        shards.append(str(out))
    assert [list(pd.read_parquet(s)["instance_id"]) for s in shards] == [["LS-eval-0000"], ["LS-eval-0001"]]
    g = tmp_path / "g.parquet"
    assert main(["gather", "--instances", str(inst), "--first", "2", "--results", *shards, "--out", str(g)]) == 0
    assert list(pd.read_parquet(g)["instance_id"]) == ["LS-eval-0000", "LS-eval-0001"]
    # a row does not depend on the shard it was solved in, nor on how many instances are kept
    whole = tmp_path / "whole.parquet"
    assert main(["solve", "--instances", str(inst), "--planner", "CBF", "--config", *cfgs, "--out", str(whole)]) == 0
    timing = ["runtime_ms", "s1_ms", "s2_ms", "cpu_ms"]
    assert_frame_equal(pd.read_parquet(g).drop(columns=timing),
                       pd.read_parquet(whole).drop(columns=timing).head(2), check_dtype=False)
    capsys.readouterr()
    assert main(["gather", "--instances", str(inst), "--results", *shards, "--out", str(tmp_path / "x.parquet")]) == 2
    assert "1 missing ['LS-eval-0002']" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse's own usage error
        main(["solve", "--instances", str(inst), "--planner", "CBF", "--first", "0", "--out", str(g)])
    assert exc.value.code == 2 and "must be at least 1" in capsys.readouterr().err


def test_gather_joins_every_planner_of_a_paired_evaluation(tmp_path, root, capsys):
    """`gather --planner A B --eval-counts`: the shards of one paired evaluation (every
    planner in each shard's job) give each planner's file in instance order, a study's on
    its first eval_count instances, with the rows each planner's own solve gives."""
    over = tmp_path / "study.yaml"
    over.write_text("configurations:\n  CBF-first2:\n    label: CBF (first 2)\n    eval_count: 2\n"
                    "    s2: {planner: cbf}\n")
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml"), str(over)]
    inst = tmp_path / "eval.parquet"
    assert main(["instances", "--family", "LS", "--split", "eval", "--config", *cfgs, "--out", str(inst)]) == 0
    names = ["CBF", "CBF-first2"]
    for k in range(2):
        assert main(["solve", "--instances", str(inst), "--planner", *names, "--eval-counts", "--shard", f"{k}/2",
                     "--config", *cfgs, "--out", str(tmp_path / f"{{planner}}_{k}.parquet"),
                     "--trajectories", str(tmp_path / f"t_{{planner}}_{k}.parquet")]) == 0
    shards = [str(tmp_path / f"{{planner}}_{k}.parquet") for k in range(2)]
    trajs = [str(tmp_path / f"t_{{planner}}_{k}.parquet") for k in range(2)]
    assert main(["gather", "--instances", str(inst), "--planner", *names, "--eval-counts", "--config", *cfgs,
                 "--results", *shards, "--out", str(tmp_path / "g_{planner}.parquet"),
                 "--trajectories", *trajs, "--trajectories-out", str(tmp_path / "gt_{planner}.parquet")]) == 0
    timing = ["runtime_ms", "s1_ms", "s2_ms", "cpu_ms"]
    for name, n in (("CBF", 3), ("CBF-first2", 2)):
        got = pd.read_parquet(tmp_path / f"g_{name}.parquet")
        assert list(got["instance_id"]) == [f"LS-eval-{i:04d}" for i in range(n)]
        assert list(pd.read_parquet(tmp_path / f"gt_{name}.parquet")["instance_id"]) == list(got["instance_id"])
        alone = tmp_path / f"alone_{name}.parquet"
        assert main(["solve", "--instances", str(inst), "--planner", name, "--eval-counts", "--config", *cfgs,
                     "--out", str(alone)]) == 0
        assert_frame_equal(got.drop(columns=timing), pd.read_parquet(alone).drop(columns=timing), check_dtype=False)
    capsys.readouterr()
    assert main(["gather", "--instances", str(inst), "--planner", *names, "--results", *shards,
                 "--out", str(tmp_path / "one.parquet")]) == 2
    assert "--out must hold {planner}" in capsys.readouterr().err
    # without --eval-counts the study's shards lack the third instance: named, nothing written
    assert main(["gather", "--instances", str(inst), "--planner", *names, "--results", *shards,
                 "--out", str(tmp_path / "x_{planner}.parquet")]) == 2
    assert "1 missing ['LS-eval-0002']" in capsys.readouterr().err
    assert not (tmp_path / "x_CBF-first2.parquet").exists()


def test_continual_probe_solves_every_stage_as_solve_does(tmp_path, root, checkpoint, capsys):
    """`continual-probe`: each stage's rows are the ones `solve --planner NN --model` gives
    with that stage's checkpoint (non-timing columns), and probe.parquet stacks the stages
    in the order given; a malformed --stage or a --results without {stage} is one line."""
    import torch

    from dualmp.learning.model import ModelConfig, S1Policy
    from dualmp.learning.train import make_checkpoint, save_checkpoint

    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    inst = tmp_path / "probe.parquet"
    assert main(["instances", "--family", "LS", "--split", "probe", "--config", *cfgs, "--out", str(inst)]) == 0
    torch.manual_seed(3)
    other = tmp_path / "block0.pt"
    save_checkpoint(make_checkpoint(S1Policy(ModelConfig()), {}, {}), other)
    stages = {"Base": checkpoint, "B0": other}
    results = str(tmp_path / "probe_{stage}.parquet")

    def probe(specs, results, out):
        return main(["continual-probe", "--instances", str(inst), "--family", "LS", "--teacher", "cbf",
                     "--config", *cfgs, "--stage", *specs, "--results", results, "--out", str(out)])

    assert probe([f"{s}={p}" for s, p in stages.items()], results, tmp_path / "probe_all.parquet") == 0
    timing = ["runtime_ms", "s1_ms", "s2_ms", "cpu_ms"]
    n = len(pd.read_parquet(inst))
    for stage, model in stages.items():
        alone = tmp_path / f"alone_{stage}.parquet"
        assert main(["solve", "--instances", str(inst), "--planner", "NN", "--model", str(model), "--config", *cfgs,
                     "--out", str(alone)]) == 0
        assert_frame_equal(pd.read_parquet(tmp_path / f"probe_{stage}.parquet").drop(columns=timing),
                           pd.read_parquet(alone).drop(columns=timing))
    stacked = pd.read_parquet(tmp_path / "probe_all.parquet")
    assert list(stacked["stage"]) == ["Base"] * n + ["B0"] * n and set(stacked["teacher"]) == {"cbf"}
    capsys.readouterr()
    assert probe([f"Base{checkpoint}"], results, tmp_path / "x.parquet") == 2
    assert "--stage wants STAGE=FILE" in capsys.readouterr().err
    assert probe([f"Base={checkpoint}"], str(tmp_path / "one.parquet"), tmp_path / "x.parquet") == 2
    assert "must hold {stage}" in capsys.readouterr().err and not (tmp_path / "x.parquet").exists()
