"""Check results: one :class:`CheckReport` per check, aggregated in a :class:`FeasibilityReport`.

Sign convention, the same for every check: ``worst`` is a margin, positive = safe
(distance to collision [m], distance to the nearest joint limit [rad], velocity headroom
[rad/s], tolerance minus error). A check passes when its worst margin is >= 0
(collision: > 0). The serialised form is ``rotri-report/1`` (design.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotri_exec.exceptions import FormatVersionError, InvalidInput, NotFound
from rotri_exec.jsonsafe import to_jsonable

REPORT_FORMAT = "rotri-report/1"


@dataclass
class CheckReport:
    """The result of one check.

    Attributes:
        name: stable check name (``joint_limits``, ``joint_velocity``, ``reachability``,
            ``collision``, ``rotri_closure``, ``rotri_prediction``, ``release_support``).
        passed: True when the worst margin is acceptable (or nothing was to be checked).
        worst: worst margin over the trajectory, positive = safe; None when nothing applied.
        unit: unit of ``worst`` and ``values`` (``m``, ``rad``, ``rad/s``).
        where: location of the worst value: ``{"step": i, "substep": s, "pair": [a, b]}``
            or ``{"step": i, "arm": "left", "joint": "left_joint2"}``.
        margin: the threshold ``worst`` is compared against for a near miss (collision:
            ``CheckConfig.near_miss_distance``), 0 otherwise (the wire name of rotri-report/1).
        values: [T] per-step worst margin (NaN where the check does not apply), or None.
        details: extra numbers (per-group worst distances, errors in mm/deg, ...).
        advisory: a failed advisory check is reported but does not make a report infeasible.
        time_ms: time spent in the check.
    """

    name: str
    passed: bool
    worst: float | None
    unit: str
    where: dict = field(default_factory=dict)
    margin: float = 0.0
    values: np.ndarray | None = None
    details: dict = field(default_factory=dict)
    advisory: bool = False
    time_ms: float = 0.0

    @property
    def near_miss(self) -> bool:
        return bool(self.passed and self.worst is not None and self.margin > 0 and self.worst < self.margin)

    def to_dict(self, with_values: bool = True) -> dict:
        d = {"name": self.name, "passed": bool(self.passed), "worst": to_jsonable(self.worst),
             "unit": self.unit, "where": to_jsonable(self.where), "margin": float(self.margin)}
        if self.advisory:
            d["advisory"] = True
        if self.details:
            d["details"] = to_jsonable(self.details)
        if with_values and self.values is not None:
            d["values"] = to_jsonable(self.values)
        d["time_ms"] = round(float(self.time_ms), 4)
        return d

    @classmethod
    def from_dict(cls, d: dict, field_name: str = "check") -> CheckReport:
        try:
            values = d.get("values")
            vals = None if values is None else np.array([np.nan if v is None else v for v in values], float)
            return cls(name=str(d["name"]), passed=bool(d["passed"]),
                       worst=None if d.get("worst") is None else float(d["worst"]),
                       unit=str(d.get("unit", "")), where=dict(d.get("where") or {}),
                       margin=float(d.get("margin", 0.0)), values=vals,
                       details=dict(d.get("details") or {}), advisory=bool(d.get("advisory", False)),
                       time_ms=float(d.get("time_ms", 0.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidInput(field_name, f"not a rotri-report/1 check: {exc!r}") from None


@dataclass
class NearMiss:
    """A check that passed with less than its margin (a collision pass closer than 1 cm)."""

    name: str
    value: float
    margin: float
    where: dict

    def to_dict(self) -> dict:
        return {"name": self.name, "value": to_jsonable(self.value), "margin": float(self.margin),
                "where": to_jsonable(self.where)}


@dataclass
class FeasibilityReport:
    """All checks of one trajectory. ``feasible`` = every non-advisory check passed."""

    checks: list[CheckReport]
    near_misses: list[NearMiss] = field(default_factory=list)
    n_steps: int = 0
    n_configurations: int = 0
    time_ms: float = 0.0

    @property
    def feasible(self) -> bool:
        return all(c.passed for c in self.checks if not c.advisory)

    @property
    def failed(self) -> list[CheckReport]:
        """Non-advisory checks that failed."""
        return [c for c in self.checks if not c.passed and not c.advisory]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.checks)

    def check(self, name: str) -> CheckReport:
        for c in self.checks:
            if c.name == name:
                return c
        raise NotFound("check", name, self.names)

    def to_dict(self, with_values: bool = True) -> dict:
        return {"format": REPORT_FORMAT, "feasible": self.feasible,
                "checks": [c.to_dict(with_values) for c in self.checks],
                "near_misses": [n.to_dict() for n in self.near_misses],
                "n_steps": self.n_steps, "n_configurations": self.n_configurations,
                "time_ms": round(float(self.time_ms), 4)}

    @classmethod
    def from_dict(cls, d: dict) -> FeasibilityReport:
        if not isinstance(d, dict):
            raise InvalidInput("report", "expected an object")
        if d.get("format") != REPORT_FORMAT:
            raise FormatVersionError("format", REPORT_FORMAT, d.get("format"))
        checks = d.get("checks")
        if not isinstance(checks, list):
            raise InvalidInput("checks", "expected a list")
        cs = [CheckReport.from_dict(c, f"checks[{i}]") for i, c in enumerate(checks)]
        try:
            nm = [NearMiss(str(n["name"]), float("nan") if n.get("value") is None else float(n["value"]),
                           float(n.get("margin", 0.0)), dict(n.get("where") or {})) for n in d.get("near_misses", [])]
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidInput("near_misses", f"not a rotri-report/1 near-miss list: {exc!r}") from None
        rep = cls(cs, nm, int(d.get("n_steps", 0)), int(d.get("n_configurations", 0)), float(d.get("time_ms", 0.0)))
        if "feasible" in d and bool(d["feasible"]) != rep.feasible:
            raise InvalidInput("feasible", f"says {d['feasible']} but the checks say {rep.feasible}")
        return rep

    def summary(self) -> str:
        """A readable table: one row per check."""
        head = f"{'check':<18s} {'result':<10s} {'worst':>12s} {'unit':<6s} where"
        title = (f"feasibility: {'FEASIBLE' if self.feasible else 'INFEASIBLE'} "
                 f"({self.n_steps} steps, {self.n_configurations} configurations checked, {self.time_ms:.2f} ms)")
        lines = [title, head, "-" * len(head)]
        for c in self.checks:
            if c.passed:
                res = "near-miss" if c.near_miss else "ok"
            else:
                res = "advisory" if c.advisory else "FAIL"
            worst = "-" if c.worst is None else f"{c.worst:.6g}"
            where = ", ".join(f"{k}={'/'.join(map(str, v)) if isinstance(v, (list, tuple)) else v}"
                              for k, v in c.where.items())
            lines.append(f"{c.name:<18s} {res:<10s} {worst:>12s} {c.unit:<6s} {where}")
            groups = c.details.get("groups")
            if groups:
                for g, gd in groups.items():
                    w = gd.get("worst")
                    ws = "-" if w is None else f"{w:.6g}"
                    lines.append(f"  {g:<16s} {'':<10s} {ws:>12s} {c.unit:<6s} "
                                 f"{'/'.join(gd.get('pair') or [])}")
        for n in self.near_misses:
            lines.append(f"near miss: {n.name} {n.value:.4g} < {n.margin:g} at {n.where}")
        return "\n".join(lines)
