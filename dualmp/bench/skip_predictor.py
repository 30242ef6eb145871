"""`dualmp bench skip`: what a predictor of S1's rejection would save a dual arm, from paired rows.

The MC could skip S1 where S1 will not finish alone and hand the query to S2 at once.
Whether that pays is read off measured rows of `dualmp bench paired`: each instance's
arm and S2-alone CPU times (one process, alternating) and whether S1 finished alone.
A logistic model of the S1 finish on what the MC knows before S1 runs (the instance's
straight-line distance, the guidance route's detour and vertex count, the drift's
strength, the number of obstacles) is fitted on the probe split's rows of an arm, and
its threshold chosen there, to minimise those rows' total CPU time: a skipped instance
costs the S2's measured time (a skip runs S2 from the start, which is what the S2 alone
ran), an attempted one the arm's.  It is then applied to the eval split's rows, which are
only reported: the CPU ratio to the S2 with the predictor beside the arm's (S1 tried
everywhere) and an oracle's (S1 skipped exactly where it did not finish alone, at no
cost), with the paired interval of predictor over arm.  No planner runs here; the times
are the rows' measurements, and the features cost the MC nothing it does not compute
(the guidance route is the one its monitors track).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..reports.render import md_table
from ..reports.stats import paired_bootstrap
from ..routing import guidance_route
from ..scenario import read_instances
from .measure import write_report

DEFAULT_VARIANTS = ("DMP-MPC-RF", "DMP-MPC-SG", "DMP-CBF-RF", "DMP-CBF-SG")
FEATURES = ("log straight distance", "route detour", "route vertices", "drift strength", "obstacles")
L2 = 1.0  # ridge penalty of the logistic fit (standardised features)


def instance_features(sc) -> np.ndarray:
    """The features of one query (FEATURES), known before S1 runs."""
    d = float(np.linalg.norm(sc.goal - sc.start))
    route = guidance_route(sc)
    if route is None:
        detour, vertices = 3.0, 0.0  # no route: as a long detour (S1 has no sub-goal to follow)
    else:
        pts = np.asarray(route.points, dtype=float)
        detour = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) / max(d, 1e-9)
        vertices = float(len(pts))
    return np.array([np.log(max(d, 1e-9)), detour, vertices, float(np.linalg.norm(sc.coef)),
                     float(len(sc.obstacles))])


class SkipModel:
    """A ridge logistic model of P(S1 finishes alone) on standardised features, and the
    threshold below which S1 is skipped."""

    def __init__(self, mean: np.ndarray, scale: np.ndarray, w: np.ndarray, threshold: float) -> None:
        self.mean, self.scale, self.w, self.threshold = mean, scale, w, float(threshold)

    def p_finish(self, X: np.ndarray) -> np.ndarray:
        Z = np.column_stack([np.ones(len(X)), (np.asarray(X, dtype=float) - self.mean) / self.scale])
        return 1.0 / (1.0 + np.exp(-Z @ self.w))

    def skip(self, X: np.ndarray) -> np.ndarray:
        return self.p_finish(X) < self.threshold


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = L2, iters: int = 50) -> tuple:
    """Newton's method on the ridge log-likelihood (no penalty on the intercept):
    (mean, scale, weights) with the features standardised on these rows."""
    X = np.asarray(X, dtype=float)
    mean, scale = X.mean(0), X.std(0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    Z = np.column_stack([np.ones(len(X)), (X - mean) / scale])
    w = np.zeros(Z.shape[1])
    pen = np.full(Z.shape[1], l2)
    pen[0] = 0.0
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-Z @ w))
        grad = Z.T @ (p - y) + pen * w
        H = (Z * (p * (1 - p))[:, None]).T @ Z + np.diag(pen)
        step = np.linalg.solve(H, grad)
        w = w - step
        if np.abs(step).max() < 1e-10:
            break
    return mean, scale, w


def fit_skip(X: np.ndarray, finished: np.ndarray, arm_ms: np.ndarray, s2_ms: np.ndarray) -> SkipModel:
    """The logistic model and the threshold that minimises the rows' total CPU (ties: the
    lowest, which skips least; 0 skips nothing)."""
    mean, scale, w = fit_logistic(X, finished.astype(float))
    model = SkipModel(mean, scale, w, 0.0)
    p = model.p_finish(X)
    best_t, best_cost = 0.0, float(np.sum(arm_ms))
    for t in np.unique(p):
        t = float(np.nextafter(t, np.inf))  # skip the rows with p <= this p
        cost = float(np.where(p < t, s2_ms, arm_ms).sum())
        if cost < best_cost:
            best_t, best_cost = t, cost
    model.threshold = best_t
    return model


def _rows(df: pd.DataFrame, path: Path, arm: str) -> pd.DataFrame:
    """``arm``'s rows of a `dualmp bench paired` CSV, by family and instance."""
    if "arm" not in df or arm not in set(df["arm"]):
        raise ValueError(f"{path} has no rows of {arm} (a `dualmp bench paired` CSV of it is needed)")
    return df[df["arm"] == arm].sort_values(["family", "instance_id"], kind="stable")


