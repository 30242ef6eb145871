"""The paper's hyperparameter tables (appendix "Parameters and Hyperparameters"), from this run.

Why: typed tables drift away from the code; these are rendered from the
config the run actually used and from the S1 checkpoint itself (its stored
``model_config`` is the architecture that was trained, its ``train_config``
the merged training options), so they cannot disagree with the run.  Each
row puts the paper's value beside ours; the paper column is typed from the
paper (``PAPER_S1``, ``PAPER_SETTINGS``) and is the only typed part.

* ``hyper_s1``: S1 architecture (paper Table "S1 model parameters") and the
  training options the checkpoint holds.
* ``hyper_settings``: training, benchmark and reproducibility settings
  (paper Table "Key training, benchmark, and reproducibility hyperparameters").
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import pandas as pd

from .render import md_table, tex_escape, tex_table, write_md_csv_tex

# typed from the paper (Dual Process Motion Planning, appendix tables appendix_s1 / appendix_experiment_settings)
PAPER_S1 = {
    "conv": "d_ctx→64→128→128", "kernel": "3", "pool": "adaptive average pooling", "sit_dyn": "128 / 128",
    "goal": "64", "head": "320→256→256→2", "hidden": "256", "conv_last": "128", "dropout": "0.05",
}
PAPER_SETTINGS = {
    "optimizer": "AdamW", "lr_wd": "1e-4 / 1e-5", "batch_val": "64 / 0.10", "clip": "5.0", "huber": "Huber, δ = 1.0",
    "cl_epochs": "12", "base_epochs": "35", "seeds": "7 / 8 / 700", "block": "100 / 42", "workers": "16 / 16",
    "dt_horizon": "0.075 s / 900 steps", "grid": "25×25 / 2 cells", "rollout": "8 steps / every 8 batches",
    "filter": "policy", "replay": "0.60", "dagger_states": "4", "weights": "1.0 / 1.0", "timeout": "60 s",
}


def _count(n: int, noun: str) -> str:
    """'1 shard', '4 shards'."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _g(x: float) -> str:
    return f"{x:g}"


def s1_rows(ckpt: Mapping, n_params: int) -> list[tuple[str, str, str]]:
    """(description, ours, paper) for the architecture and the stored training options."""
    m, t = ckpt["model_config"], ckpt["train_config"]
    ch = [int(c) for c in m["conv_channels"]]
    head_in = ch[-1] + int(m["sit_width"]) + int(m["dyn_width"]) + int(m["goal_width"])
    w = t.get("weights", {})
    return [
        ("Channel dimensions of the three-layer Conv1d context encoder", "→".join(map(str, [2] + ch)), PAPER_S1["conv"]),
        ("Kernel size of the Conv1d context encoder", str(m["kernel"]), PAPER_S1["kernel"]),
        ("Pooling operation applied to the encoded context", "adaptive average pooling (mean over time)",
         PAPER_S1["pool"]),
        ("Widths of the situation and dynamics encoders", f"{m['sit_width']} / {m['dyn_width']}", PAPER_S1["sit_dyn"]),
        ("Width of the goal encoder", str(m["goal_width"]), PAPER_S1["goal"]),
        ("Dimensions of the MLP prediction head", f"{head_in}→{m['hidden']}→{m['hidden']}→2", PAPER_S1["head"]),
        ("Hidden-layer width of the policy", str(m["hidden"]), PAPER_S1["hidden"]),
        ("Channels of the final convolutional layer", str(ch[-1]), PAPER_S1["conv_last"]),
        ("Dropout probability", _g(float(m["dropout"])), PAPER_S1["dropout"]),
        ("Context window (past positions)", f"{m['context_len']} steps", "—"),
        ("Situation grid", f"{m['grid_n']}×{m['grid_n']}", "25×25"),
        ("Dynamics feature width", str(m["dyn_dim"]), "—"),
        ("Steps each action is held (query period)", str(m["hold"]), "—"),
        ("Trainable parameters", f"{n_params:,}", "—"),
        ("Differentiable rollout: horizon / every n-th batch", f"{t['rollout_horizon']} / {t['rollout_every']}",
         "8 / 8"),
        ("Loss weights u, x, dir, spd, prog, roll, smo, obs",
         ", ".join(_g(float(w.get(k, 0.0))) for k in ("u", "x", "dir", "spd", "prog", "roll", "smo", "obs")), "—"),
        ("Progress fraction / obstacle margin (m) of the loss", f"{_g(t['progress_fraction'])} / {_g(t['obs_margin'])}",
         "—"),
        ("Validation rollouts (max) / rows per epoch (max)",
         f"{t['max_val_rollouts']} / {t['max_rows_per_epoch'] if t['max_rows_per_epoch'] is not None else 'all'}", "—"),
    ]


