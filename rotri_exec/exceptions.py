"""The one exceptions module of rotri_exec.

Expected infeasibility (a collision, an unreachable target) is reported as a status in
a result object, never raised. These exceptions are for broken contracts: bad shapes,
NaN, unknown names, malformed files. Each carries the offending field.
"""

from __future__ import annotations

from collections.abc import Iterable


class RotriError(Exception):
    """Base class of every error raised by rotri_exec."""


class InvalidInput(RotriError, ValueError):
    """An input does not satisfy its contract.

    Attributes:
        field: dotted path of the offending field, e.g. ``"dense.left.pose[3]"``.
    """

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class ValidationErrors(InvalidInput):
    """Several fields fail their contract at once; ``field`` and ``message`` are the first's.

    Attributes:
        errors: ``[{"loc": [...], "field": "dense.left.pose.3", "msg": "..."}]``, every failure.
    """

    def __init__(self, errors: list[dict]):
        first = errors[0] if errors else {"field": "body", "msg": "invalid"}
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        super().__init__(first["field"], first["msg"] + more)
        self.message = first["msg"]
        self.errors = list(errors)


class BodyTooLarge(InvalidInput):
    """A request body or input file is larger than its limit (HTTP 413)."""


class ShapeError(InvalidInput):
    def __init__(self, field: str, expected: str, got: tuple):
        super().__init__(field, f"expected shape {expected}, got {tuple(got)}")
        self.expected = expected
        self.got = tuple(got)


class NonFiniteError(InvalidInput):
    def __init__(self, field: str, index: tuple | None = None):
        where = f" at index {index}" if index is not None else ""
        super().__init__(field, f"contains NaN or infinite values{where}")
        self.index = index


class QuaternionError(InvalidInput):
    """A quaternion is zero or too far from unit norm to be normalised safely."""


class FormatVersionError(InvalidInput):
    def __init__(self, field: str, expected: str, got):
        super().__init__(field, f"expected format {expected!r}, got {got!r}")


class NotFound(RotriError, KeyError):
    """A named thing (frame, joint, object, arm) does not exist; lists the valid names.

    Attributes:
        field: the input field that named it (e.g. ``"scene.held.left"``), where known.
    """

    def __init__(self, kind: str, name: str, valid: Iterable[str], field: str | None = None):
        valid = sorted(valid)
        msg = f"unknown {kind} {name!r}; valid: {', '.join(valid) if valid else '(none)'}"
        super().__init__(f"{field}: {msg}" if field else msg)
        self.kind = kind
        self.name = name
        self.valid = valid
        self.field = field
        self.message = msg

    def __str__(self) -> str:  # KeyError quotes its message otherwise
        return self.args[0]


class FrameNotFound(NotFound):
    def __init__(self, name: str, valid: Iterable[str]):
        super().__init__("frame", name, valid)


class ObjectNotFound(NotFound):
    def __init__(self, name: str, valid: Iterable[str], field: str | None = None):
        super().__init__("object", name, valid, field)


class ConfigError(RotriError, ValueError):
    """A configuration value is out of range; the message names it and gives the value."""


class EpisodeFormatError(InvalidInput):
    """An episode file is unreadable, truncated, not ``rotri-episode/1``, or misses a field."""


class ResultUnavailable(RotriError):
    """A failed stage's output was accessed (e.g. ``TimingResult.timed`` when the status is
    not OK); the message gives the status and its reason."""


class BudgetExceeded(RotriError):
    """The wall-clock budget of a plan (or a check) is spent: raised by
    :meth:`rotri_exec.budget.Deadline.check` inside a stage's loop. :class:`Executor.plan`
    turns it into an infeasible plan (``budget_exceeded``); :meth:`Executor.check` raises it.

    Attributes:
        stage: the stage that was running (``ik``, ``checks``, ``projection``, ...).
        elapsed_s: seconds since the budget's clock started; budget_s: the budget [s].
    """

    def __init__(self, stage: str, elapsed_s: float, budget_s: float, message: str | None = None):
        self.stage = stage
        self.elapsed_s = float(elapsed_s)
        self.budget_s = float(budget_s)
        self.message = message or (f"the {budget_s:g} s budget was spent in {stage} after {elapsed_s:.2f} s")
        super().__init__(self.message)
