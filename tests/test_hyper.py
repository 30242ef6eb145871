"""Hyperparameter tables (reports/hyper.py): rendered from the config and the checkpoint."""
from __future__ import annotations

import pandas as pd
import pytest

from dualmp.learning.train import model_from_checkpoint, save_checkpoint, train_model
from dualmp.reports.hyper import build_hyper

from s1_helpers import pursuit_demos


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory, test_cfg):
    d = tmp_path_factory.mktemp("ck")
    df, scs = pursuit_demos(2)
    base = train_model(df, scs, {**test_cfg["s1"]["train"], "epochs": 1})
    save_checkpoint(base, d / "base.pt")
    cl = train_model(df, scs, {**test_cfg["s1"]["train"], "epochs": 1, "lr": 1e-4}, init=base)
    save_checkpoint(cl, d / "block0.pt")
    return d / "base.pt", d / "block0.pt", base


def test_tables_follow_the_checkpoint_and_config(checkpoints, test_cfg, tmp_path):
    base_p, cl_p, base = checkpoints
    paths = build_hyper(test_cfg, base_p, tmp_path, continual_ckpt=cl_p)
    assert sorted(p.name for p in paths) == sorted(f"{s}.{e}" for s in ("hyper_s1", "hyper_settings")
                                                   for e in ("md", "csv", "tex"))
    s1 = pd.read_csv(tmp_path / "hyper_s1.csv", keep_default_na=False).set_index("description")
    assert s1.loc["Dimensions of the MLP prediction head", "ours"] == "448→256→256→2"
    assert s1.loc["Dimensions of the MLP prediction head", "paper"] == "320→256→256→2"
    n = sum(p.numel() for p in model_from_checkpoint(base).parameters())
    assert s1.loc["Trainable parameters", "ours"] == f"{n:,}"
    st = pd.read_csv(tmp_path / "hyper_settings.csv", keep_default_na=False).set_index("description")
    sp = test_cfg["splits"]
    assert st.loc["Seeds of the train / eval / probe instance sets", "ours"] == \
        f"{sp['train']['seed']} / {sp['eval']['seed']} / {sp['probe']['seed']}"
    assert st.loc["Baseline training epochs", "ours"] == "1"  # what the checkpoint was trained with
    assert st.loc["Learning rate and weight decay", "ours"] == \
        f"base {test_cfg['s1']['train']['lr']:g}, continual 0.0001 / 1e-05"
    assert st.loc["Planning timeout per scenario", "ours"] == f"{test_cfg['s2']['timeout_s']:g} s"
    blocks = test_cfg["continual"]["blocks"]
    assert st.loc["Continual-learning block size and ordering seed", "ours"].endswith(
        f"({sp['eval']['count']} eval / {blocks} blocks) / {test_cfg['continual']['seed']}")
    md = (tmp_path / "hyper_settings.md").read_text()
    assert len({ln.count("|") for ln in md.splitlines() if ln.startswith("|")}) == 1
