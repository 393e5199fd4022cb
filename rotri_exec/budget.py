"""A plan's wall-clock budget as one :class:`Deadline` passed down to every stage's loops.

The clock starts when the executor is called (compilation happens before, at
construction); each loop calls :meth:`Deadline.check` between units of work (a chunk of
collision samples, an SQP iteration, a slice of proxsuite iterations, a TOPPRA segment)
and stops there, so a plan ends at most one unit of work past its budget.
"""

from __future__ import annotations

import math
import time

from rotri_exec.exceptions import BudgetExceeded, ConfigError


class Deadline:
    """An end time ``t_end`` on :func:`time.perf_counter`'s clock.

    Args:
        budget_s: seconds from ``start`` (None or inf: never expires).
        start: the clock's start (default now).
    """

    __slots__ = ("budget_s", "t_end", "t_start")

    def __init__(self, budget_s: float | None = None, start: float | None = None):
        if budget_s is not None and not (isinstance(budget_s, (int, float)) and budget_s >= 0
                                         and not math.isnan(budget_s)):
            raise ConfigError(f"`budget_s` must be >= 0 or None. Got {budget_s!r}")
        self.budget_s = math.inf if budget_s is None else float(budget_s)
        self.t_start = time.perf_counter() if start is None else float(start)
        self.t_end = self.t_start + self.budget_s

    @classmethod
    def coerce(cls, deadline: Deadline | float | None) -> Deadline:
        """A Deadline from a Deadline, a budget in seconds from now, or None (never)."""
        return deadline if isinstance(deadline, Deadline) else cls(deadline)

    @property
    def bounded(self) -> bool:
        return math.isfinite(self.t_end)

    def elapsed(self) -> float:
        """Seconds since the start."""
        return time.perf_counter() - self.t_start

    def left(self) -> float:
        """Seconds left (0 when spent, inf when unbounded)."""
        return max(0.0, self.t_end - time.perf_counter())

    def expired(self) -> bool:
        return time.perf_counter() >= self.t_end

    def check(self, stage: str) -> None:
        """Raise :class:`~rotri_exec.exceptions.BudgetExceeded` naming ``stage`` when spent."""
        if time.perf_counter() >= self.t_end:
            raise BudgetExceeded(stage, self.elapsed(), self.budget_s)

    def __repr__(self) -> str:
        return f"Deadline(budget_s={self.budget_s:g}, left={self.left():.3f})"


NEVER = Deadline(None)