class _Features:
    """Each instance's features, computed once (the arms of one CSV share their instances)."""

    def __init__(self, instances_dir: str) -> None:
        self.dir, self._done = Path(instances_dir), {}

    def __call__(self, rows: pd.DataFrame, split: str) -> np.ndarray:
        out = []
        for fam, g in rows.groupby("family", sort=False):
            key = (split, fam)
            if key not in self._done:
                scs = read_instances(self.dir / fam / f"{split}.parquet")
                self._done[key] = {s.instance_id: s for s in scs}, {}
            by_id, feats = self._done[key]
            missing = sorted(set(g["instance_id"]) - set(by_id))
            if missing:
                raise ValueError(f"rows of {fam} name instances missing from its {split} split: {', '.join(missing[:3])}")
            for i in g["instance_id"]:
                if i not in feats:
                    feats[i] = instance_features(by_id[i])
            out.append(np.array([feats[i] for i in g["instance_id"]]))
        return np.concatenate(out)


def run_skip(a, cfg: dict, log=print) -> pd.DataFrame:
    """``--fit-rows`` (probe) and ``--rows`` (eval): `dualmp bench paired` CSVs; ``--variants``: the arms."""
    if not a.fit_rows or not a.rows:
        raise ValueError("bench skip needs --fit-rows (paired rows on the probe split) and --rows (on eval)")
    arms = list(a.variants or DEFAULT_VARIANTS)
    table, frames = [], []
    fit_all, ev_all = pd.read_csv(a.fit_rows), pd.read_csv(a.rows)
    features = _Features(a.instances_dir)
    for arm in arms:
        fit, ev = _rows(fit_all, Path(a.fit_rows), arm), _rows(ev_all, Path(a.rows), arm)
        X_fit = features(fit, "probe")
        model = fit_skip(X_fit, fit["s1_alone"].to_numpy(bool), fit["arm_cpu_ms"].to_numpy(float),
                         fit["s2_cpu_ms"].to_numpy(float))
        skip = model.skip(features(ev, "eval"))
        ev = ev.assign(skipped=skip, predictor_cpu_ms=np.where(skip, ev["s2_cpu_ms"], ev["arm_cpu_ms"]),
                       oracle_cpu_ms=np.where(ev["s1_alone"], ev["arm_cpu_ms"],
                                              np.minimum(ev["arm_cpu_ms"], ev["s2_cpu_ms"])))
        frames.append(ev)
        groups = [[g[c].to_numpy(float) for c in ("predictor_cpu_ms", "arm_cpu_ms", "oracle_cpu_ms", "s2_cpu_ms")]
                  for _, g in ev.groupby("family", sort=False)]
        ratio = {}
        for j, name in enumerate(("predictor", "arm", "oracle")):
            ratio[name] = paired_bootstrap(groups, lambda *m, j=j: m[j].mean(0) / m[3].mean(0))
        rel = paired_bootstrap(groups, lambda p, m, o, s: p.mean(0) / m.mean(0))
        fmt = lambda r: f"{r[0]:.2f} [{r[1]:.2f}, {r[2]:.2f}]"  # noqa: E731
        table.append([arm, str(len(ev)), f"{100 * (~fit['s1_alone']).mean():.0f}", f"{model.threshold:.2f}",
                      f"{100 * model.skip(X_fit).mean():.1f}", f"{100 * skip.mean():.1f}",
                      str(int((skip & ev['s1_alone'].to_numpy(bool)).sum())),
                      fmt(ratio["arm"]), fmt(ratio["predictor"]), fmt(ratio["oracle"]), fmt(rel)])
        log(f"{arm}: CPU ratio to the S2 {table[-1][7]} -> {table[-1][8]} with the predictor")
    lines = ["# Skipping S1 where a predictor says it will not finish alone (from paired rows)", "",
             "A ridge logistic model of S1's finish on features known before S1 runs "
             f"({', '.join(FEATURES)}), fitted on the probe rows with its threshold chosen there by "
             "the rows' total CPU time, applied to the eval rows (`dualmp bench skip`). A skipped instance "
             "costs the S2's measured time, an attempted one the arm's; the oracle skips exactly where S1 "
             "did not finish alone. Ratios: mean CPU time over the S2's, families weighing the same, with "
             "paired bootstrap 95 % intervals.", "",
             md_table(["arm", "eval n", "probe: S1 not alone %", "threshold", "probe skipped %", "eval skipped %",
                       "skipped though S1 finished alone", "arm / S2", "with predictor / S2", "oracle / S2",
                       "with predictor / arm"], table)]
    df = pd.concat(frames, ignore_index=True)  # the paired rows keep their variant, success and status
    write_report(lines, df, Path(a.out), "Rows", {"fit_rows": str(a.fit_rows), "rows": str(a.rows), "arms": arms})
    return df
