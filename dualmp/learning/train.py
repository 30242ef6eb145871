"""Behaviour cloning of the S1 policy with the differentiable-rollout loss.

Paper §Training Protocol and Appendix: AdamW, weight decay 1e-5, batch 64,
10 % validation split by instance, gradient clipping 5.0, Huber δ = 1, 35
epochs base (12 per continual-learning block), an 8-step differentiable
rollout every 8 supervised batches, best-validation checkpoint (the AdamW of
``optimizer``: torch's, bit-identical, without importing torch._dynamo).  Ours:
``patience`` ends training once the validation loss has not improved for that
many epochs (``epochs.stop_epoch``; ``epochs`` stays the maximum), and rows
with a ``sample_group`` are drawn by exact per-group quotas
(``epochs.draw_groups``; the constant-size fine-tuning epochs).

Learning rate: the appendix lists 1e-4 for all S1 training.  We use 1e-3 for
the base model (``DEFAULT_TRAIN_CONFIG``): 35 epochs over ~4k rows (LS) are
only ~2k AdamW steps, too few at 1e-4 to fit the demonstrations (docs/s1.md
has the comparison); continual-learning blocks pass ``lr=1e-4`` (the paper's Appendix),
where the small rate keeps the fine-tuned policy close to its warm start.

Targets: the network predicts the change of the control relative to the
control applied ``hold`` steps earlier (u*_t − u*_{t−hold}, zero before the
start).  At run time the action is held for ``hold`` steps, so the previous
control at a query is exactly the one chosen ``hold`` steps before: the target
matches what the planner adds the prediction to.

Training is deterministic for a fixed seed on one thread
(``dualmp.torch_setup.set_threads(1)``, the CLI's default ``--threads``; the
caller sets the thread count, Snakemake jobs from their ``threads:``).
"""
from __future__ import annotations

import copy
import csv
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from ..io import atomic_path
from ..scenario import Scenario
from .checkpoint import FORMAT, FORMAT_VERSION, check_format, corrupt, missing
from .demos import DEMO_COLUMNS
from .epochs import draw_groups, group_quotas, improving_epochs, stop_epoch
from .features import CONTEXT_LEN, compute_features, history_windows, situation_grid, static_dynamics, to_local
from .losses import (DEFAULT_WEIGHTS, ROLLOUT_TERMS, SUPERVISED_TERMS, TERMS, apply_policy, policy_rollout,
                     rollout_terms, supervised_terms, weighted_sum)
from .model import ModelConfig, S1Policy
from .ood import fit_profile
from .optimizer import AdamW
from .subgoal import trajectory_subgoals
from ..dynamics import step_torch
from ..progress import Progress


DEFAULT_TRAIN_CONFIG: dict = {
    "epochs": 35,
    "lr": 1e-3,
    "weight_decay": 1e-5,
    "batch_size": 64,
    "val_fraction": 0.10,
    "grad_clip": 5.0,
    "huber_delta": 1.0,
    "rollout_horizon": 8,
    "rollout_every": 8,
    "progress_fraction": 0.9,
    "obs_margin": 0.2,
    "max_val_rollouts": 512,
    "max_rows_per_epoch": None,  # None: every training row once per epoch; N: a random N-row subset
    "patience": None,  # None / 0: every epoch; k: stop after k epochs without a validation improvement
    "min_delta": 0.0,  # the validation improvement that resets the patience count (0: any decrease)
    "seed": 7,
    "weights": dict(DEFAULT_WEIGHTS),
    "model": {},
}


def merged_config(cfg: dict | None) -> dict:
    out = copy.deepcopy(DEFAULT_TRAIN_CONFIG)
    for k, v in (cfg or {}).items():
        if k == "weights":
            out["weights"].update(v)
        elif k == "model":
            out["model"].update(v)
        elif k in out:
            out[k] = v
        else:
            raise KeyError(f"unknown S1 training option {k!r}; known: {sorted(out)}")
    return out


