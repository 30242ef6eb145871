"""Scoring of rollouts and scenarios: strict verification, correctness, difficulty, quality Q.

Everything here judges the *executed* trajectory only (docs/spec.md §Success): the planner's
own status is never trusted, and nothing is appended to the trajectory.  The
definitions follow the paper (§Metacognitive Module, §Experimental Evaluation)
with the constants of docs/spec.md §Metrics; where the paper is vague the choice is stated
in the docstring of the function that makes it.
"""
from __future__ import annotations

from dataclasses import dataclass, asdict
import math

import numpy as np

from .geometry import in_bounds, min_signed_distance, path_clearance, rect_area
from .routing import reference_route
from .scenario import Scenario

ETA_MIN = 1e-6  # floor of every quality component (docs/spec.md §Quality)
N_COL_CAP = 10  # bound of the collision count in the soft correctness
START_TOL = 1e-6  # a trajectory must begin at the scenario's start (metres)


# ---------------------------------------------------------------- verification
@dataclass(frozen=True)
class Verification:
    """Outcome of the strict check of one executed trajectory (docs/spec.md §Success).

    `collision_free` means no swept-disc contact with an obstacle *and* no state
    outside the workspace (both count in `n_collisions`); `obstacle_free` is the
    obstacle part alone.  `min_clearance` is the smallest disc–obstacle gap
    (segment distance − body radius): inf without obstacles, and −body_radius at
    worst, since penetration depth is not measured.
    """

    success: bool
    reached_goal: bool
    collision_free: bool
    obstacle_free: bool
    in_workspace: bool
    within_horizon: bool
    starts_at_start: bool
    finite: bool
    path_length: float
    l1_length: float
    final_goal_error: float
    min_clearance: float
    n_collisions: int
    first_collision: int  # index of the first colliding segment / outside state, -1 if none
    steps: int

    def as_dict(self) -> dict:
        return asdict(self)


def _as_states(states: np.ndarray) -> np.ndarray:
    s = np.asarray(states, dtype=float)
    if s.size == 0:
        raise ValueError("a trajectory needs at least one state (the start)")
    return s.reshape(-1, 2)


def _finite_prefix(s: np.ndarray) -> np.ndarray:
    """The states before the first non-finite one (the part that was executed)."""
    bad = ~np.isfinite(s).all(axis=1)
    if bad[0]:
        raise ValueError("the first state of the trajectory is not finite")
    return s[: int(np.argmax(bad))] if bad.any() else s


def verify(scenario: Scenario, states: np.ndarray) -> Verification:
    """Strictly verify an executed trajectory (T+1, 2) against the scenario.

    Success needs every segment's swept disc to keep exact distance ≥ body_radius
    from every rectangle, every state in the workspace (convex, so the segments
    between them are too), the first state at the start, the last within goal_tol
    of the goal, T ≤ horizon, and finite states.  Length, clearance and goal error
    are measured on the finite prefix (a non-finite state ends the trajectory and
    counts as one outside the workspace).  Raises ValueError for no states or a
    non-finite first state: there is no trajectory to score.
    """
    s = _as_states(states)
    p = _finite_prefix(s)
    finite = len(p) == len(s)
    steps = len(s) - 1
    r = float(scenario.body_radius)

    seg_clear = path_clearance(p, scenario.obstacles)  # (max(T', 1),); a lone state: its own distance
    seg_hit = seg_clear < r
    outside = ~in_bounds(s, scenario.bounds)  # non-finite rows are outside too
    n_col = int(seg_hit.sum() + outside.sum())
    firsts = [int(np.argmax(seg_hit))] if seg_hit.any() else []
    if outside.any():
        firsts.append(max(int(np.argmax(outside)) - 1, 0))  # the segment that left
    first = min(firsts) if firsts else -1

    d = np.diff(p, axis=0)
    path_length = float(np.linalg.norm(d, axis=1).sum())
    l1_length = float(np.abs(d).sum())
    goal_err = float(np.linalg.norm(p[-1] - scenario.goal))
    min_clear = float(seg_clear.min() - r) if len(scenario.obstacles) else math.inf

    obstacle_free = not bool(seg_hit.any())
    in_ws = not bool(outside.any())
    reached = finite and goal_err <= scenario.goal_tol
    within = steps <= scenario.horizon
    at_start = bool(np.linalg.norm(s[0] - scenario.start) <= START_TOL)
    success = reached and obstacle_free and in_ws and within and at_start and finite
    return Verification(
        success=success, reached_goal=reached, collision_free=obstacle_free and in_ws,
        obstacle_free=obstacle_free, in_workspace=in_ws, within_horizon=within,
        starts_at_start=at_start, finite=finite, path_length=path_length, l1_length=l1_length,
        final_goal_error=goal_err, min_clearance=min_clear, n_collisions=n_col,
        first_collision=first, steps=steps,
    )


