"""Atomic writes (a killed writer leaves no partial file) and corrupt files named in one line."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pandas as pd
import pytest
import torch

from dualmp.cli import main
from dualmp.learning.model import ModelConfig, S1Policy
from dualmp.learning.train import make_checkpoint, save_checkpoint

# Each case runs in a child process whose low-level writer writes half its data
# to whatever path it was given and then SIGKILLs the process, as a job killed
# mid-write would be.  The target must then hold its old content (or not exist).
KILL_CASES = {
    "checkpoint": (
        "model.pt",
        """
        import torch
        from dualmp.learning.train import save_checkpoint
        def half_then_die(obj, f, *a, **k):
            open(f, "wb").write(b"PK\\x03\\x04 half a zip")
            os.kill(os.getpid(), signal.SIGKILL)
        torch.save = half_then_die
        save_checkpoint({"format": "x"}, TARGET)
        """,
    ),
    "table": (
        "table2.md",
        """
        import pandas as pd
        from pathlib import Path
        from dualmp.reports.render import write_md_csv_tex
        def half_then_die(self, text, *a, **k):
            open(self, "w").write(text[: len(text) // 2])
            os.kill(os.getpid(), signal.SIGKILL)
        Path.write_text = half_then_die
        write_md_csv_tex(Path(TARGET).parent, "table2", "# a table\\n" * 50, pd.DataFrame({"a": [1]}), "tex")
        """,
    ),
    "training_log": (
        "base_training.csv",
        """
        import csv
        from dualmp.learning.train import write_log
        class Dying:
            def __init__(self, fh, **k): self.fh = fh
            def writeheader(self): self.fh.write("epoch,lo"); self.fh.flush(); os.kill(os.getpid(), signal.SIGKILL)
        csv.DictWriter = Dying
        write_log([{"epoch": 1}], TARGET)
        """,
    ),
    "instances": (
        "eval.parquet",
        """
        import pandas as pd
        from dualmp.scenario import write_instances
        def half_then_die(self, path, *a, **k):
            open(path, "wb").write(b"PAR1 half")
            os.kill(os.getpid(), signal.SIGKILL)
        pd.DataFrame.to_parquet = half_then_die
        write_instances([], TARGET)
        """,
    ),
    "figure": (
        "LS.png",
        """
        import matplotlib.figure
        from dualmp.io import save_figure
        def half_then_die(self, path, *a, **k):
            open(path, "wb").write(b"\\x89PNG half")
            os.kill(os.getpid(), signal.SIGKILL)
        matplotlib.figure.Figure.savefig = half_then_die
        import matplotlib.pyplot as plt
        save_figure(plt.figure(), TARGET)
        """,
    ),
}


@pytest.mark.parametrize("case", sorted(KILL_CASES))
@pytest.mark.parametrize("existed", [False, True], ids=["new", "overwrite"])
def test_a_writer_killed_mid_write_leaves_no_partial_file(tmp_path, case, existed):
    name, body = KILL_CASES[case]
    target = tmp_path / "out" / name
    if existed:
        target.parent.mkdir()
        target.write_bytes(b"the previous complete file")
    code = "import os, signal\nTARGET = %r\n" % str(target) + textwrap.dedent(body)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr  # it really died mid-write
    if existed:
        assert target.read_bytes() == b"the previous complete file"
    else:
        assert not target.exists()


def _checkpoint(path):
    model = S1Policy(ModelConfig(conv_channels=(4, 4, 4), sit_width=8, dyn_width=8, goal_width=8, hidden=8))
    save_checkpoint(make_checkpoint(model, {}, {}), path)


@pytest.fixture(scope="module")
def eval_instances(tmp_path_factory, root):
    inst = tmp_path_factory.mktemp("inst") / "eval.parquet"
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    assert main(["instances", "--family", "LS", "--split", "eval", "--config", *cfgs, "--out", str(inst)]) == 0
    return inst


@pytest.mark.parametrize("damage, command", [("truncated", "solve"), ("garbage", "solve"), ("foreign", "solve"),
                                             ("missing", "solve"), ("truncated", "dagger")])
def test_a_corrupt_model_is_one_line_with_exit_status_2(tmp_path, root, eval_instances, damage, command):
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    bad = tmp_path / "model.pt"
    if damage != "missing":
        _checkpoint(bad)
        data = bad.read_bytes()
        if damage == "truncated":
            bad.write_bytes(data[: len(data) // 2])
        elif damage == "garbage":
            bad.write_bytes(b"not a checkpoint at all")
        else:
            torch.save({"weights": [1, 2]}, bad)
    out = tmp_path / "out.parquet"
    argv = {
        "solve": ["solve", "--instances", str(eval_instances), "--planner", "NN", "--model", str(bad)],
        "dagger": ["dagger", "--model", str(bad), "--teacher", "cbf", "--instances", str(eval_instances)],
    }[command] + ["--config", *cfgs, "--out", str(out)]
    proc = subprocess.run([sys.executable, "-m", "dualmp.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert "Traceback" not in proc.stderr and str(bad) in lines[-1], proc.stderr[-2000:]
    assert lines[-1].startswith(f"dualmp {command}: error:")
    assert not out.exists()


def test_train_from_a_corrupt_init_is_named(tmp_path, root, capsys):
    cfgs = [str(root / "config/config.yaml"), str(root / "config/test.yaml")]
    inst = tmp_path / "train.parquet"
    assert main(["instances", "--family", "LS", "--split", "train", "--config", *cfgs, "--out", str(inst)]) == 0
    demos = tmp_path / "demos.parquet"
    pd.DataFrame({"instance_id": ["LS-train-0000"] * 2, "family": "LS", "teacher": "cbf", "step": [0, 1],
                  "x": [5.0, 4.9], "y": [5.0, 4.9], "ux": [-1.0, -1.0], "uy": [-1.0, -1.0],
                  "x_next": [4.9, 4.8], "y_next": [4.9, 4.8]}).to_parquet(demos)
    bad = tmp_path / "init.pt"
    bad.write_bytes(b"\x00" * 100)
    out = tmp_path / "m.pt"
    rc = main(["train", "--demos", str(demos), "--instances", str(inst), "--config", *cfgs,
               "--init", str(bad), "--out", str(out)])
    assert rc == 2 and not out.exists()
    assert f"checkpoint {bad} is corrupt" in capsys.readouterr().err