# ---------------------------------------------------------------- data
@dataclass
class DemoTensors:
    """Every demonstration row as tensors, features precomputed once."""

    hist: torch.Tensor  # (N, L, 2) world-frame position windows
    x: torch.Tensor  # (N, 2)
    x_next: torch.Tensor  # (N, 2)
    u: torch.Tensor  # (N, 2)
    u_prev: torch.Tensor  # (N, 2) control `hold` steps earlier (0 before the start)
    goal: torch.Tensor  # (N, 2) the goal input: the goal, or the route sub-goal (ModelConfig.subgoal)
    coef: torch.Tensor  # (N, 6)
    static: torch.Tensor  # (N, 9)
    dt: torch.Tensor  # (N, 1)
    u_max: torch.Tensor  # (N, 1)
    radius: torch.Tensor  # (N, 1)
    scen: torch.Tensor  # (N,) index into sit / rects
    traj: np.ndarray  # (N,) trajectory index
    step: np.ndarray  # (N,)
    weight: np.ndarray  # (N,) sampling weight
    instance: np.ndarray  # (N,) instance_id
    group: np.ndarray | None  # (N,) sampling group (epochs.draw_groups), None: one weighted draw
    sit: torch.Tensor  # (S, G*G)
    rects: torch.Tensor  # (S, Mmax, 4)
    rect_valid: torch.Tensor  # (S, Mmax)
    ctx: torch.Tensor | None = None
    dyn: torch.Tensor | None = None
    goal_local: torch.Tensor | None = None
    heading: torch.Tensor | None = None


def _trajectory_keys(df: pd.DataFrame) -> pd.Series:
    key = df["instance_id"].astype(str) + "|" + df["teacher"].astype(str)
    if "traj_id" in df.columns:
        key = key + "|" + df["traj_id"].astype(str)
    return key


