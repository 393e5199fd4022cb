"""Recovery demonstrations: the expert misses a grasp on purpose, then opens, backs off and
grasps again.

The closed-loop failures of the shipped lift_tray policy (docs/results.md) are one kind: one
gripper closes a centimetre or two beside its grasp site, the other holds, and the policy
lifts with one arm or proposes nonsense -- its demonstrations never showed a missed grasp, so
the state after one is out of distribution (the DART perturbation of :mod:`.perturb` moves the
free-space waypoints only; every grasp there is exact). With a :class:`MissedGrasp`, a fraction
of the episodes draws one arm (or both) to miss; the first grasp segment in which a drawn arm
closes has that arm's target moved backwards along its approach axis (and a little sideways), so
that the gripper closes in front of its site and holds
nothing (the world's own grasp rule decides); the expert then records the recovery the policy
should learn: the arms that closed in that segment open again where they are, return to where
the grasp motion started, and the script's exact grasp is repeated before the script goes on.
The arms' positions in the recorded cloud and proprioception show the miss (the simulation's
grippers are binary, so the closed width does not).

The miss is drawn from the instance's seed with its own generator, so a dataset is reproducible
and independent of the DART draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.exceptions import ConfigError
from rotri_exec.spatial import quat_rotate
from rotri_exec.tasks.base import Segment
from rotri_exec.tasks.world import CLOSED_BELOW


@dataclass(frozen=True)
class MissedGrasp:
    """Attributes:
        rate: fraction of episodes whose first grasp misses (0: none; drawn per seed).
        back: (min, max) distance [m] the missing TCP stops short of its site, along the
            approach axis (the TCP's z): far enough that the hold rule
            (:mod:`rotri_exec.grasping.holds`) finds the part short of the pads (the recovery
            tests check it on lift_tray).
        lateral: the most [m] it is also moved along the TCP's x axis (uniform in +-lateral).
        both: probability that both arms miss (otherwise one arm, left or right alike).
    """

    rate: float = 0.0
    back: tuple[float, float] = (0.016, 0.035)
    lateral: float = 0.008
    both: float = 0.2

    def __post_init__(self):
        if not (np.isfinite(self.rate) and 0.0 <= self.rate <= 1.0):
            raise ConfigError(f"`rate` must be in [0, 1]. Got {self.rate}")
        lo, hi = self.back
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= hi):
            raise ConfigError(f"`back` must be (min, max) with 0 < min <= max [m]. Got {self.back}")
        if not (np.isfinite(self.lateral) and self.lateral >= 0.0):
            raise ConfigError(f"`lateral` must be finite and >= 0 [m]. Got {self.lateral}")
        if not (np.isfinite(self.both) and 0.0 <= self.both <= 1.0):
            raise ConfigError(f"`both` must be in [0, 1]. Got {self.both}")

    @property
    def active(self) -> bool:
        return self.rate > 0.0

    def as_dict(self) -> dict:
        return {"rate": self.rate, "back_m": list(self.back), "lateral_m": self.lateral, "both": self.both}

    def draw(self, seed: int) -> Miss | None:
        """The miss of the episode with task seed ``seed``, or None (no miss in this episode)."""
        rng = np.random.default_rng([int(seed), 0x0515])
        if not self.active or rng.random() >= self.rate:
            return None
        arms = np.ones(2, bool) if rng.random() < self.both else np.eye(2, dtype=bool)[int(rng.integers(2))]
        back = rng.uniform(*self.back, size=2)
        lateral = rng.uniform(-self.lateral, self.lateral, size=2)
        return Miss(arms, back, lateral)


@dataclass(frozen=True)
class Miss:
    """One episode's miss: which arms (left, right), how far short [m], how far sideways [m]."""

    arms: np.ndarray  # [2] bool
    back: np.ndarray  # [2]
    lateral: np.ndarray  # [2]

    def apply(self, target: np.ndarray, closing: np.ndarray) -> np.ndarray:
        """[2, 7] TCP targets of a grasp segment -> the missing ones moved in their own frame
        (only arms that close in this segment); the others unchanged."""
        t = np.array(target, float, copy=True)
        for a in np.flatnonzero(self.arms & closing):
            z = quat_rotate(t[a, 3:], np.array([0.0, 0.0, 1.0]))
            x = quat_rotate(t[a, 3:], np.array([1.0, 0.0, 0.0]))
            t[a, :3] += -self.back[a] * z + self.lateral[a] * x
        return t


def closing_arms(seg: Segment, gripper_before: np.ndarray) -> np.ndarray:
    """[2] bool: the arms whose gripper closes at the end of ``seg`` on a body it may touch
    (a grasp; ``seg.allow`` names the bodies), by the world's ``CLOSED_BELOW`` rule."""
    if not seg.allow:
        return np.zeros(2, bool)
    before = np.asarray(gripper_before, float) < CLOSED_BELOW
    after = np.asarray(seg.gripper, float) < CLOSED_BELOW
    return after & ~before


def recovery_segments(seg: Segment, start: np.ndarray, now: np.ndarray, closing: np.ndarray,
                      gripper_before: np.ndarray) -> list[Segment]:
    """After ``seg`` closed ``closing`` on nothing: open those grippers where they are, move
    back to the TCPs ``start`` where the grasp motion began, and repeat ``seg`` exactly."""
    opened = np.where(closing, np.asarray(gripper_before, float), np.asarray(seg.gripper, float))
    grip = (float(opened[0]), float(opened[1]))
    return [Segment("recover_open", np.array(now, float), grip),
            Segment("recover_retreat", np.array(start, float), grip, allow=seg.allow),
            seg]
