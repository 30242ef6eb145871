"""Checkpoints read without torch hold exactly what torch.load reads, and bad files are named."""
from __future__ import annotations

import subprocess
import sys
import zipfile

import numpy as np
import pytest
import torch

from dualmp.learning.checkpoint import CheckpointError, read_checkpoint
from dualmp.learning.model import ModelConfig, S1Policy
from dualmp.learning.train import load_checkpoint, make_checkpoint, save_checkpoint


@pytest.fixture()
def saved(tmp_path):
    torch.manual_seed(4)
    m = S1Policy(ModelConfig())
    with torch.no_grad():
        m.du_std.fill_(0.3)
    path = tmp_path / "s1.pt"
    save_checkpoint(make_checkpoint(m, {"epochs": 3}, {"best_epoch": 2}, ood={"mean": [1.0, 2.5], "n": 7}), path)
    return path


def test_the_numpy_reader_equals_torch_load(saved):
    ref = load_checkpoint(saved)
    got = read_checkpoint(saved)
    assert got.keys() == ref.keys()
    assert got["model_config"] == ref["model_config"] and got["ood"] == ref["ood"]
    assert got["train_config"] == ref["train_config"] and got["info"] == ref["info"]
    for part in ("state_dict", "norm"):
        assert got[part].keys() == ref[part].keys()
        for k, v in ref[part].items():
            assert isinstance(got[part][k], np.ndarray) and got[part][k].dtype == np.float32
            np.testing.assert_array_equal(got[part][k], v.numpy())


def test_bad_files_are_named(tmp_path, saved):
    with pytest.raises(CheckpointError, match="does not exist"):
        read_checkpoint(tmp_path / "none.pt")
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(saved.read_bytes()[:5000])
    with pytest.raises(CheckpointError, match=f"checkpoint {trunc} is corrupt"):
        read_checkpoint(trunc)
    other = tmp_path / "other.pt"
    torch.save({"state_dict": {}}, other)
    with pytest.raises(CheckpointError, match="not a dualmp S1 checkpoint"):
        read_checkpoint(other)


def test_foreign_globals_are_refused(tmp_path):
    """Like weights_only=True: a pickle naming any other global is not unpickled."""
    evil = tmp_path / "evil.pt"
    torch.save({"format": "dualmp-s1-policy", "format_version": 1, "x": zipfile.ZipInfo("a")}, evil)
    with pytest.raises(CheckpointError, match="not allowed"):
        read_checkpoint(evil)


def test_s1_plans_in_a_process_where_torch_cannot_be_imported(saved):
    """Run-time S1 (the NN planner on a checkpoint file) never imports torch."""
    code = (
        "import sys; sys.modules['torch'] = None\n"  # any `import torch` now raises ImportError
        "from dualmp.planners.neural import NeuralPlanner\n"
        "from dualmp.planners.s1_options import S1Options\n"
        "from dualmp.scenario import Scenario\n"
        "from dualmp.dynamics import Drift\n"
        f"p = NeuralPlanner({str(saved)!r}, S1Options.from_config())\n"
        "sc = Scenario(bounds=(-10, 10, -10, 10), start=(5, 5), goal=(0, 0), obstacles=[[1, 1, 2, 2]],"
        " drift=Drift('sink', a=0.5, b=0.4, shear=0.3))\n"
        "r = p.plan(sc)\n"
        "assert r.status != 'error', r.error\n"
        "print(r.steps, r.stats['net_evals'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    steps, evals = (int(v) for v in out.stdout.split())
    assert steps > 0 and evals > 0
