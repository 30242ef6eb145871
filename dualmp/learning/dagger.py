"""DAgger relabelling: System-2 corrections on the states System-1 itself visits.

Paper §Continual learning and docs/spec.md §DAgger: on an instance where S1's rollout is
rejected, ``states`` states evenly spaced along that rollout are each solved by
the arm's S2 teacher from that state; every successful S2 solution becomes a
demonstration trajectory (one row per state–control pair, ``traj_id``
``dagger{k}``).  Training then mixes the fixed bootstrap demonstrations with
the relabels (``replay`` = the bootstrap share of the rows an epoch draws),
so the policy learns corrective actions on its own state distribution without
drifting toward the failure-biased recovery set.  An epoch draws as many rows
as there are so far (``mixture``) or, with ``epoch_size`` (ours), a constant
number: the newest round's relabels and replay samples of the earlier rounds'
and of the bootstrap rows (``constant_mixture``), so that the epochs of later
continual-learning blocks do not grow with every block.

The states come from the strictly verified prefix of the rollout only: a
state inside an obstacle is no place to start a demonstration.

Used twice: on the train split before evaluation (``s1.dagger``, ours,
docs/deviations.md), and on the eval blocks of continual learning
(``continual``: the eval instances shuffled once, ``block_of``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, fields

import numpy as np
import pandas as pd

from ..metrics import evaluate_rollout
from ..rollout import residual_scenario, verified_prefix
from ..scenario import Scenario
from .demos import DEMO_COLUMNS, demo_rows

DAGGER_COLUMNS = DEMO_COLUMNS + ("traj_id",)
SUMMARY_COLUMNS = ("instance_id", "s1_success", "s1_status", "s1_steps", "relabelled", "labels_ok",
                   "label_rows", "s2_ms", "errors")


# the s1.train keys a fine-tuning section (s1.dagger, continual) sets for its own runs
FINE_TUNE_KEYS = ("epochs", "lr", "patience", "min_delta")


@dataclass(frozen=True)
class DaggerSettings:
    """``states`` relabelled per rejected rollout; ``include_start``: whether the
    start is one of them (on the train split the start's S2 solution is the
    bootstrap demonstration already); ``replay``: the bootstrap share of the
    training mixture; ``epoch_size``: None, every epoch draws as many rows as
    there are so far (``mixture``), or a multiple of the bootstrap rows that
    every epoch draws (``constant_mixture``), of which the relabels of earlier
    rounds or blocks get the share ``replay_old`` of the relabels' part."""

    states: int = 4
    include_start: bool = True
    replay: float = 0.6
    epoch_size: float | None = None
    replay_old: float = 0.5

    def __post_init__(self) -> None:
        if self.states < 1:
            raise ValueError(f"dagger states must be >= 1, got {self.states}")
        if not 0.0 < self.replay < 1.0:
            raise ValueError(f"dagger replay must be in (0, 1), got {self.replay}")
        if self.epoch_size is not None and not self.epoch_size > 0:
            raise ValueError(f"epoch_size must be > 0 or null, got {self.epoch_size}")
        if not 0.0 <= self.replay_old <= 1.0:
            raise ValueError(f"replay_old must be in [0, 1], got {self.replay_old}")

    @classmethod
    def from_config(cls, section: dict | None) -> "DaggerSettings":
        """From config ``s1.dagger`` (its training keys are the trainer's)."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in (section or {}).items() if k in known})


def relabel_steps(last_ok: int, states: int, include_start: bool) -> list[int]:
    """Distinct steps evenly spaced over the verified prefix 0..last_ok.

    With the start: ``states`` points from 0 to last_ok inclusive; without:
    the ``states`` interior-or-end points of ``states + 1`` equal pieces.
    Fewer come back when the prefix is shorter than the request."""
    last_ok = max(int(last_ok), 0)
    if include_start:
        grid = np.linspace(0.0, last_ok, states)
    else:
        grid = np.linspace(0.0, last_ok, states + 1)[1:]
    steps = sorted(set(int(v) for v in np.round(grid)))
    return [s for s in steps if include_start or s > 0]


def relabel(sc: Scenario, states: np.ndarray, teacher, settings: DaggerSettings, budget_s: float,
            teacher_name: str) -> tuple[list[pd.DataFrame], dict]:
    """S2 solutions from the relabel states of one rejected S1 rollout.

    Returns the demonstration frames of the successful solutions and a summary
    of the attempts (failures are counted, with their reasons, never raised)."""
    from ..rollout import solve_one

    xs = np.asarray(states, dtype=float).reshape(-1, 2)
    last_ok = verified_prefix(sc, xs)
    frames, ms, errors = [], 0.0, []
    steps = relabel_steps(last_ok, settings.states, settings.include_start)
    for k, t in enumerate(steps):
        sub = residual_scenario(sc, xs[t], int(sc.horizon) - t)
        ro = solve_one(teacher, sub, budget_s)
        ms += 1e3 * ro.wall_time_s
        ev = evaluate_rollout(sub, ro)
        if ev["success"]:
            d = demo_rows(sc.instance_id, sc.family, teacher_name, ro.states, ro.controls)
            d["traj_id"] = f"dagger{k}"
            frames.append(d)
        else:
            errors.append(f"step {t}: {ev['status']} {ev['error']}".strip())
    return frames, {"relabelled": len(steps), "labels_ok": len(frames),
                    "label_rows": int(sum(len(f) for f in frames)), "s2_ms": ms, "errors": "; ".join(errors)}


def collect(s1, teacher, scenarios: list[Scenario], settings: DaggerSettings, budget_s: float,
            teacher_name: str, log=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Roll S1 out on every scenario and relabel the rejected ones.

    Returns (DAgger rows with DAGGER_COLUMNS, one summary row per scenario)."""
    from ..progress import Progress
    from ..rollout import solve_one

    frames, summary = [], []
    progress = Progress(len(scenarios), f"dagger {teacher_name}")
    for sc in scenarios:
        t0 = time.perf_counter()
        ro = solve_one(s1, sc, budget_s)
        ok = bool(evaluate_rollout(sc, ro)["success"])
        row = {"instance_id": sc.instance_id, "s1_success": ok, "s1_status": ro.status,
               "s1_steps": int(len(ro.controls)), "relabelled": 0, "labels_ok": 0, "label_rows": 0,
               "s2_ms": 0.0, "errors": ""}
        if not ok:
            f, info = relabel(sc, ro.states, teacher, settings, budget_s, teacher_name)
            frames.extend(f)
            row.update(info)
        summary.append(row)
        if log:
            log(f"{sc.instance_id}: S1 {'accepted' if ok else ro.status}, "
                f"{row['labels_ok']}/{row['relabelled']} relabels ({time.perf_counter() - t0:.1f} s)")
        progress.step(sc.instance_id)
    rows = (pd.concat(frames, ignore_index=True) if frames
            else pd.DataFrame({c: pd.Series(dtype=float) for c in DAGGER_COLUMNS}))
    rows["step"] = rows["step"].astype("int64")
    return rows[list(DAGGER_COLUMNS)], pd.DataFrame(summary, columns=list(SUMMARY_COLUMNS))


