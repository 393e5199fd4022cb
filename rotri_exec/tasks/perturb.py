"""DART-style perturbed demonstrations: the expert's free-space waypoints, moved at random.

A scripted expert always stops at the same pre-grasp relative to the grasp, so a policy
trained on its demonstrations can predict the grasp as "the current TCP plus a fixed
offset" and never learn to read the object; in closed loop its own (slightly wrong)
pre-grasp then becomes a grasp that misses by more (Laskey et al., DART, 2017: inject
noise into the supervisor's rollouts so that the states a learned policy drifts into are
covered by corrective demonstrations). Here the noise goes into the *targets* of the
segments that are pure free-space approaches -- both grippers open before and after and
nothing held -- so the expert really stops at a perturbed waypoint (the recorded cloud,
wrist views, proprioception and RoTri all agree) and goes on from there to the exact grasp.
Grasps, releases and every motion while holding stay exact, so task success is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.spatial import normalize_quat, quat_exp, quat_mul
from rotri_exec.tasks.world import CLOSED_BELOW
from rotri_exec.validation import require


@dataclass(frozen=True)
class Perturbation:
    """Attributes:
        pos_std: standard deviation of each TCP's position offset, per axis [m].
        rot_std: standard deviation of each TCP's rotation offset, per axis of its rotation
            vector [rad] (applied in the world frame).
        clip: offsets are clipped at ``clip`` standard deviations per axis.
    """

    pos_std: float = 0.0
    rot_std: float = 0.0
    clip: float = 2.0

    def __post_init__(self):
        require(self, positive=("clip",), non_negative=("pos_std", "rot_std"))

    @property
    def active(self) -> bool:
        return self.pos_std > 0 or self.rot_std > 0

    def as_dict(self) -> dict:
        return {"pos_std_m": self.pos_std, "rot_std_rad": self.rot_std, "clip_std": self.clip}

    def offsets(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(position offsets [2, 3] m, rotation vectors [2, 3] rad), one per arm (left, right)."""
        dp = np.clip(rng.normal(size=(2, 3)), -self.clip, self.clip) * self.pos_std
        dw = np.clip(rng.normal(size=(2, 3)), -self.clip, self.clip) * self.rot_std
        return dp, dw

    def apply(self, target: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """[2, 7] TCP targets moved by one draw of :meth:`offsets` (rotation pre-multiplied)."""
        t = np.array(target, float, copy=True)
        dp, dw = self.offsets(rng)
        t[:, :3] += dp
        t[:, 3:] = normalize_quat(quat_mul(quat_exp(dw), t[:, 3:]))
        return t


def is_free_approach(seg, gripper_before: np.ndarray, holding: bool) -> bool:
    """True for a segment the perturbation may move: no scripted path, both grippers open
    before and after it, and no body held by either arm."""
    before_open = not np.any(np.asarray(gripper_before, float) < CLOSED_BELOW)  # the world's rule
    after_open = not np.any(np.asarray(seg.gripper, float) < CLOSED_BELOW)
    return seg.path is None and not holding and before_open and after_open


def perturbation_rng(seed: int) -> np.random.Generator:
    """The perturbation's own generator for a task seed (independent of the task's draws)."""
    return np.random.default_rng([int(seed), 0xDA27])
