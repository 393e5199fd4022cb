"""``lift_tray`` (synchronous): both grippers pinch the tray's ends and lift it level.

The tray is one plate lying on a stand (so that the lower fingers clear the table); the
left arm takes its +y end, the right arm its -y end, each from the side with the
fingers closing vertically across the plate. An item rides on the plate; it falls off
if the tray tilts beyond the world's tilt limit (10 deg). The bimanual hold is a closed
chain: it breaks if the TCPs' relative pose drifts.
Success: the tray is >= 15 cm above its start, tilted <= 10 deg, held by both grippers,
and the item is still on it.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.spatial import matrix_to_quat, pose_mul, quat_rotate
from rotri_exec.tasks.base import (
    Body,
    Coordination,
    GraspSite,
    Part,
    Segment,
    SuccessResult,
    Task,
    TaskInstance,
    box,
    pose,
    yaw_quat,
)
from rotri_exec.tasks.world import REST_GAP, tilt

LIFT_MIN = 0.15  # [m]
INSERT = 0.022  # [m] TCP inside the plate's end at the grasp
PREGRASP = 0.08  # [m] TCP back from the grasp along its approach axis before moving in
STAND = (0.10, 0.12, 0.07)  # [m] stand under the tray's centre
# TCP in the tray frame: approach along -y (left) / +y (right), fingers closing along z, TCP x along x
LEFT_Q = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
RIGHT_Q = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]))


class LiftTray(Task):
    name = "lift_tray"
    coordination = Coordination.SYNCHRONOUS
    phrasings = ("lift the tray with both hands", "pick up the tray and keep it level",
                 "raise the tray without spilling the item", "use both arms to lift the tray")
    primary = ("tray", "item")

    def sample(self, seed: int) -> TaskInstance:
        rng = self.rng(seed)
        sx, sy, sz = rng.uniform(0.14, 0.18), rng.uniform(0.30, 0.36), rng.uniform(0.015, 0.025)
        x, y, yaw = rng.uniform(0.40, 0.48), rng.uniform(-0.03, 0.03), rng.uniform(-0.12, 0.12)
        stand = Body("stand", (Part("stand", box(*STAND), color=(0.35, 0.35, 0.4)),),
                     pose((x, y, 0.5 * STAND[2] + REST_GAP), yaw_quat(yaw)), movable=False,
                     support=(np.array([0.0, 0.0, 0.5 * STAND[2]]), 0.5 * STAND[0], 0.5 * STAND[1]),
                     bottom=0.5 * STAND[2])
        ty = 0.5 * sy - INSERT
        tray = Body(
            "tray", (Part("tray", box(sx, sy, sz), color=(0.55, 0.35, 0.2)),),
            pose((x, y, STAND[2] + 2 * REST_GAP + 0.5 * sz), yaw_quat(yaw)),
            sites=(GraspSite("end_left", pose((0.0, ty, 0.0), LEFT_Q)),
                   GraspSite("end_right", pose((0.0, -ty, 0.0), RIGHT_Q))),
            support=(np.array([0.0, 0.0, 0.5 * sz]), 0.5 * sx, 0.5 * sy - INSERT - 0.01),
            bottom=0.5 * sz)
        a = rng.uniform(0.035, 0.05)
        local = pose((rng.uniform(-0.03, 0.03), rng.uniform(-0.05, 0.05), 0.5 * sz + REST_GAP + 0.5 * a),
                     yaw_quat(rng.uniform(-0.5, 0.5)))
        item = Body("item", (Part("item", box(a, a, a), color=(0.1, 0.5, 0.9)),), pose_mul(tray.pose, local),
                    bottom=0.5 * a)
        return TaskInstance(self.name, seed, {"stand": stand, "tray": tray, "item": item}, self.instruction(rng),
                            {"lift": float(rng.uniform(0.18, 0.22)), "size": [sx, sy, sz], "item_size": a})

    def expert(self, inst: TaskInstance, world):
        tray = world.bodies["tray"]
        grasp = np.stack([tray.site_pose("end_left"), tray.site_pose("end_right")])
        back = grasp.copy()
        for a in range(2):
            back[a, :3] -= PREGRASP * quat_rotate(grasp[a, 3:], np.array([0.0, 0.0, 1.0]))
        up = np.array([0.0, 0.0, 1.0, 0, 0, 0, 0])
        yield Segment("pregrasp", back, (1.0, 1.0))
        yield Segment("grasp", grasp, (0.0, 0.0), allow=("tray",))
        yield Segment("lift", grasp + inst.params["lift"] * up, (0.0, 0.0))

    def success(self, world) -> SuccessResult:
        tray = world.bodies["tray"]
        dz = tray.pose[2] - world.initial["tray"][2]
        if set(world.holders("tray")) != {"left", "right"}:
            return SuccessResult(False, f"tray held by {world.holders('tray') or 'nobody'}")
        if dz < LIFT_MIN:
            return SuccessResult(False, f"tray lifted {100 * dz:.1f} cm < {100 * LIFT_MIN:.0f} cm")
        if tilt(tray.pose[3:]) > world.cfg.tilt_limit:
            return SuccessResult(False, f"tray tilted {np.rad2deg(tilt(tray.pose[3:])):.1f} deg")
        if world.riders.get("item", (None,))[0] != "tray":
            return SuccessResult(False, "the item fell off the tray")
        return SuccessResult(True, f"tray lifted {100 * dz:.1f} cm, level, item on it")
