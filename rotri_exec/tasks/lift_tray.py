"""``lift_tray`` (synchronous): both grippers take the tray's handles and lift it level.

The tray is a plate with a handle bar at each end (left arm's end at +y). An item rides
on the plate; it falls off if the tray tilts beyond the world's tilt limit (10 deg). The
bimanual hold is a closed chain: it breaks if the TCPs' relative pose drifts.
Success: the tray is >= 15 cm above its start, tilted <= 10 deg, held by both grippers,
and the item is still on it.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.spatial import pose_mul
from rotri_exec.tasks.base import (DOWN, Body, Coordination, GraspSite, Part, Segment, SuccessResult, Task,
                                   TaskInstance, box, pose, yaw_quat)
from rotri_exec.tasks.world import tilt

LIFT_MIN = 0.15  # [m]
HANDLE = (0.08, 0.015, 0.04)  # [m] handle bar size (x, y, z)
GRASP_ABOVE_PLATE = 0.02  # [m] TCP height above the plate top at the grasp
PREGRASP = 0.10  # [m] TCP clearance above the grasp before descending


class LiftTray(Task):
    name = "lift_tray"
    coordination = Coordination.SYNCHRONOUS
    phrasings = ("lift the tray with both hands", "pick up the tray and keep it level",
                 "raise the tray without spilling the item", "use both arms to lift the tray")
    primary = ("tray", "item")

    def sample(self, seed: int) -> TaskInstance:
        rng = self.rng(seed)
        sx, sy, sz = rng.uniform(0.14, 0.18), rng.uniform(0.34, 0.40), 0.015
        xyz = (rng.uniform(0.40, 0.48), rng.uniform(-0.03, 0.03), 0.5 * sz)
        yaw = rng.uniform(-0.15, 0.15)
        hy = 0.5 * sy - 0.5 * HANDLE[1] - 0.005
        hz = 0.5 * sz + 0.5 * HANDLE[2]
        grasp_q = DOWN  # body frame: TCP pointing down, fingers closing along the body's y
        z_tcp = 0.5 * sz + GRASP_ABOVE_PLATE
        tray = Body(
            "tray",
            parts=(Part("tray", box(sx, sy, sz), color=(0.55, 0.35, 0.2)),
                   Part("tray_handle_left", box(*HANDLE), pose((0.0, hy, hz)), (0.3, 0.2, 0.1)),
                   Part("tray_handle_right", box(*HANDLE), pose((0.0, -hy, hz)), (0.3, 0.2, 0.1))),
            pose=pose(xyz, yaw_quat(yaw)),
            sites=(GraspSite("handle_left", pose((0.0, hy, z_tcp), grasp_q)),
                   GraspSite("handle_right", pose((0.0, -hy, z_tcp), grasp_q))),
            support=(np.array([0.0, 0.0, 0.5 * sz]), 0.5 * sx, hy - 0.01),
            bottom=0.5 * sz,
        )
        a = rng.uniform(0.035, 0.05)
        ix, iy = rng.uniform(-0.03, 0.03), rng.uniform(-0.06, 0.06)
        item_local = pose((ix, iy, 0.5 * sz + 0.5 * a), yaw_quat(rng.uniform(-0.5, 0.5)))
        item = Body("item", (Part("item", box(a, a, a), color=(0.1, 0.5, 0.9)),),
                    pose_mul(tray.pose, item_local), bottom=0.5 * a)
        return TaskInstance(self.name, seed, {"tray": tray, "item": item}, self.instruction(rng),
                            {"lift": float(rng.uniform(0.18, 0.22)), "size": [sx, sy, sz], "item_size": a})

    def expert(self, inst: TaskInstance, world):
        tray = world.bodies["tray"]
        grasp = np.stack([tray.site_pose("handle_left"), tray.site_pose("handle_right")])
        up = np.array([0.0, 0.0, 1.0, 0, 0, 0, 0])
        yield Segment("pregrasp", grasp + PREGRASP * up, (1.0, 1.0))
        yield Segment("grasp", grasp, (0.0, 0.0), allow=("tray",))
        yield Segment("lift", grasp + inst.params["lift"] * up, (0.0, 0.0), allow=("tray",))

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