# ---------------------------------------------------------------- correctness
def correctness(
    scenario: Scenario,
    states: np.ndarray,
    lambda_col: float = 5.0,
    verification: Verification | None = None,
    n_col_cap: int = N_COL_CAP,
) -> float:
    """The paper's Correct(τ; q): 1 on strict success, else 1 / (1 + L1 + e_g + λ_col·N_col).

    L1 is the sum of ‖x_{t+1} − x_t‖₁, e_g the final Euclidean goal error.  The
    paper only says N_col is "bounded": we use N_col = min(n_collisions, 10),
    n_collisions counting colliding segments plus states outside the workspace,
    so one long graze cannot drown the length and goal terms.  A failure whose
    penalty terms all vanish (a motionless rollout at the goal that overran the
    horizon or did not start at the start) is capped just below 1, so that
    correctness = 1 exactly when the rollout succeeds; the value is always in (0, 1].
    """
    v = verification if verification is not None else verify(scenario, states)
    if v.success:
        return 1.0
    n_col = min(v.n_collisions, n_col_cap)
    denom = 1.0 + v.l1_length + v.final_goal_error + lambda_col * n_col
    value = 1.0 / denom if math.isfinite(denom) else 0.0
    return float(min(max(value, np.finfo(float).tiny), math.nextafter(1.0, 0.0)))


# ---------------------------------------------------------------- difficulty
def difficulty(scenario: Scenario, eps: float = 1e-6, safe_margin: float | None = None) -> float:
    """The paper's D(q) (eq. "difficulty"), computed exactly:

        D = η_occ · (d_clear + ε)⁻¹ · (1 + log(1 + T)) · (1 + min{10, (ε_g + ε)⁻¹})
            · (1 + min{10, (ε_safe + ε)⁻¹})

    η_occ = Σ area(O_j) / (area(W) + ε) (overlaps counted twice, as the paper's
    sum does); d_clear = distance from the start–goal midpoint to the nearest
    rectangle, with a negative signed distance (midpoint inside one) clipped to 0;
    T = horizon in steps; ε_g = goal_tol; ε_safe = `safe_margin`, by default the
    collision margin body_radius; log is natural.  No obstacles: D = 0.
    """
    rects = scenario.obstacles
    if len(rects) == 0:
        return 0.0
    xmin, xmax, ymin, ymax = scenario.bounds
    occ = float(rect_area(rects).sum()) / ((xmax - xmin) * (ymax - ymin) + eps)
    mid = 0.5 * (scenario.start + scenario.goal)
    d_clear = max(float(min_signed_distance(mid, rects)[0]), 0.0)
    e_safe = scenario.body_radius if safe_margin is None else float(safe_margin)
    return float(
        occ / (d_clear + eps)
        * (1.0 + math.log1p(scenario.horizon))
        * (1.0 + min(10.0, 1.0 / (scenario.goal_tol + eps)))
        * (1.0 + min(10.0, 1.0 / (e_safe + eps)))
    )


