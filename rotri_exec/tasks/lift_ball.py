"""``lift_ball`` (synchronous): both grippers squeeze a ball from opposite sides and lift it.

The TCPs approach the ball horizontally along the world y axis (left from +y, right from
-y) until the fingertips press ``SQUEEZE`` into its surface, then the grippers close:
the ball is held while both grippers are closed, the TCPs face each other through the
ball's centre, and the TCP gap stays within ``[g0 - SQUEEZE_TOL, g0 + SLIP_TOL]`` of the
contact gap ``g0 = 2 (r + fingertip)``. Growing beyond it (slip) or shrinking into it
(the ball squirts out) drops the ball. Success: the ball is held >= 15 cm above its start.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.spatial import matrix_to_quat, quat_rotate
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

FINGERTIP = 0.008  # [m] fingertip beyond the TCP along the tool axis
SQUEEZE = 0.002  # [m] each fingertip presses this far into the ball
SLIP_TOL = 0.004  # [m] gap growth beyond the contact gap that drops the ball
SQUEEZE_TOL = 0.010  # [m] gap shrinkage below the contact gap that drops the ball
ALIGN_TOL = 0.01  # [m] TCP axis distance from the ball centre for a hold
LIFT_MIN = 0.15  # [m]
APPROACH = 0.08  # [m]
LEFT_Q = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
RIGHT_Q = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]))


def tcp_gap(tcp: np.ndarray) -> float:
    return float(np.linalg.norm(tcp[0, :3] - tcp[1, :3]))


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

    def on_step(self, world, tcp, gripper) -> None:
        ball = world.bodies["ball"]
        r = ball.parts[0].shape.size[0]
        g0 = 2.0 * (r + FINGERTIP)
        gap = tcp_gap(tcp)
        closed = bool(np.all(gripper < 0.5))
        if len(world.holders("ball")) < 2:
            if not closed or world.holders("ball"):
                return
            axis = tcp[1, :3] - tcp[0, :3]
            u = axis / max(np.linalg.norm(axis), 1e-12)
            rel = ball.pose[:3] - tcp[0, :3]
            off = rel - (rel @ u) * u
            facing = quat_rotate(tcp[0, 3:], np.array([0.0, 0.0, 1.0])) @ u > np.cos(0.3)
            if g0 - SQUEEZE_TOL <= gap <= g0 + SLIP_TOL and np.linalg.norm(off) <= ALIGN_TOL and facing:
                world.attach("left", "ball", site=f"squeeze, gap {1e3 * gap:.1f} mm (contact {1e3 * g0:.1f} mm)")
                world.attach("right", "ball", site="squeeze")
            return
        if gap > g0 + SLIP_TOL or gap < g0 - SQUEEZE_TOL:
            why = "slipped" if gap > g0 + SLIP_TOL else "squeezed out"
            world.break_hold("ball", f"{why}: gap {1e3 * gap:.1f} mm, contact {1e3 * g0:.1f} mm")

    def success(self, world) -> SuccessResult:
        if len(world.holders("ball")) != 2:
            return SuccessResult(False, "the ball is not held between the grippers")
        dz = world.bodies["ball"].pose[2] - world.initial["ball"][2]
        if dz < LIFT_MIN:
            return SuccessResult(False, f"ball lifted {100 * dz:.1f} cm < {100 * LIFT_MIN:.0f} cm")
        return SuccessResult(True, f"ball squeezed and lifted {100 * dz:.1f} cm")
