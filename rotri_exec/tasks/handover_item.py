"""``handover_item`` (asynchronous): the left arm picks an item and hands it to the right.

The item is a bar standing on the left half of the table. The left gripper takes its
top from above and lifts it to a handover pose in the middle; the right gripper takes
its lower part from the side (fingers closing horizontally); the left releases and
retreats; the right carries the item away. While both hold it the chain is closed
(the hold breaks if the TCPs' relative pose drifts).
Success: the right gripper alone holds the item, whose centre is >= 20 cm above the table.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.spatial import matrix_to_quat, pose_mul, quat_rotate
from rotri_exec.tasks.base import (
    DOWN,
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
from rotri_exec.tasks.world import REST_GAP

HEIGHT_MIN = 0.20  # [m] item centre above the table at the end
TOP_GRASP_DEPTH = 0.035  # [m] left TCP below the item's top
SIDE_GRASP_HEIGHT = 0.045  # [m] right TCP above the item's bottom
# right TCP in the item frame: approaching along +y, fingers closing along the item's x, TCP x up
SIDE_Q = matrix_to_quat(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))


class HandoverItem(Task):
    name = "handover_item"
    coordination = Coordination.ASYNCHRONOUS
    phrasings = ("hand the item over from the left hand to the right hand",
                 "pick up the item with the left arm and pass it to the right arm",
                 "give the bar to the right gripper", "transfer the item between the arms")
    primary = ("item",)
    decision_budget = 20  # nine keyposes

    def sample(self, seed: int) -> TaskInstance:
        rng = self.rng(seed)
        w, h = rng.uniform(0.03, 0.045), rng.uniform(0.15, 0.18)
        xyz = (rng.uniform(0.38, 0.48), rng.uniform(0.12, 0.22), 0.5 * h + REST_GAP)
        yaw = rng.uniform(-0.3, 0.3)
        item = Body("item", (Part("item", box(w, w, h), color=(0.9, 0.3, 0.1)),), pose(xyz, yaw_quat(yaw)),
                    sites=(GraspSite("top", pose((0.0, 0.0, 0.5 * h - TOP_GRASP_DEPTH), DOWN)),
                           GraspSite("side", pose((0.0, 0.0, -0.5 * h + SIDE_GRASP_HEIGHT), SIDE_Q))),
                    bottom=0.5 * h)
        handover = [rng.uniform(0.42, 0.48), rng.uniform(0.02, 0.06), rng.uniform(0.30, 0.34)]
        final = [rng.uniform(0.38, 0.46), rng.uniform(-0.16, -0.10), rng.uniform(-0.02, 0.02)]  # z: offset
        return TaskInstance(self.name, seed, {"item": item}, self.instruction(rng),
                            {"handover": handover, "final": final, "size": [w, w, h]})

    def expert(self, inst: TaskInstance, world):
        item = world.bodies["item"]
        up = np.array([0.0, 0.0, 1.0, 0, 0, 0, 0])
        home = world.tcp.copy()
        top = item.site_pose("top")
        yield Segment("left_pregrasp", np.stack([top + 0.10 * up, home[1]]), (1.0, 1.0))
        yield Segment("left_grasp", np.stack([top, home[1]]), (0.0, 1.0), allow=("item",))
        # handover pose: item upright with yaw 0; the left TCP holds its top
        left_ho = pose(inst.params["handover"], DOWN)
        yield Segment("left_lift", np.stack([top + 0.06 * up, home[1]]), (0.0, 1.0))
        yield Segment("left_to_handover", np.stack([left_ho, home[1]]), (0.0, 1.0))
        item_ho = world.bodies["item"].pose
        side = pose_mul(item_ho, inst.bodies["item"].sites[1].offset)
        back = side.copy()
        back[:3] -= 0.10 * _axis(side, 2)
        yield Segment("right_prehandover", np.stack([left_ho, back]), (0.0, 1.0))
        yield Segment("right_grasp", np.stack([left_ho, side]), (0.0, 0.0), allow=("item",))
        yield Segment("left_release", world.tcp.copy(), (1.0, 0.0))
        retreat = left_ho + 0.06 * up
        yield Segment("left_retreat", np.stack([retreat, side]), (1.0, 0.0), allow=("item",))
        fin = side.copy()
        fx, fy, fdz = inst.params["final"]
        fin[:3] = (fx, fy, side[2] + fdz)  # away from the left gripper, at about the same height
        yield Segment("right_carry", np.stack([world.tcp[0], fin]), (1.0, 0.0))

    def success(self, world) -> SuccessResult:
        item = world.bodies["item"]
        hs = world.holders("item")
        if hs != ("right",):
            return SuccessResult(False, f"item held by {hs or 'nobody'} (expected the right gripper alone)")
        z = item.pose[2] - world.table_z
        if z < HEIGHT_MIN:
            return SuccessResult(False, f"item at {100 * z:.1f} cm < {100 * HEIGHT_MIN:.0f} cm")
        return SuccessResult(True, f"right gripper holds the item at {100 * z:.1f} cm")


def _axis(p: np.ndarray, k: int) -> np.ndarray:
    """World direction of axis k of a pose's frame."""
    return quat_rotate(p[3:], np.eye(3)[k])