# ---------------------------------------------------------------- SPARC
def sparc(speed: np.ndarray, fs: float, pad_level: int = 4, fc: float = 10.0, amp_th: float = 0.05) -> float:
    """Spectral arc length of a speed profile (Balasubramanian et al. 2012, 2015).

    The profile is zero-padded to 2^(ceil(log2 n) + pad_level) points (so the
    robot is taken to be at rest before and after), its FFT magnitude normalised
    by its maximum (the DC value, speeds being ≥ 0), and the arc length of that
    spectrum is taken over frequency normalised to [0, 1] up to the adaptive
    cut-off: the last frequency where the magnitude is ≥ amp_th, at most
    min(fc, fs/2) (above fs/2 the FFT only mirrors).  Unlike the authors' code we
    interpolate the exact amp_th crossing between the two FFT bins instead of
    stopping at the last bin above it: this is the continuous definition, and it
    makes the value independent of duration and sample rate to ~1e-4 instead of
    ~3e-3 (tests/test_metrics.py).  Returns a negative number; raises ValueError
    for an empty, non-finite or all-zero profile, where SPARC is undefined.
    """
    v = np.asarray(speed, dtype=float).ravel()
    if v.size == 0 or not np.isfinite(v).all():
        raise ValueError("SPARC needs a non-empty, finite speed profile")
    nfft = int(2 ** (math.ceil(math.log2(v.size)) + pad_level))
    mag = np.abs(np.fft.rfft(v, nfft))
    if not mag.max() > 0.0:
        raise ValueError("SPARC is undefined for a motionless (all-zero) speed profile")
    mag = mag / mag.max()
    f = np.arange(mag.size) * (fs / nfft)
    keep = f <= min(fc, 0.5 * fs)
    f, mag = f[keep], mag[keep]
    last = int(np.nonzero(mag >= amp_th)[0][-1])
    if last + 1 < f.size:  # the spectrum falls below amp_th before the cut-off
        m0, m1 = mag[last], mag[last + 1]
        w = (m0 - amp_th) / (m0 - m1)
        f = np.append(f[: last + 1], f[last] + w * (f[last + 1] - f[last]))
        mag = np.append(mag[: last + 1], amp_th)
    else:
        f, mag = f[: last + 1], mag[: last + 1]
    span = f[-1] - f[0]
    return float(-np.sum(np.sqrt((np.diff(f) / span) ** 2 + np.diff(mag) ** 2)))


def minimum_jerk_speed(n: int, duration: float = 1.0) -> np.ndarray:
    """Speed samples (n,) of a rest-to-rest minimum-jerk movement of unit length,
    as a trajectory sampler would see it: ‖Δx‖/dt of positions s(t) = 10τ³ − 15τ⁴ + 6τ⁵."""
    tau = np.linspace(0.0, 1.0, n + 1)
    pos = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    return np.diff(pos) * (n / duration)


# The reference of eta_smooth (Flash & Hogan 1985), computed, not typed in:
# a finely sampled minimum-jerk profile (1 s at 2 kHz; the value does not
# depend on either, see the tests).  About -1.408.
SPARC_MINJERK: float = sparc(minimum_jerk_speed(2000, 1.0), fs=2000.0)


# ---------------------------------------------------------------- quality
@dataclass(frozen=True)
class QualityScore:
    """Q and its components (each clipped to [1e-6, 1]); `path_ratio` is the
    unclipped L_ref / L_goal and `sparc` the raw SPARC (NaN when undefined).
    `q_authors` is Q with the authors' clearance term `eta_clear_authors` =
    min(centre distance / r_body, 1), the bare centre distance instead of the
    disc's gap (docs/deviations.md): kept so our Q compares with the paper's."""

    q: float
    eta_path: float
    eta_smooth: float
    eta_clear: float
    q_authors: float
    eta_clear_authors: float
    path_ratio: float
    sparc: float
    ref_length: float
    ref_source: str  # "scenario", "route", "given" or "euclidean"


def _clip_eta(x: float) -> float:
    if math.isnan(x):
        return ETA_MIN
    return float(min(max(x, ETA_MIN), 1.0))


def _ref_length(scenario: Scenario, ref_length: float | None) -> tuple[float, str]:
    if ref_length is not None and math.isfinite(ref_length):
        return float(ref_length), "given"
    if math.isfinite(scenario.ref_length):
        return float(scenario.ref_length), "scenario"
    route = reference_route(scenario)
    if route is not None:
        return float(route.length), "route"
    # No path to the exact goal point for the disc (the goal region may still be
    # reachable): the straight distance is a lower bound, so eta_path is never overstated.
    return float(np.linalg.norm(scenario.goal - scenario.start)), "euclidean"