def pooled_rounds(rounds: list[pd.DataFrame]) -> pd.DataFrame:
    """Every DAgger round's relabels (DAGGER_COLUMNS) in one frame, the round's index
    prefixed to each ``traj_id`` (``0:dagger3``) so that trajectories of different
    rounds on one instance stay apart; an empty frame when there are none."""
    parts = []
    for i, d in enumerate(rounds):
        d = d.copy()
        d["traj_id"] = f"{i}:" + d["traj_id"].astype(str)
        parts.append(d)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(DAGGER_COLUMNS))


def mixture(bootstrap: pd.DataFrame, dagger: pd.DataFrame, replay: float) -> pd.DataFrame:
    """Bootstrap and DAgger rows with ``sample_weight``s giving the bootstrap rows
    the share ``replay`` of every epoch's draw (all of it when there are no
    relabels).  Trajectory ids keep the two apart (``boot`` / ``dagger{k}``;
    a round prefix is ``pooled_rounds``')."""
    if not 0.0 < replay < 1.0:
        raise ValueError(f"replay must be in (0, 1), got {replay}")
    b = bootstrap.copy()
    if "traj_id" not in b:
        b["traj_id"] = "boot"
    if len(dagger) == 0:
        b["sample_weight"] = 1.0 / max(len(b), 1)
        return b
    d = dagger.copy()
    b["sample_weight"] = replay / len(b)
    d["sample_weight"] = (1.0 - replay) / len(d)
    return pd.concat([b, d], ignore_index=True)