def prepare_demos(demos_df: pd.DataFrame, scenarios: dict[str, Scenario], hold: int,
                  context_len: int = CONTEXT_LEN, subgoal: float = 0.0) -> DemoTensors:
    """Validate the rows (contiguous steps, x_next = next x) and build tensors.  With
    ``subgoal`` > 0 each row's goal is the route-conditioned sub-goal (``subgoal.py``)."""
    missing = [c for c in DEMO_COLUMNS if c not in demos_df.columns]
    if missing:
        raise ValueError(f"demonstrations lack the columns: {', '.join(missing)}")
    if len(demos_df) == 0:
        raise ValueError("no demonstration rows to train on")
    df = demos_df.assign(_key=_trajectory_keys(demos_df)).sort_values(["_key", "step"], kind="stable")
    unknown = sorted(set(df["instance_id"].astype(str)) - set(scenarios))
    if unknown:
        raise ValueError(f"demonstrations reference {len(unknown)} unknown instances, e.g. {unknown[:3]}")
    scen_ids = sorted(set(df["instance_id"].astype(str)))
    scen_index = {k: i for i, k in enumerate(scen_ids)}
    parts: dict[str, list] = {k: [] for k in ("hist", "x", "xn", "u", "up", "scen", "traj", "step", "w", "goal")}
    for ti, (key, g) in enumerate(df.groupby("_key", sort=True)):
        steps = g["step"].to_numpy()
        if not np.array_equal(steps, np.arange(len(g))):
            raise ValueError(f"trajectory {key}: steps are not 0..{len(g) - 1}")
        xs = g[["x", "y"]].to_numpy(float)
        xn = g[["x_next", "y_next"]].to_numpy(float)
        if len(g) > 1 and not np.allclose(xs[1:], xn[:-1], atol=1e-9):
            raise ValueError(f"trajectory {key}: x_next does not match the next row's x")
        states = np.vstack([xs, xn[-1:]])
        us = g[["ux", "uy"]].to_numpy(float)
        up = np.zeros_like(us)
        up[hold:] = us[:-hold] if len(us) > hold else up[hold:]
        parts["hist"].append(history_windows(states, steps, context_len))
        parts["x"].append(xs)
        parts["xn"].append(xn)
        parts["u"].append(us)
        parts["up"].append(up)
        parts["scen"].append(np.full(len(g), scen_index[str(g["instance_id"].iloc[0])]))
        parts["traj"].append(np.full(len(g), ti))
        parts["step"].append(steps)
        parts["w"].append(g["sample_weight"].to_numpy(float) if "sample_weight" in g else np.ones(len(g)))
        sc = scenarios[str(g["instance_id"].iloc[0])]
        parts["goal"].append(trajectory_subgoals(sc, xs, subgoal) if subgoal > 0 else np.repeat(sc.goal[None], len(g), 0))
        if "sample_group" in g:
            parts.setdefault("group", []).append(g["sample_group"].astype(str).to_numpy(object))
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    scs = [scenarios[k] for k in scen_ids]
    si = cat["scen"]
    per = lambda f: np.array([f(s) for s in scs])  # noqa: E731
    coef = per(lambda s: s.coef)
    static = np.stack([static_dynamics(s) for s in scs])
    dt, um, rad = per(lambda s: s.dt), per(lambda s: s.u_max), per(lambda s: s.body_radius)
    mmax = max(1, max(len(s.obstacles) for s in scs))
    rects = np.zeros((len(scs), mmax, 4))
    valid = np.zeros((len(scs), mmax), dtype=bool)
    for i, s in enumerate(scs):
        rects[i, :len(s.obstacles)] = s.obstacles
        valid[i, :len(s.obstacles)] = True
    f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    inst = np.array(scen_ids, dtype=object)[si]
    return DemoTensors(
        hist=f32(cat["hist"]), x=f32(cat["x"]), x_next=f32(cat["xn"]), u=f32(cat["u"]), u_prev=f32(cat["up"]),
        goal=f32(cat["goal"]), coef=f32(coef[si]), static=f32(static[si]),
        dt=f32(dt[si])[:, None], u_max=f32(um[si])[:, None], radius=f32(rad[si])[:, None],
        scen=torch.as_tensor(si, dtype=torch.long), traj=cat["traj"], step=cat["step"], weight=cat["w"],
        instance=inst, group=cat.get("group"), sit=f32(np.stack([situation_grid(s) for s in scs])), rects=f32(rects),
        rect_valid=torch.as_tensor(valid),
    )


def _precompute_features(d: DemoTensors, chunk: int = 16384) -> None:
    outs = []
    with torch.no_grad():
        for i in range(0, len(d.x), chunk):
            sl = slice(i, i + chunk)
            outs.append(compute_features(d.hist[sl], d.goal[sl], d.coef[sl], d.static[sl]))
    d.ctx = torch.cat([o.ctx for o in outs])
    d.dyn = torch.cat([o.dyn for o in outs])
    d.goal_local = torch.cat([o.goal for o in outs])
    d.heading = torch.cat([o.heading for o in outs])


def _targets_local(d: DemoTensors) -> torch.Tensor:
    return to_local(d.u - d.u_prev, d.heading)


def _robust_std(x: torch.Tensor) -> torch.Tensor:
    s = x.std(dim=0, unbiased=False)
    return torch.where(s < 1e-4, torch.ones_like(s), s)


def normalisation_stats(d: DemoTensors, rows: np.ndarray) -> dict[str, torch.Tensor]:
    r = torch.as_tensor(rows, dtype=torch.long)
    du = _targets_local(d)[r]
    out = {}
    for name, t in (("ctx", d.ctx[r]), ("dyn", d.dyn[r]), ("goal", d.goal_local[r]), ("du", du)):
        out[f"{name}_mean"] = t.mean(dim=0)
        out[f"{name}_std"] = _robust_std(t)
    return out


