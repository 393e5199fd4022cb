"""Bimanual holds of a trajectory: which steps are a closed chain, and its grasp-time pose."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from rotri_exec.checks.config import CheckConfig
from rotri_exec.exceptions import InvalidInput
from rotri_exec.grasping.schedule import schedule_with

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Hold:
    """Both grippers hold the same object on steps ``first..last`` (inclusive).

    Attributes:
        T_lr0: [4, 4] right TCP in the left TCP frame at grasp time (kept fixed).
    """

    first: int
    last: int
    T_lr0: np.ndarray
    object: str | None = None

    @property
    def steps(self) -> range:
        return range(self.first, self.last + 1)

    def validate(self, T: int) -> None:
        if not (0 <= self.first <= self.last < T):
            raise InvalidInput("holds", f"hold steps must satisfy 0 <= first <= last < {T}. "
                               f"Got {self.first}..{self.last}")
        if np.shape(self.T_lr0) != (4, 4):
            raise InvalidInput("holds.T_lr0", f"expected a 4x4 matrix. Got shape {np.shape(self.T_lr0)}")


# The projection allows a touch in a slightly shorter window than the checker: the checker
# recomputes the window on every candidate, and a QP step that moves the grasp TCP by a few mm
# must not leave an allowed touch outside the checker's window.
APPROACH_SHRINK = 0.005  # [m]


def schedule_for(model, traj, scene, check_config=None, approach_shrink: float = 0.0):
    """The checks' grasp schedule of a trajectory, or None without a scene or the checks
    (``approach_shrink``: the allowed-touch window this much shorter than the checks')."""
    if scene is None:
        return None
    return schedule_with(model, traj, scene, check_config or CheckConfig(), approach_shrink=approach_shrink)


def holds_from_schedule(schedule) -> list[Hold]:
    """Runs where both arms hold the same object; T_lr0 = (L^-1 O)(R^-1 O)^-1 at grasp time.

    Each hold ends at the step after its run (``GraspSchedule.acting_end``: where a gripper lets
    go, after the motion into it), as the closure check measures it."""
    if schedule is None:
        return []
    out = []
    for first, last, phase, (il, ir) in schedule.intervals():
        if il >= 0 and il == ir:
            gl, gr = schedule.grasp[first, 0], schedule.grasp[first, 1]
            out.append(Hold(first, schedule.acting_end(last), gl @ np.linalg.inv(gr), schedule.names[il]))
    return out


def held_per_step(schedule, T: int):
    """[T] held-object dicts for the collision world (None without a schedule).

    Objects riding on a held object (the checks' carried objects) are listed under the
    extra key ``"carried"`` (``{name: (carrier, T_carrier_obj)}``), so that the proximity
    places them with their carrier instead of at their start pose; the objects the arms are
    about to grasp under ``"approach"`` (``{arm: name}``: the hand's touch of it is allowed).
    """
    if schedule is None:
        return None
    carried_at = getattr(schedule, "carried_at", None)
    out = []
    for t in range(T):
        h = dict(schedule.held_at(t))
        c = carried_at(t) if carried_at is not None else None
        if c:
            h["carried"] = c
        ap = schedule.approaching_at(t) if hasattr(schedule, "approaching_at") else None
        if ap:
            h["approach"] = ap
        out.append(h)
    return out