def constant_mixture(bootstrap: pd.DataFrame, rounds: list[pd.DataFrame],
                     settings: DaggerSettings) -> tuple[pd.DataFrame, int]:
    """Bootstrap and relabel rows for epochs of constant size, and that size.

    Every epoch draws ``round(epoch_size x bootstrap rows)`` rows (the same for
    every round or block of a chain; ``train_model`` draws as many as there are
    training rows when they are fewer): ``replay`` of them bootstrap rows, the rest relabels, of
    which ``replay_old`` come from the earlier rounds (``rounds[:-1]``) and the
    others from the newest (``rounds[-1]``).  An empty source's share goes to the
    other relabels, or to the bootstrap when there are none.  Each row carries
    its ``sample_group`` (``bootstrap``, ``earlier``, ``newest``) and a
    ``sample_weight`` summing to the group's share, which ``train_model`` draws
    exactly (``epochs.draw_groups``)."""
    if settings.epoch_size is None:
        raise ValueError("constant_mixture needs an epoch_size")
    pooled = pooled_rounds(rounds)
    n_new = len(rounds[-1]) if rounds else 0
    parts = {"bootstrap": bootstrap.copy(), "earlier": pooled.iloc[:len(pooled) - n_new].copy(),
             "newest": pooled.iloc[len(pooled) - n_new:].copy()}
    if "traj_id" not in parts["bootstrap"]:
        parts["bootstrap"]["traj_id"] = "boot"
    relabel = 1.0 - settings.replay
    shares = {"bootstrap": settings.replay, "earlier": relabel * settings.replay_old,
              "newest": relabel * (1.0 - settings.replay_old)}
    if len(parts["earlier"]) == 0:
        shares["newest"], shares["earlier"] = relabel, 0.0
    if len(parts["newest"]) == 0:
        shares["earlier"], shares["newest"] = (relabel if len(parts["earlier"]) else 0.0), 0.0
    if len(pooled) == 0:
        shares["bootstrap"] = 1.0
    frames = []
    for g, f in parts.items():
        if len(f):
            frames.append(f.assign(sample_group=g, sample_weight=shares[g] / len(f)))
    rows = max(1, int(round(settings.epoch_size * len(bootstrap))))
    return pd.concat(frames, ignore_index=True), rows


def fine_tune_inputs(bootstrap: pd.DataFrame, rounds: list[pd.DataFrame], section: dict,
                     train_cfg: dict) -> tuple[pd.DataFrame, dict]:
    """The demonstrations and training options of a fine-tune (a DAgger round on
    the train split, a continual-learning block): the section's ``FINE_TUNE_KEYS``
    over ``train_cfg`` (s1.train), and the bootstrap rows mixed with every round's
    relabels so far, as ``mixture`` or, with an ``epoch_size``, ``constant_mixture``
    (which sets ``max_rows_per_epoch``).  ValueError: a bad setting."""
    settings = DaggerSettings.from_config(section)
    cfg = dict(train_cfg)
    cfg.update({k: section[k] for k in FINE_TUNE_KEYS if k in section})
    if settings.epoch_size is None:
        return mixture(bootstrap, pooled_rounds(rounds), settings.replay), cfg
    demos, cfg["max_rows_per_epoch"] = constant_mixture(bootstrap, rounds, settings)
    return demos, cfg


def block_of(ids: list[str], block: int, blocks: int, seed: int) -> list[str]:
    """The instance ids of continual-learning block ``block`` (0-based) of
    ``blocks``: the ids shuffled once with ``seed`` and cut into consecutive,
    near-equal blocks (paper: 500 eval instances, five blocks of 100)."""
    if not 0 <= block < blocks:
        raise ValueError(f"block {block} is not in 0..{blocks - 1}")
    order = np.random.default_rng(seed).permutation(len(ids))
    edges = np.linspace(0, len(ids), blocks + 1).round().astype(int)
    return [ids[i] for i in order[edges[block]:edges[block + 1]]]