def split_by_instance(instances: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (train, val); whole instances go to validation (at least one when
    there are two or more instances and val_fraction > 0)."""
    ids = np.array(sorted(set(instances.tolist())), dtype=object)
    rng = np.random.default_rng(seed)
    rng.shuffle(ids)
    n_val = 0 if len(ids) < 2 or val_fraction <= 0 else max(1, int(round(val_fraction * len(ids))))
    val_ids = set(ids[:n_val].tolist())
    is_val = np.array([i in val_ids for i in instances])
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def rollout_starts(d: DemoTensors, rows: np.ndarray, horizon: int) -> np.ndarray:
    """Rows r of `rows` whose trajectory continues for `horizon` more rows."""
    rows = np.asarray(rows)
    n = len(d.traj)
    ok = rows + horizon - 1 < n
    r_end = np.minimum(rows + horizon - 1, n - 1)
    ok &= (d.traj[r_end] == d.traj[rows]) & (d.step[r_end] == d.step[rows] + horizon - 1)
    return rows[ok]


# ---------------------------------------------------------------- one batch
def _supervised(model: S1Policy, d: DemoTensors, idx: torch.Tensor, target: torch.Tensor, cfg: dict) -> dict:
    s = d.scen[idx]
    out = model(d.ctx[idx], d.sit[s], d.dyn[idx], d.goal_local[idx])
    u_pred = apply_policy(model, out, d.heading[idx], d.u_prev[idx])
    x = d.x[idx]
    x_pred = step_torch(x, u_pred, d.coef[idx], d.dt[idx], d.u_max[idx])
    tgt = (target[idx] - model.du_mean) / model.du_std
    return supervised_terms(out, tgt, x, x_pred, d.x_next[idx], d.goal[idx], d.dt[idx] * d.u_max[idx],
                            cfg["huber_delta"], cfg["progress_fraction"])


def _rollout(model: S1Policy, d: DemoTensors, idx: torch.Tensor, cfg: dict) -> dict:
    H, hold = int(cfg["rollout_horizon"]), model.cfg.hold
    s = d.scen[idx]
    xs, us = policy_rollout(model, d.hist[idx], d.u_prev[idx], d.goal[idx], d.coef[idx], d.static[idx],
                            d.sit[s], d.dt[idx], d.u_max[idx], H, hold)
    exp = d.x_next[idx[:, None] + torch.arange(H)[None, :]]  # rows r..r+H-1 hold x_{t+1..t+H}
    return rollout_terms(xs, us, exp, d.u_prev[idx], d.rects[s], d.rect_valid[s], d.radius[idx],
                         d.dt[idx] * d.u_max[idx], d.u_max[idx], cfg["obs_margin"])


def _evaluate(model: S1Policy, d: DemoTensors, rows: np.ndarray, starts: np.ndarray, target: torch.Tensor,
              cfg: dict) -> dict[str, float]:
    """Mean of every term on held-out rows (model in eval mode, no gradients)."""
    model.eval()
    sums = {k: 0.0 for k in TERMS}
    with torch.no_grad():
        n = 0
        for i in range(0, len(rows), 4096):
            idx = torch.as_tensor(rows[i:i + 4096], dtype=torch.long)
            t = _supervised(model, d, idx, target, cfg)
            for k in SUPERVISED_TERMS:
                sums[k] += float(t[k]) * len(idx)
            n += len(idx)
        for k in SUPERVISED_TERMS:
            sums[k] /= max(n, 1)
        if len(starts):
            t = _rollout(model, d, torch.as_tensor(starts, dtype=torch.long), cfg)
            for k in ROLLOUT_TERMS:
                sums[k] = float(t[k])
    model.train()
    sums["loss"] = sum(float(cfg["weights"].get(k, 0.0)) * v for k, v in sums.items() if k in TERMS)
    return sums


def evaluate_model(model: S1Policy | dict | str | Path, demos_df: pd.DataFrame, scenarios: dict[str, Scenario],
                   cfg: dict | None = None) -> dict[str, float]:
    """Every loss term (and the weighted total ``loss``) of a model on a demonstration
    set, in eval mode; rollout terms on up to ``max_val_rollouts`` starts."""
    cfg = merged_config(cfg)
    if not isinstance(model, S1Policy):
        model = model_from_checkpoint(model)
    was_training = model.training
    d = prepare_demos(demos_df, scenarios, model.cfg.hold, model.cfg.context_len, model.cfg.subgoal)
    _precompute_features(d)
    rows = np.arange(len(d.x))
    starts = rollout_starts(d, rows, int(cfg["rollout_horizon"]))
    if len(starts) > int(cfg["max_val_rollouts"]):
        pick = np.random.default_rng(int(cfg["seed"])).choice(len(starts), int(cfg["max_val_rollouts"]), replace=False)
        starts = np.sort(starts[pick])
    out = _evaluate(model, d, rows, starts, _targets_local(d), cfg)
    model.train(was_training)
    return out


# ---------------------------------------------------------------- training
def train_model(
    demos_df: pd.DataFrame,
    scenarios: dict[str, Scenario],
    cfg: dict | None = None,
    log_csv: str | Path | None = None,
    init: dict | str | Path | None = None,
) -> dict:
    """Train (or, with ``init``, fine-tune) the S1 policy; returns a checkpoint dict
    holding the best-validation weights (the last epoch's without validation rows,
    where ``patience`` has nothing to stop on).  ``info`` says at which epoch
    training ended and why (``stop_epoch``, ``stop_reason``), as does the log's
    last row (``stop``).

    With ``init`` the model config and normalisation statistics come from the
    warm start, so a fine-tuned policy lives in the same normalised space.
    """
    cfg = merged_config(cfg)
    seed = int(cfg["seed"])
    torch.manual_seed(seed)
    t_start = time.perf_counter()

    init_ckpt = load_checkpoint(init) if isinstance(init, (str, Path)) else init
    if init_ckpt is not None:
        model = model_from_checkpoint(init_ckpt)
        model.train()
    else:
        model = S1Policy(ModelConfig.from_dict(cfg["model"]))
    mcfg = model.cfg

    d = prepare_demos(demos_df, scenarios, mcfg.hold, mcfg.context_len, mcfg.subgoal)
    _precompute_features(d)
    tr_rows, va_rows = split_by_instance(d.instance, float(cfg["val_fraction"]), seed)
    if len(tr_rows) == 0:
        raise ValueError("no training rows after the validation split")
    if init_ckpt is None:
        model.set_normalisation(normalisation_stats(d, tr_rows))
    target = _targets_local(d)
    H = int(cfg["rollout_horizon"])
    tr_starts = rollout_starts(d, tr_rows, H)
    va_starts = rollout_starts(d, va_rows, H)
    if len(va_starts) > int(cfg["max_val_rollouts"]):
        pick = np.random.default_rng(seed).choice(len(va_starts), int(cfg["max_val_rollouts"]), replace=False)
        va_starts = np.sort(va_starts[pick])

    opt = AdamW(model.parameters(), lr=float(cfg["lr"]), weight_decay=float(cfg["weight_decay"]))
    gen = torch.Generator().manual_seed(seed)
    w = torch.as_tensor(d.weight[tr_rows], dtype=torch.double)
    weighted = not bool(np.all(d.weight[tr_rows] == d.weight[tr_rows][0]))
    B, every = int(cfg["batch_size"]), int(cfg["rollout_every"])
    tr_rows_t = torch.as_tensor(tr_rows, dtype=torch.long)
    tr_starts_t = torch.as_tensor(tr_starts, dtype=torch.long)
    weights = cfg["weights"]
    use_roll = len(tr_starts) > 0 and every > 0 and any(weights.get(k, 0.0) for k in ROLLOUT_TERMS)

    best = {"loss": math.inf, "epoch": -1, "state": None}
    log_rows: list[dict] = []
    n_batches = 0
    cap = cfg["max_rows_per_epoch"]
    n_epoch = len(tr_rows) if cap is None else max(1, min(len(tr_rows), int(cap)))
    groups = _epoch_groups(d, tr_rows, n_epoch)
    patience = int(cfg["patience"] or 0) if len(va_rows) else 0  # no validation rows: nothing to stop on
    val_curve: list[float] = []
    stop = f"max epochs ({int(cfg['epochs'])})"
    progress = Progress(int(cfg["epochs"]), "train epoch")
    for epoch in range(1, int(cfg["epochs"]) + 1):
        t_ep = time.perf_counter()
        if groups is not None:
            order = draw_groups(groups[0], groups[1], gen)
        elif weighted:
            order = tr_rows_t[torch.multinomial(w, n_epoch, replacement=True, generator=gen)]
        else:
            order = tr_rows_t[torch.randperm(len(tr_rows), generator=gen)[:n_epoch]]
        sums = {k: 0.0 for k in TERMS}
        counts = {k: 0 for k in TERMS}
        for i in range(0, len(order), B):
            idx = order[i:i + B]
            n_batches += 1
            terms = _supervised(model, d, idx, target, cfg)
            if use_roll and n_batches % every == 0:  # counted across epochs
                ridx = tr_starts_t[torch.randint(len(tr_starts_t), (min(B, len(tr_starts_t)),), generator=gen)]
                terms.update(_rollout(model, d, ridx, cfg))
            loss = weighted_sum(terms, weights)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), float(cfg["grad_clip"]))
            opt.step()
            for k, v in terms.items():
                sums[k] += float(v.detach())
                counts[k] += 1
        row = {"epoch": epoch}
        row.update({k: (sums[k] / counts[k] if counts[k] else math.nan) for k in TERMS})
        row["loss"] = sum(float(weights.get(k, 0.0)) * row[k] for k in TERMS if counts[k])
        if len(va_rows):
            val = _evaluate(model, d, va_rows, va_starts, target, cfg)
            row["val_loss"] = val["loss"]
            row.update({f"val_{k}": val[k] for k in TERMS})
            score = val["loss"]
        else:
            row["val_loss"] = math.nan
            score = -epoch  # no validation: keep the last epoch
        row["lr"] = float(cfg["lr"])
        row["seconds"] = time.perf_counter() - t_ep
        log_rows.append(row)
        if score < best["loss"]:
            best = {"loss": score, "epoch": epoch, "state": copy.deepcopy(model.state_dict())}
        val_curve.append(row["val_loss"])
        stopped = stop_epoch(val_curve, patience, float(cfg["min_delta"])) == epoch
        if stopped:
            last = max(improving_epochs(val_curve, float(cfg["min_delta"])), default=0)
            stop = (f"patience ({patience} epochs without a val_loss decrease of at least "
                    f"{float(cfg['min_delta']):g} since epoch {last})")
        if stopped or epoch == int(cfg["epochs"]):
            row["stop"] = stop
        if log_csv is not None:  # as epochs finish, so a running job's curve can be watched
            write_log(log_rows, log_csv)
        progress.step(f"loss {row['loss']:.4g}, val_loss {row['val_loss']:.4g}")
        if stopped:
            break
    model.load_state_dict(best["state"])
    seconds = time.perf_counter() - t_start
    info = {
        "best_epoch": int(best["epoch"]),
        "best_val_loss": float(best["loss"]) if len(va_rows) else math.nan,
        "train_rows": int(len(tr_rows)), "val_rows": int(len(va_rows)),
        "train_instances": int(len(set(d.instance[tr_rows].tolist()))),
        "val_instances": int(len(set(d.instance[va_rows].tolist()))),
        "train_seconds": float(seconds),
        "stop_epoch": int(len(log_rows)), "stop_reason": stop,
        "epoch_rows": int(n_epoch),
        "epoch_rows_by_group": dict(groups[1]) if groups is not None else None,
        "warm_start": init_ckpt is not None,
        # training rows per family: a generalist pools several (tests/test_generalisation.py)
        "train_rows_by_family": {str(k): int(v) for k, v in pd.Series(
            [scenarios[i].family for i in d.instance[tr_rows].tolist()]).value_counts().sort_index().items()},
    }
    # the instances S1 was trained on, summarised for the MC's out-of-distribution guard
    trained_on = [scenarios[i] for i in sorted(set(demos_df["instance_id"].astype(str)))]
    return make_checkpoint(model, cfg, info, ood=fit_profile(trained_on))


def _epoch_groups(d: DemoTensors, tr_rows: np.ndarray, n_epoch: int) -> tuple[dict, dict] | None:
    """(training rows of each group, rows an epoch draws from each) for demonstrations
    with a ``sample_group``; None without one (one weighted or uniform draw).

    A group's share is the ``sample_weight`` summed over all its rows, so that the
    validation hold-out does not move the shares; a group left with no training
    rows gives its share to the others in proportion.  Within a group the rows
    are drawn alike, so their weights must be equal."""
    if d.group is None:
        return None
    names = sorted(set(d.group.tolist()))
    shares, members = {}, {}
    for g in names:
        in_g = d.group == g
        if not np.allclose(d.weight[in_g], d.weight[in_g][0]):
            raise ValueError(f"sample group {g!r}: the rows of a group must have equal sample_weight")
        rows = tr_rows[in_g[tr_rows]]
        if len(rows):
            shares[g], members[g] = float(d.weight[in_g].sum()), torch.as_tensor(rows, dtype=torch.long)
    return members, group_quotas(shares, n_epoch)


def write_log(rows: list[dict], path: str | Path) -> None:
    """The per-epoch CSV, written atomically (a killed job leaves no half log);
    ``stop`` is empty but on the last epoch, where it says why training ended."""
    cols = ["epoch", "loss", *TERMS, "val_loss", *[f"val_{k}" for k in TERMS], "lr", "seconds", "stop"]
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        wr.writeheader()
        for r in rows:
            wr.writerow({c: r.get(c, "" if c == "stop" else math.nan) for c in cols})


# ---------------------------------------------------------------- checkpoints
def _plain(obj):
    """Config values as plain Python types (torch.load(weights_only=True) safe)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def make_checkpoint(model: S1Policy, train_cfg: dict, info: dict, ood: dict | None = None) -> dict:
    """``ood``: the training instances' profile (``learning.ood``; absent in older checkpoints)."""
    ckpt = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "model_config": model.cfg.to_dict(),
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "norm": model.normalisation(),
        "train_config": _plain(train_cfg),
        "info": _plain(info),
    }
    if ood is not None:
        ckpt["ood"] = _plain(ood)
    return ckpt


def save_checkpoint(ckpt: dict, path: str | Path) -> None:
    """Write atomically: a job killed while saving leaves no truncated .pt behind."""
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)


def load_checkpoint(path: str | Path) -> dict:
    """Load with ``weights_only=True`` (tensors as torch tensors, for training) and check the
    format; CheckpointError names the file.  Run-time S1 reads with ``checkpoint.read_checkpoint``."""
    path = Path(path)
    missing(path)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, foreign pickle, ...: torch raises many kinds
        raise corrupt(path, exc) from None
    return check_format(ckpt, path)


def model_from_checkpoint(ckpt: dict | str | Path) -> S1Policy:
    """An S1Policy in eval mode with the checkpoint's weights and statistics."""
    if isinstance(ckpt, (str, Path)):
        ckpt = load_checkpoint(ckpt)
    model = S1Policy(ModelConfig.from_dict(ckpt["model_config"]))
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    return model
