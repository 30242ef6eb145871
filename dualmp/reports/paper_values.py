"""Published numbers of the paper that figures draw as reference markers.

Typed from the paper (Dual Process Motion Planning, Table 4 "Continual learning on the held-out
probe set"), NOT computed here.  Stages Base, B0…B4 (blocks of 100 eval
instances); success in %, ΔQ = change of mean S1 quality from Base to B4.
"""
from __future__ import annotations

PAPER_CL_STAGES = ("Base", "B0", "B1", "B2", "B3", "B4")
_T4 = {
    ("LS", "cbf"): ((80.4, 80.8, 86.0, 85.0, 90.0, 90.0), 0.007),
    ("LS", "mpc"): ((54.2, 64.8, 71.8, 73.8, 75.2, 72.4), 0.113),
    ("DC", "cbf"): ((72.8, 74.6, 82.0, 84.2, 85.4, 85.2), -0.008),
    ("DC", "mpc"): ((58.2, 65.6, 64.6, 66.8, 68.8, 70.8), 0.104),
    ("SW", "cbf"): ((11.2, 15.8, 20.8, 24.6, 27.6, 30.4), -0.028),
    ("SW", "mpc"): ((12.6, 9.2, 5.2, 5.0, 6.2, 4.4), 0.044),
    ("MB", "cbf"): ((21.2, 19.4, 24.0, 26.8, 23.8, 24.2), 0.062),
    ("MB", "mpc"): ((7.0, 6.2, 4.0, 5.2, 5.6, 4.2), 0.061),
    ("LSM", "cbf"): ((13.0, 16.8, 16.6, 18.8, 19.0, 24.8), 0.006),
    ("LSM", "mpc"): ((0.6, 0.8, 0.6, 2.0, 2.0, 2.6), 0.041),
    ("BT", "cbf"): ((19.2, 23.0, 28.8, 30.6, 36.4, 42.4), -0.020),
    ("BT", "mpc"): ((22.2, 19.4, 23.6, 25.0, 24.6, 27.2), 0.085),
}
PAPER_TABLE4_SUCCESS: dict[tuple[str, str], dict[str, float]] = {
    k: dict(zip(PAPER_CL_STAGES, v[0])) for k, v in _T4.items()}
PAPER_TABLE4_DELTA_Q: dict[tuple[str, str], float] = {k: v[1] for k, v in _T4.items()}