def settings_rows(cfg: Mapping, base: Mapping, dagger: Mapping | None, continual: Mapping | None,
                  grid_n: int, grid_buffer: int) -> list[tuple[str, str, str]]:
    """(description, ours, paper) for the paper's settings table plus our additions.

    ``base`` / ``dagger`` / ``continual``: the train_config stored in the base,
    last DAgger-round and first continual-block checkpoints (None: not run)."""
    sp, cl, dg = cfg["splits"], cfg["continual"], (cfg["s1"].get("dagger") or {})
    lr = f"base {_g(base['lr'])}"
    lr += f", DAgger {_g(dagger['lr'])}" if dagger else ""
    lr += f", continual {_g(continual['lr'])}" if continual else ""
    n_eval, blocks = int(sp["eval"]["count"]), int(cl["blocks"])
    s1p = cfg["s1"].get("planner") or {}
    rounds = int(dg.get("rounds", 0))
    # S1 / MC run-time rows give the defaults; a registry entry may override them (Table 1,
    # configurations.json hold each configuration's resolved settings)
    return [
        ("Optimizer of the S1 policy", "AdamW", PAPER_SETTINGS["optimizer"]),
        ("Learning rate and weight decay", f"{lr} / {_g(base['weight_decay'])}", PAPER_SETTINGS["lr_wd"]),
        ("Batch size and validation fraction", f"{base['batch_size']} / {_g(base['val_fraction'])}",
         PAPER_SETTINGS["batch_val"]),
        ("Gradient-norm clip", _g(float(base["grad_clip"])), PAPER_SETTINGS["clip"]),
        ("Supervised objective and its transition parameter", f"Huber, δ = {_g(float(base['huber_delta']))}",
         PAPER_SETTINGS["huber"]),
        ("Continual-learning epochs per block", str(continual["epochs"]) if continual else str(cl.get("epochs", "—")),
         PAPER_SETTINGS["cl_epochs"]),
        ("Baseline training epochs", str(base["epochs"]), PAPER_SETTINGS["base_epochs"]),
        ("Seeds of the train / eval / probe instance sets",
         f"{sp['train']['seed']} / {sp['eval']['seed']} / {sp['probe']['seed']}", PAPER_SETTINGS["seeds"]),
        ("Continual-learning block size and ordering seed",
         f"{n_eval / blocks:g} ({n_eval} eval / {blocks} blocks) / {cl['seed']}", PAPER_SETTINGS["block"]),
        ("Evaluation and DAgger workers",
         f"Snakemake jobs: {_count(cfg['evaluate']['shards'], 'shard')} per (family, configuration), "
         f"{cfg['s2']['bootstrap_shards']} per bootstrap (family, teacher); one thread each", PAPER_SETTINGS["workers"]),
        ("Integration step and rollout horizon", f"{_g(cfg['robot']['dt'])} s / {cfg['robot']['horizon']} steps",
         PAPER_SETTINGS["dt_horizon"]),
        ("Situation-grid resolution and corridor buffer", f"{grid_n}×{grid_n} / {grid_buffer} cells",
         PAPER_SETTINGS["grid"]),
        ("Differentiable rollout horizon and frequency",
         f"{base['rollout_horizon']} steps / every {base['rollout_every']} batches", PAPER_SETTINGS["rollout"]),
        ("Safety filter: at run time (s1.planner default) / in the differentiable rollout",
         f"one-step filter ({'with' if s1p.get('escape', True) else 'without'} our escape tier) / none (policy)",
         PAPER_SETTINGS["filter"]),
        ("Replay fraction of bootstrap demonstrations", f"DAgger {_g(dg.get('replay', 0.6))}, continual "
         f"{_g(cl.get('replay', 0.6))}", PAPER_SETTINGS["replay"]),
        ("DAgger states relabelled per rejected rollout",
         f"DAgger {dg.get('states', 4)}, continual {cl.get('states', 4)}", PAPER_SETTINGS["dagger_states"]),
        ("Relative weights of bootstrap and DAgger rows", "by share: bootstrap rows draw the replay fraction",
         PAPER_SETTINGS["weights"]),
        ("Planning timeout per scenario", f"{_g(cfg['s2']['timeout_s'])} s", PAPER_SETTINGS["timeout"]),
        ("(ours) Instances per family: train / eval / probe",
         f"{sp['train']['count']} / {sp['eval']['count']} / {sp['probe']['count']}", "100 / 500 / 500"),
        ("(ours) DAgger rounds on the train split before evaluation",
         f"{rounds}" + (f" ({dg.get('epochs')} epochs each)" if rounds else ""), "0"),
        ("(ours) S1 terminal capture radius (s1.planner default)", f"{_g(float(s1p.get('capture_radius', 0.0)))} m", "0 (none)"),
        ("(ours) MC acceptance threshold and hand-over (dual defaults)", f"{_g(cfg['dual'].get('threshold', 1.0))} / "
         f"{cfg['dual'].get('handover', 'restart')}", "— / restart"),
        ("(ours) MPC solver", str((cfg["s2"].get("mpc") or {}).get("solver", "fatrop")), "—"),
    ]


