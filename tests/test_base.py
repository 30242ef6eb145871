"""The shared closed loop: exact collision stop, goal stop, stall and budget."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from dualmp.geometry import path_clearance
from dualmp.planners.base import _segment_unsafe, run_closed_loop

from conftest import box_scenario


class Constant:
    def __init__(self, u):
        self.u = np.asarray(u, float)

    def reset(self, sc, warm_start=None):
        pass

    def control(self, x, t):
        return self.u


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(-6, 6), st.floats(-6, 6), st.floats(-1, 1), st.floats(-1, 1))
def test_prescreen_agrees_with_exact_check(x, y, dx, dy):
    rects = np.array([[1.8, 1.8, 3.2, 3.2], [-2, -1, -1, 3]])
    a, b = np.array([x, y]), np.array([x + dx, y + dy])
    exact = bool(path_clearance(np.stack([a, b]), rects).min() < 0.25)
    assert _segment_unsafe(a, b, rects, 0.25, (-10, 10, -10, 10)) == exact


def test_loop_stops_on_collision_and_goal():
    sc = box_scenario()
    ro = run_closed_loop(Constant([-3, -3]), sc, 10.0, "const")
    assert ro.status == "collided" and path_clearance(ro.states[-2:], sc.obstacles).min() < sc.body_radius
    sc2 = box_scenario(box=(7, 7, 8, 8))
    ro2 = run_closed_loop(Constant([-3, -3]), sc2, 10.0, "const")
    assert ro2.status == "reached" and np.linalg.norm(ro2.states[-1] - sc2.goal) <= sc2.goal_tol
    ro3 = run_closed_loop(Constant([0, 0]), sc2, 1e-9, "const")
    assert ro3.status == "timeout" and "wall-clock" in ro3.error
