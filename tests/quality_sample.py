"""The stored sample of tests/test_quality_bar.py: non-timing results of NN, DMP-CBF
(interleave) and DMP-CBF (restart) on hand-made scenarios, with an untrained, lively
S1 policy (seeded).  The stored file was written by commit 64eceb9, before the
quality bar and the comfort preference, whose planners took these options as keyword
arguments (``PYTHONPATH=<checkout of 64eceb9>:tests python tests/quality_sample.py
tests/data/quality_sample.npz`` there); the planners here are the same, built with the
settings dataclasses.
"""
from __future__ import annotations

import sys

import numpy as np
import torch

from dualmp.learning.model import ModelConfig, S1Policy
from dualmp.metrics import difficulty
from dualmp.planners.cbf import CBFPlanner
from dualmp.planners.dual import DualPlanner
from dualmp.planners.neural import NeuralPlanner
from dualmp.solve import solve_batch

from conftest import mc_settings, s1_options
from s1_helpers import box_scenario

COLUMNS = ("success", "solved_by", "escalated", "status", "steps", "quality", "eta_path", "eta_smooth",
           "eta_clear", "min_clearance", "path_length", "correctness", "confidence")
N_SCENARIOS = 8


def policy() -> S1Policy:
    torch.manual_seed(3)
    m = S1Policy(ModelConfig())
    with torch.no_grad():
        m.du_std.fill_(2.5)
    return m.eval()


def scenarios() -> list:
    out = []
    for i in range(N_SCENARIOS):
        sc = box_scenario(i)
        sc.difficulty = difficulty(sc)
        out.append(sc)
    return out


def planners(nn_options: dict | None = None, mc_options: dict | None = None) -> dict:
    """The sampled planners, with extra S1Options / DualSettings values."""
    nn_o, mc_o = dict(nn_options or {}), dict(mc_options or {})
    m = policy()
    s1 = lambda: NeuralPlanner(m, s1_options(capture_radius=2.0, **nn_o))  # noqa: E731
    dual = dict(deadline_pace=0.15, deadline_share=0.7, **mc_o)
    return {"NN": s1(),
            "DMP-CBF": DualPlanner(s1(), CBFPlanner(), mc_settings(handover="interleave", **dual), name="DMP-CBF"),
            "DMP-CBF-restart": DualPlanner(s1(), CBFPlanner(), mc_settings(handover="restart", **mc_o),
                                           name="DMP-CBF-restart")}


def sample(nn_options: dict | None = None, mc_options: dict | None = None) -> dict[str, np.ndarray]:
    """name -> array: per planner the result columns and the concatenated states."""
    out: dict[str, np.ndarray] = {}
    scs = scenarios()
    for name, p in planners(nn_options, mc_options).items():
        res, trj, ros = solve_batch(p, scs, 60.0, name)
        for c in COLUMNS:
            out[f"{name}/{c}"] = res[c].to_numpy()
        out[f"{name}/states"] = np.concatenate([r.states for r in ros])
    return out


if __name__ == "__main__":
    torch.set_num_threads(1)
    np.savez_compressed(sys.argv[1], **{k: (v.astype(str) if v.dtype == object else v) for k, v in sample().items()})
