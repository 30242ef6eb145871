"""Progress lines (dualmp/progress.py): k/N, elapsed and ETA from a fake clock."""
from __future__ import annotations

import logging

from dualmp.progress import Progress, fmt_seconds


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_lines_count_and_estimate(caplog):
    clock = Clock()
    p = Progress(4, "solve MPC", logging.getLogger("dualmp.test"), clock=clock)
    assert p.line() == "solve MPC 0/4, elapsed 0.0s, ETA ?"
    with caplog.at_level(logging.INFO, logger="dualmp.test"):
        clock.t += 10.0
        assert p.step("LS-eval-0000") == "solve MPC 1/4, elapsed 10.0s, ETA 30.0s | LS-eval-0000"
        clock.t += 30.0  # 40 s for 2 items: 20 s each, 2 left
        assert p.step() == "solve MPC 2/4, elapsed 40.0s, ETA 40.0s"
    assert [r.getMessage() for r in caplog.records] == ["solve MPC 1/4, elapsed 10.0s, ETA 30.0s | LS-eval-0000",
                                                        "solve MPC 2/4, elapsed 40.0s, ETA 40.0s"]


def test_durations():
    assert (fmt_seconds(4.25), fmt_seconds(187), fmt_seconds(3720), fmt_seconds(float("nan"))) == \
        ("4.2s", "3m07s", "1h02m", "?")
