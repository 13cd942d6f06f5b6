"""How loudly a node logs the lines of a plan step, so that a long run's log grows at a bounded rate.

:class:`StepLog` gives the logger call for step ``k``: INFO up to the first pass round the plan's
positions, then DEBUG, but INFO again for one step every :data:`PROGRESS_PERIOD` s of wall time
(every line of that step; :attr:`StepLog.new_period` says whether ``k`` is such a step, for a line on
the run so far).
"""
from __future__ import annotations

import time
from typing import Any, Callable

__all__ = ["PROGRESS_PERIOD", "StepLog"]

#: Seconds of wall time between the steps logged at INFO once the plan's positions have all been passed.
PROGRESS_PERIOD = 10.0


class StepLog:
    """The logger call for the lines of each plan step (see the module docstring); ``log`` a node's
    logger, ``positions`` the plan's position count."""

    def __init__(self, log: Any, positions: int, period: float = PROGRESS_PERIOD) -> None:
        self.log, self.positions, self.period = log, positions, period
        self.logged, self.step = 0.0, None  # wall time and step of the last period's INFO step
        self.new_period = False            # the last call started a period

    def __call__(self, k: int) -> Callable[[str], Any]:
        self.new_period = False
        if k < self.positions or k == self.step:
            return self.log.info
        now = time.monotonic()
        if now - self.logged < self.period:
            return self.log.debug
        self.logged, self.step, self.new_period = now, k, True
        return self.log.info
