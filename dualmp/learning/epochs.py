"""What one training epoch draws, and when training stops.

Two rules of ``train.train_model`` kept as small pure functions so that they can
be checked on hand-made inputs:

* ``stop_epoch``: early stopping on the validation curve.  Training stops after
  ``patience`` epochs in a row without a validation improvement of at least
  ``min_delta``; the configured ``epochs`` stay the maximum.  The trainer keeps
  the best-validation checkpoint, so a stop changes the model only when the
  full run would have found a better epoch after the stop.
* ``group_quotas`` / ``draw_groups``: an epoch that draws an exact number of
  rows from each group of rows (the constant-size continual-learning epochs,
  ``dagger.constant_mixture``), instead of a weighted draw whose per-group
  counts vary from epoch to epoch.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch


def improving_epochs(val_losses: Sequence[float], min_delta: float = 0.0) -> list[int]:
    """The epochs (1-based) that improved on the validation curve: whose loss is
    below the reference by at least ``min_delta`` (and below it at all, so that
    ``min_delta`` 0 asks for a decrease).  The reference is the loss of the last
    improving epoch, so the first finite loss always improves.  A NaN loss
    never does."""
    ref, out = math.inf, []
    for epoch, v in enumerate(val_losses, 1):
        v = float(v)
        if math.isfinite(v) and v < ref and ref - v >= min_delta:
            ref = v
            out.append(epoch)
    return out


def stop_epoch(val_losses: Sequence[float], patience: int | None, min_delta: float = 0.0) -> int | None:
    """The epoch (1-based) after which training stops on this validation curve:
    the first that ends ``patience`` epochs in a row without an improvement
    (``improving_epochs``).  None: the curve never stops (or ``patience`` is
    None / 0, early stopping off)."""
    if not patience:
        return None
    improving = set(improving_epochs(val_losses, min_delta))
    stale = 0
    for epoch in range(1, len(val_losses) + 1):
        stale = 0 if epoch in improving else stale + 1
        if stale >= patience:
            return epoch
    return None


def group_quotas(shares: Mapping[str, float], n: int) -> dict[str, int]:
    """``n`` rows split over the groups in proportion to their ``shares`` (any
    positive scale; groups of share 0 get none), rounded by largest remainder so
    that the quotas sum to exactly ``n`` (ties go to the group listed first)."""
    total = float(sum(shares.values()))
    if n < 0 or total <= 0 or any(s < 0 for s in shares.values()):
        raise ValueError(f"cannot split {n} rows over the shares {dict(shares)}")
    exact = {g: n * s / total for g, s in shares.items()}
    out = {g: int(math.floor(x)) for g, x in exact.items()}
    order = sorted(shares, key=lambda g: -(exact[g] - out[g]))  # stable: ties keep the listed order
    for g in order[: n - sum(out.values())]:
        out[g] += 1
    return out


def draw_groups(members: Mapping[str, torch.Tensor], quotas: Mapping[str, int],
                gen: torch.Generator) -> torch.Tensor:
    """One epoch's rows: ``quotas[g]`` of the rows ``members[g]`` of every group,
    as whole shuffled passes over the group and then a random subset of it for
    the remainder (so no row of a group is drawn twice before every row of it is
    drawn once), all groups shuffled together.  Deterministic for ``gen``'s state."""
    parts = []
    for g, q in quotas.items():
        rows = members[g]
        if q and len(rows) == 0:
            raise ValueError(f"group {g!r} has no rows to draw {q} from")
        passes, rest = divmod(int(q), max(len(rows), 1))
        parts += [rows[torch.randperm(len(rows), generator=gen)] for _ in range(passes)]
        parts.append(rows[torch.randperm(len(rows), generator=gen)[:rest]])
    order = torch.cat(parts) if parts else torch.zeros(0, dtype=torch.long)
    return order[torch.randperm(len(order), generator=gen)]