def _write_rows(rows: list[tuple[str, str, str]], stem: str, title: str, caption: str, out_dir: Path) -> list[Path]:
    header = ["Description", "Ours (this run)", "Paper"]
    md = f"# {title}\n\n" + md_table(header, [list(r) for r in rows]) + f"\n\n{caption}\n"
    tex = tex_table(f"{title}. {caption}", header, [(None, [[tex_escape(c) for c in r] for r in rows])])
    df = pd.DataFrame(rows, columns=["description", "ours", "paper"])
    return write_md_csv_tex(Path(out_dir), stem, md, df, tex)


def build_hyper(cfg: Mapping, base_ckpt: str | Path, out_dir: str | Path, dagger_ckpt: str | Path | None = None,
                continual_ckpt: str | Path | None = None) -> list[Path]:
    """Both tables from the merged config and the checkpoints (base required)."""
    from ..learning.features import BUFFER_CELLS
    from ..learning.train import load_checkpoint, model_from_checkpoint

    base = load_checkpoint(base_ckpt)
    n_params = sum(p.numel() for p in model_from_checkpoint(base).parameters())
    tc = lambda p: load_checkpoint(p)["train_config"] if p else None  # noqa: E731
    src = (f"Ours: the architecture and training options stored in {Path(base_ckpt).as_posix()}"
           + (f", {Path(dagger_ckpt).as_posix()}" if dagger_ckpt else "")
           + (f", {Path(continual_ckpt).as_posix()}" if continual_ckpt else "")
           + " and the merged config of this run. Paper: typed from its appendix tables.")
    out = Path(out_dir)
    return (_write_rows(s1_rows(base, n_params), "hyper_s1", "S1 model parameters", src, out)
            + _write_rows(settings_rows(cfg, base["train_config"], tc(dagger_ckpt), tc(continual_ckpt),
                                        int(base["model_config"]["grid_n"]), BUFFER_CELLS),
                          "hyper_settings", "Training, benchmark and reproducibility settings", src, out))
