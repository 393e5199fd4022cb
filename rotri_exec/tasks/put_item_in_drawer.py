"""``put_item_in_drawer`` (asynchronous): one arm pulls a drawer open, the other puts an item in.

A cabinet (static: top, sides, back) holds a drawer (floor, four walls, a tab handle on
its front). The drawer slides along the cabinet's x axis (towards the robots) by at
most ``TRAVEL``; a hold on the handle that pulls it off its rail (more than 1 cm across,
0.1 rad of rotation) breaks. The right arm pulls the drawer open; the left arm picks the
item from the table, lowers it into the drawer's open part and releases it: the item
then lies on the drawer's floor and rides with it.
Success: the drawer is open by >= 12 cm, the item lies in it, the left gripper is empty.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.spatial import matrix_to_quat, pose_inv, pose_mul, quat_rotate
from rotri_exec.tasks import fastpose as fp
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
from rotri_exec.tasks.physics import BodyPhysics, Slide
from rotri_exec.tasks.world import REST_GAP

DX, WY, H, WALL = 0.18, 0.18, 0.10, 0.01  # [m] drawer outer depth, width, height, wall thickness
TRAVEL = 0.15  # [m] rail travel
OPEN_MIN = 0.12  # [m]
TAB = (0.035, 0.08, 0.015)  # [m] handle tab
TAB_Z = 0.075  # [m] tab height above the table
GAP = 0.004  # [m] clearance between drawer and cabinet
# right TCP in the drawer frame: approaching along +x, fingers closing vertically, TCP x along y
PULL_Q = matrix_to_quat(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
GRASP_DEPTH = 0.02  # [m] left TCP below the item's top
WOOD, DARK = (0.6, 0.45, 0.3), (0.45, 0.32, 0.2)


def _drawer_parts():
    z = 0.5 * H - 0.5 * WALL  # wall centres above the floor's centre
    return (Part("drawer", box(DX, WY, WALL), color=WOOD),
            Part("drawer_front", box(WALL, WY, H), pose((-0.5 * DX + 0.5 * WALL, 0.0, z)), DARK),
            Part("drawer_back", box(WALL, WY, H), pose((0.5 * DX - 0.5 * WALL, 0.0, z)), WOOD),
            Part("drawer_side_left", box(DX - 2 * WALL, WALL, H), pose((0.0, 0.5 * WY - 0.5 * WALL, z)), WOOD),
            Part("drawer_side_right", box(DX - 2 * WALL, WALL, H), pose((0.0, -0.5 * WY + 0.5 * WALL, z)), WOOD),
            Part("drawer_handle", box(*TAB), pose((-0.5 * DX - REST_GAP - 0.5 * TAB[0], 0.0,
                                                   TAB_Z - REST_GAP - 0.5 * WALL)), (0.15, 0.15, 0.15)))


def _cabinet_parts():
    top_z = REST_GAP + H + GAP + 0.0075
    side_h = H + 2 * GAP + 0.015
    # front edges 2 mm behind the closed drawer's front face, so that the fingers clear them
    L = DX + GAP + 0.01 - 0.002
    cx = 0.5 * DX + GAP + 0.01 - 0.5 * L
    return (Part("cabinet", box(L, WY + 2 * GAP + 0.02, 0.015), pose((cx, 0.0, top_z)), (0.8, 0.8, 0.75)),
            Part("cabinet_side_left", box(L, 0.01, side_h), pose((cx, 0.5 * WY + GAP + 0.005, 0.5 * side_h + REST_GAP)),
                 (0.8, 0.8, 0.75)),
            Part("cabinet_side_right", box(L, 0.01, side_h),
                 pose((cx, -0.5 * WY - GAP - 0.005, 0.5 * side_h + REST_GAP)), (0.8, 0.8, 0.75)),
            Part("cabinet_back", box(0.01, WY + 2 * GAP + 0.02, side_h), pose((0.5 * DX + GAP + 0.005, 0.0,
                                                                                0.5 * side_h + REST_GAP)),
                 (0.8, 0.8, 0.75)))


class PutItemInDrawer(Task):
    name = "put_item_in_drawer"
    coordination = Coordination.ASYNCHRONOUS
    phrasings = ("put the item in the drawer", "open the drawer and place the cube inside",
                 "pull the drawer out and drop the item into it", "store the item in the drawer")
    primary = ("item", "drawer")
    decision_budget = 20  # ten keyposes

    def sample(self, seed: int) -> TaskInstance:
        rng = self.rng(seed)
        xc, yc, yaw = rng.uniform(0.62, 0.66), rng.uniform(-0.10, -0.04), rng.uniform(-0.08, 0.08)
        q = yaw_quat(yaw)
        cab = Body("cabinet", _cabinet_parts(), pose((xc, yc, 0.0), q), movable=False)
        drawer = Body("drawer", _drawer_parts(), pose((xc, yc, REST_GAP + 0.5 * WALL), q),
                      sites=(GraspSite("handle", pose((-0.5 * DX - REST_GAP - 0.5 * TAB[0] + 0.004, 0.0,
                                                       TAB_Z - REST_GAP - 0.5 * WALL), PULL_Q)),),
                      support=(np.array([0.0, 0.0, 0.5 * WALL]), 0.5 * DX - WALL - 0.005, 0.5 * WY - WALL - 0.005),
                      bottom=0.5 * WALL)
        a = rng.uniform(0.035, 0.045)
        item = Body("item", (Part("item", box(a, a, a), color=(0.2, 0.4, 0.95)),),
                    pose((rng.uniform(0.36, 0.46), rng.uniform(0.12, 0.24), 0.5 * a + REST_GAP),
                         yaw_quat(rng.uniform(-0.4, 0.4))),
                    sites=(GraspSite("top", pose((0.0, 0.0, 0.5 * a - GRASP_DEPTH), DOWN)),), bottom=0.5 * a)
        return TaskInstance(self.name, seed, {"cabinet": cab, "drawer": drawer, "item": item}, self.instruction(rng),
                            {"travel": float(rng.uniform(0.14, TRAVEL)), "item_size": a, "closed": drawer.pose.tolist()})

    def expert(self, inst: TaskInstance, world):
        drawer, item = world.bodies["drawer"], world.bodies["item"]
        rail = quat_rotate(drawer.pose[3:], np.array([1.0, 0.0, 0.0]))
        up = np.array([0.0, 0.0, 1.0, 0, 0, 0, 0])
        home = world.tcp.copy()
        handle = drawer.site_pose("handle")
        back = handle.copy()
        back[:3] -= 0.08 * rail
        yield Segment("right_prepull", np.stack([home[0], back]), (1.0, 1.0))
        yield Segment("right_grasp_handle", np.stack([home[0], handle]), (1.0, 0.0), allow=("drawer",))
        pulled = handle.copy()
        pulled[:3] -= inst.params["travel"] * rail
        yield Segment("right_pull", np.stack([home[0], pulled]), (1.0, 0.0))
        top = item.site_pose("top")
        yield Segment("left_pregrasp", np.stack([top + 0.10 * up, pulled]), (1.0, 0.0))
        yield Segment("left_grasp", np.stack([top, pulled]), (0.0, 0.0), allow=("item",))
        a = inst.params["item_size"]
        d = world.bodies["drawer"]
        # the open part of the drawer: between its front wall and the cabinet's front edge
        open_len = inst.params["travel"] - WALL - 0.01
        centre_local = np.array([-0.5 * DX + WALL + 0.5 * open_len, 0.0, 0.0])
        spot = pose_mul(d.pose, np.concatenate([centre_local, [0, 0, 0, 1]]))
        floor_top = spot[2] + 0.5 * WALL
        place = top.copy()
        place[:2] = spot[:2]
        place[2] = floor_top + 0.005 + a - GRASP_DEPTH
        carry_z = REST_GAP + H + 0.05 + a - GRASP_DEPTH
        lifted = top.copy()
        lifted[2] = carry_z
        over = place.copy()
        over[2] = carry_z
        yield Segment("left_lift", np.stack([lifted, pulled]), (0.0, 0.0))
        yield Segment("left_over_drawer", np.stack([over, pulled]), (0.0, 0.0))
        yield Segment("left_lower", np.stack([place, pulled]), (0.0, 0.0), allow=("drawer",))
        yield Segment("left_release", world.tcp.copy(), (1.0, 0.0))
        yield Segment("left_retreat", np.stack([over, pulled]), (1.0, 0.0), allow=("item",))
        yield Segment("right_release", world.tcp.copy(), (1.0, 1.0))
        away = pulled.copy()
        away[:3] -= 0.06 * rail
        yield Segment("right_retreat", np.stack([world.tcp[0], away]), (1.0, 1.0), allow=("drawer",))

    def physics(self, inst: TaskInstance) -> dict:
        # the drawer runs on its rail: out towards the robots (its -x) by at most TRAVEL
        return {"drawer": BodyPhysics(Slide((1.0, 0.0, 0.0), (-TRAVEL, 0.0), damping=2.0))}

    def constrain(self, world, body, proposed):
        if body.name != "drawer":
            return proposed
        closed = world.initial["drawer"]
        local = fp.prel(closed, proposed)
        if (abs(local[1]) > 0.01 or abs(local[2]) > 0.01 or fp.angle(local[3:], (0.0, 0.0, 0.0, 1.0)) > 0.1
                or local[0] > 0.01 or local[0] < -TRAVEL - 0.01):
            return None
        x = float(np.clip(local[0], -TRAVEL, 0.0))
        return fp.pmul(closed, np.array([x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))

    def success(self, world) -> SuccessResult:
        local = pose_mul(pose_inv(world.initial["drawer"]), world.bodies["drawer"].pose)
        opened = -float(local[0])
        if opened < OPEN_MIN:
            return SuccessResult(False, f"drawer open by {100 * opened:.1f} cm < {100 * OPEN_MIN:.0f} cm")
        if world.riders.get("item", (None,))[0] != "drawer":
            return SuccessResult(False, "the item is not in the drawer")
        if world.held_by("left") is not None:
            return SuccessResult(False, "the left gripper still holds something")
        return SuccessResult(True, f"drawer open by {100 * opened:.1f} cm with the item inside")