def quality(
    scenario: Scenario,
    states: np.ndarray,
    ref_length: float | None = None,
    verification: Verification | None = None,
) -> QualityScore:
    """Trajectory quality Q = (η_path · η_smooth · η_clear)^(1/3) (paper §Experimental Evaluation).

    η_path = L_ref / L_goal with L_goal = executed length + ‖x_T − x_g‖: L_ref
    runs to the goal *point* while a rollout stops on entering the goal disc, so
    the straight remainder is counted (the authors appended the goal for the same
    reason) and a real trajectory cannot beat the reference.  L_ref comes from
    `ref_length`, else scenario.ref_length, else routing.reference_route.
    η_smooth = SPARC_MINJERK / SPARC(‖Δx‖/dt) at fs = 1/dt; a motionless
    trajectory (no steps or zero speed) scores 1.  η_clear = min(d_min / r, 1),
    d_min the smallest disc–obstacle gap.  Defined (never NaN) for any trajectory;
    the scoring of successes only is the caller's rule (evaluate_rollout).
    """
    s = _as_states(states)
    v = verification if verification is not None else verify(scenario, s)
    p = _finite_prefix(s)

    l_ref, src = _ref_length(scenario, ref_length)
    l_goal = v.path_length + v.final_goal_error
    ratio = l_ref / l_goal if l_goal > 0.0 else 1.0

    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / scenario.dt
    if speed.size and speed.max() > 0.0:
        sp = sparc(speed, fs=1.0 / scenario.dt)
        eta_smooth = SPARC_MINJERK / sp
    else:
        sp, eta_smooth = math.nan, 1.0

    r = float(scenario.body_radius)
    eta_clear = min(v.min_clearance / r, 1.0) if r > 0.0 else 1.0
    eta_clear_authors = min((v.min_clearance + r) / r, 1.0) if r > 0.0 else 1.0

    e_path, e_smooth, e_clear = _clip_eta(ratio), _clip_eta(eta_smooth), _clip_eta(eta_clear)
    e_clear_a = _clip_eta(eta_clear_authors)
    q = float((e_path * e_smooth * e_clear) ** (1.0 / 3.0))
    q_a = float((e_path * e_smooth * e_clear_a) ** (1.0 / 3.0))
    return QualityScore(q, e_path, e_smooth, e_clear, q_a, e_clear_a, float(ratio), float(sp), l_ref, src)


# ---------------------------------------------------------------- result rows
ROLLOUT_COLUMNS = (
    "success", "reached_goal", "collision_free", "quality", "eta_path", "eta_smooth", "eta_clear",
    "quality_authors", "eta_clear_authors", "path_length", "min_clearance", "final_goal_error", "steps", "correctness", "status", "error",
)


def evaluate_rollout(scenario: Scenario, rollout, lambda_col: float = 5.0) -> dict:
    """The result columns of docs/data.md that depend only on the rollout (ROLLOUT_COLUMNS).

    Success comes from `verify` alone: a rollout that says "reached" but fails
    verification keeps its status and gets success False (the error column says
    why).  Quality and its components are NaN unless success.  A rollout without
    a usable first state is scored as the robot standing at the start.
    """
    states = np.asarray(rollout.states, dtype=float).reshape(-1, 2)
    notes = [rollout.error] if rollout.error else []
    if len(states) == 0 or not np.isfinite(states[0]).all():
        states = scenario.start[None].copy()
        notes.append("rollout has no usable states; scored as the start state")
    v = verify(scenario, states)
    if rollout.status == "reached" and not v.success:
        why = [name for name, ok in (
            ("goal not reached", v.reached_goal), ("obstacle contact", v.obstacle_free),
            ("left the workspace", v.in_workspace), ("horizon exceeded", v.within_horizon),
            ("does not start at the start", v.starts_at_start), ("non-finite states", v.finite),
        ) if not ok]
        notes.append("planner reported 'reached' but verification failed: " + ", ".join(why))
    nan = math.nan
    qs = quality(scenario, states, verification=v) if v.success else None
    return {
        "success": v.success,
        "reached_goal": v.reached_goal,
        "collision_free": v.collision_free,
        "quality": qs.q if qs else nan,
        "eta_path": qs.eta_path if qs else nan,
        "eta_smooth": qs.eta_smooth if qs else nan,
        "eta_clear": qs.eta_clear if qs else nan,
        "quality_authors": qs.q_authors if qs else nan,
        "eta_clear_authors": qs.eta_clear_authors if qs else nan,
        "path_length": v.path_length,
        "min_clearance": v.min_clearance,
        "final_goal_error": v.final_goal_error,
        "steps": v.steps,
        "correctness": correctness(scenario, states, lambda_col, verification=v),
        "status": rollout.status,
        "error": "; ".join(notes),
    }
