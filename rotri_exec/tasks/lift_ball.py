"""``lift_ball`` (synchronous): both grippers squeeze a ball from opposite sides and lift it.

The TCPs approach the ball horizontally along the world y axis (left from +y, right from
-y) with closed grippers until the fingertips press ``SQUEEZE`` into its surface: the two
hands squeeze it (the hold rule of :mod:`rotri_exec.grasping.holds`, the same for the world and
the executor's checks), and it drops when they part or squeeze it out. Success: the ball is held
by both hands >= 15 cm above its start.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.grasping.holds import FINGERTIP
from rotri_exec.spatial import matrix_to_quat
from rotri_exec.tasks.base import (
    Body,
    Coordination,
    Part,
    Segment,
    SuccessResult,
    Task,
    TaskInstance,
    pose,
    sphere,
)
from rotri_exec.tasks.world import REST_GAP

SQUEEZE = 0.002  # [m] each fingertip presses this far into the ball
LIFT_MIN = 0.15  # [m]
APPROACH = 0.08  # [m]
LEFT_Q = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
RIGHT_Q = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]))


class LiftBall(Task):
    name = "lift_ball"
    coordination = Coordination.SYNCHRONOUS
    phrasings = ("lift the ball with both hands", "squeeze the ball between the grippers and raise it",
                 "pick up the ball using both arms", "hold the ball from both sides and lift it")
    primary = ("ball",)

    def sample(self, seed: int) -> TaskInstance:
        rng = self.rng(seed)
        r = rng.uniform(0.07, 0.085)
        xyz = (rng.uniform(0.40, 0.48), rng.uniform(-0.03, 0.03), r + REST_GAP)
        ball = Body("ball", (Part("ball", sphere(r), color=(0.9, 0.75, 0.1)),), pose(xyz), bottom=r)
        return TaskInstance(self.name, seed, {"ball": ball}, self.instruction(rng),
                            {"radius": r, "lift": float(rng.uniform(0.17, 0.21))})

    def expert(self, inst: TaskInstance, world):
        c = world.bodies["ball"].pose[:3]
        d = inst.params["radius"] + FINGERTIP - SQUEEZE
        squeeze = np.stack([pose(c + [0.0, d, 0.0], LEFT_Q), pose(c - [0.0, d, 0.0], RIGHT_Q)])
        back = squeeze.copy()
        back[0, 1] += APPROACH
        back[1, 1] -= APPROACH
        up = np.array([0.0, 0.0, inst.params["lift"], 0, 0, 0, 0])
        yield Segment("approach", back, (1.0, 1.0))
        yield Segment("squeeze", squeeze, (0.0, 0.0), allow=("ball",))
        yield Segment("lift", squeeze + up, (0.0, 0.0))

    def success(self, world) -> SuccessResult:
        if len(world.holders("ball")) != 2:
            return SuccessResult(False, "the ball is not held between the grippers")
        dz = world.bodies["ball"].pose[2] - world.initial["ball"][2]
        if dz < LIFT_MIN:
            return SuccessResult(False, f"ball lifted {100 * dz:.1f} cm < {100 * LIFT_MIN:.0f} cm")
        return SuccessResult(True, f"ball squeezed and lifted {100 * dz:.1f} cm")
