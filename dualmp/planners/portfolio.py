"""The portfolio MC's S2 choice: which S2 to call on an escalated instance.

With both CBF and MPC at hand, the MC asks the learnt model (``dualmp.portfolio_model``)
what each would do on this query, drops the ones whose predicted time does not fit
the remaining budget, and tries the rest in the order of least expected time per
success, t / p (the optimal order for trying alternatives one after the other until
one works, when their successes are independent).  The second is tried only when
the first failed, its predicted time still fits what is left, and the chance that it
solves what the first could not (``PortfolioModel.p_after``) is at least
``second_min``: a second call where the train split says it rarely helps costs time
and buys nothing.  The MC makes it after its own cheaper last resort, S1's rerun
without the path floor.  With one solver this is the single-S2 MC (tested).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable, Mapping

import numpy as np

from ..portfolio_model import PortfolioModel, Prediction, SOLVERS
from ..rollout import Rollout
from ..scenario import Scenario


@dataclass(frozen=True)
class PortfolioSettings:
    """The portfolio MC's options (registry ``s2.options``)."""

    neighbours: int = 15  # k of the nearest-neighbour predictions
    time_quantile: float = 0.5  # quantile of the neighbours' call times taken as the predicted time
    second_try: bool = True  # try the other S2 when the first fails (and the budget allows)
    second_min: float = 0.25  # ... only if it solves at least this share of what the first could not

    def __post_init__(self) -> None:
        if self.neighbours < 1 or not 0.0 <= self.time_quantile <= 1.0 or not 0.0 <= self.second_min <= 1.0:
            raise ValueError("portfolio options: neighbours must be >= 1, time_quantile and second_min in [0, 1]")


@dataclass
class PortfolioRun:
    """The S2 calls the portfolio made on one instance."""

    rollout: Rollout
    solver: str  # the solver whose rollout is returned
    ok: bool
    correctness: float
    note: str


Call = Callable[[Any, Scenario, float, Any], Rollout]  # DualPlanner._call: a planner's plan(), errors caught
Score = Callable[[Scenario, Rollout], tuple[bool, float]]  # strict success and correctness of a rollout


def fits(pred: Prediction, remaining_s: float, factor: float = 1.0) -> bool:
    """Is the budget left enough for this call?  Never when the predicted time exceeds it;
    with no data yet, it counts as enough (as the single-S2 MC's time model does)."""
    return pred.time_s is None or (pred.time_s <= remaining_s and factor * pred.time_s <= remaining_s)


class Portfolio:
    """Several S2 planners and the model that chooses between them."""

    def __init__(self, planners: Mapping[str, Any], model: PortfolioModel | None = None,
                 settings: PortfolioSettings | None = None) -> None:
        if not planners or any(s not in SOLVERS for s in planners):
            raise ValueError(f"a portfolio needs S2 planners keyed by {', '.join(SOLVERS)}, got {list(planners)}")
        self.planners = dict(planners)  # solver -> planner, in the configured order (the first is primary)
        self.settings = settings or PortfolioSettings()
        self.model = model

    @property
    def primary(self) -> Any:
        """The first solver: the one the hand-over, the polish and the quality escalation use."""
        return next(iter(self.planners.values()))

    def predictions(self, sc: Scenario) -> list[Prediction]:
        if self.model is None:
            return [Prediction(s, 0.5, None) for s in self.planners]
        return [self.model.predict(sc, s) for s in self.planners]

    def choose(self, sc: Scenario, remaining_s: float, factor: float = 1.0) -> tuple[list[Prediction], str]:
        """The solvers to try, in order (least t / p first; configured order on ties and
        without data), and, when none fits the budget, why."""
        preds = self.predictions(sc)
        ok = [p for p in preds if fits(p, remaining_s, factor)]
        ok.sort(key=lambda p: 0.0 if p.time_s is None else p.time_s / p.p_success)  # stable
        if ok or remaining_s <= 0:
            return ok, ("" if ok else f"no budget left after S1 ({remaining_s:.3g} s)")
        return ok, (f"remaining budget {remaining_s:.3g} s < predicted S2 time "
                    + ", ".join(f"{p.solver.upper()} {factor:g} x {p.time_s:.3g} s" for p in preds))

    def first(self, sc: Scenario, order: list[Prediction], remaining_s: float, warm: np.ndarray | None,
              call: Call, score: Score) -> PortfolioRun:
        """Call ``order[0]`` with the ``remaining_s`` seconds left."""
        ro = call(self.planners[order[0].solver], sc, max(remaining_s, 0.0), warm)
        ok, c = score(sc, ro)
        note = f"portfolio: {self._said(order[0])} first ({ro.status})" if len(self.planners) > 1 else ""
        return PortfolioRun(ro, order[0].solver, ok, c, note)

    def second(self, sc: Scenario, order: list[Prediction], run: PortfolioRun, remaining_s: float,
               warm: np.ndarray | None, call: Call, score: Score) -> PortfolioRun:
        """After a rejected first call: maybe the next solver (see the module doc).  Returns
        the more correct of the two rollouts (the first on a tie), its note extended."""
        if len(order) < 2:
            return run
        nxt = order[1]
        p2 = self.model.p_after(sc.family, run.solver, nxt.solver) if self.model is not None else 0.5
        why = ("second try off" if not self.settings.second_try
               else f"{nxt.solver.upper()} solves {p2:.2f} < {self.settings.second_min:g} of what "
                    f"{run.solver.upper()} does not" if p2 < self.settings.second_min
               else f"remaining {remaining_s:.3g} s < predicted {nxt.time_s:.3g} s" if not fits(nxt, remaining_s)
               else "")
        if why:
            return replace(run, note=f"{run.note}; no second try: {why}")
        ro = call(self.planners[nxt.solver], sc, max(remaining_s, 0.0), warm)
        ok, c = score(sc, ro)
        note = f"{run.note}; then {self._said(nxt)} ({ro.status})"
        if c > run.correctness and ro.status != "error" and ro.steps > 0:
            return PortfolioRun(ro, nxt.solver, ok, c, note)
        return replace(run, note=note)

    @staticmethod
    def _said(p: Prediction) -> str:
        t = "no data" if p.time_s is None else f"{1e3 * p.time_s:.0f} ms"
        return f"{p.solver.upper()} (p {p.p_success:.2f}, {t})"
