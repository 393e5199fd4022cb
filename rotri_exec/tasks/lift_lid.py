"""``lift_lid`` (asynchronous, in the spirit of pick_plate): one arm holds, the other grasps.

A jar stands on the table with a tight lid. The lid sticks: lifting it while nobody
holds the jar lifts the jar with it, which slips out and falls once it is more than
``SLIP_HEIGHT`` up. So the left arm must first hold the jar (a side grasp, fingers
closing horizontally), then the right arm takes the lid from above and lifts it off.
Success: the lid is held by the right gripper >= 10 cm above its start, the jar stands
where it was (within 1 cm, upright) and never fell.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.spatial import matrix_to_quat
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
    cylinder,
    pose,
    yaw_quat,
)
from rotri_exec.tasks.physics import Adhesion
from rotri_exec.tasks.world import REST_GAP, tilt

LID_H = 0.025  # [m]
SLIP_HEIGHT = 0.03  # [m] a jar lifted by its lid falls beyond this
OPEN_MIN = 0.10  # [m]
LID_STICK = 15.0  # [N] adhesion of the tight lid to the jar (physics)
# left TCP in the jar frame: approaching along -y, fingers closing along x, TCP x down
SIDE_Q = matrix_to_quat(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]]))


class LiftLid(Task):
    name = "lift_lid"
    coordination = Coordination.ASYNCHRONOUS
    phrasings = ("take the lid off the jar", "hold the jar and lift its lid",
                 "open the jar: steady it with one hand and pull the lid with the other", "remove the lid")
    primary = ("lid", "jar")

    def sample(self, seed: int) -> TaskInstance:
        rng = self.rng(seed)
        r, h = rng.uniform(0.025, 0.032), rng.uniform(0.12, 0.14)
        x, y = rng.uniform(0.40, 0.48), rng.uniform(-0.04, 0.04)
        yaw = rng.uniform(-0.3, 0.3)  # the jar is round: yaw only turns the grasp sites
        jar = Body("jar", (Part("jar", cylinder(r, h), color=(0.3, 0.7, 0.9)),), pose((x, y, 0.5 * h + REST_GAP),
                                                                                    yaw_quat(yaw)),
                   sites=(GraspSite("side", pose((0.0, 0.0, 0.0), SIDE_Q)),), bottom=0.5 * h)
        lid = Body("lid", (Part("lid", cylinder(r + 0.004, LID_H), color=(0.8, 0.2, 0.2)),),
                   pose((x, y, h + 2 * REST_GAP + 0.5 * LID_H), yaw_quat(yaw)),
                   sites=(GraspSite("top", pose((0.0, 0.0, 0.0), DOWN)),), bottom=0.5 * LID_H)
        return TaskInstance(self.name, seed, {"jar": jar, "lid": lid}, self.instruction(rng),
                            {"lift": float(rng.uniform(0.12, 0.16)), "radius": r, "height": h})

    def expert(self, inst: TaskInstance, world):
        jar, lid = world.bodies["jar"], world.bodies["lid"]
        home = world.tcp.copy()
        side = jar.site_pose("side")
        back = side.copy()
        back[:3] -= 0.08 * fp.qrot(side[3:], (0.0, 0.0, 1.0))
        yield Segment("left_approach", np.stack([back, home[1]]), (1.0, 1.0))
        yield Segment("left_hold_jar", np.stack([side, home[1]]), (0.0, 1.0), allow=("jar",))
        top = lid.site_pose("top")
        above = top.copy()
        above[2] += 0.10
        yield Segment("right_pregrasp", np.stack([side, above]), (0.0, 1.0))
        yield Segment("right_grasp_lid", np.stack([side, top]), (0.0, 0.0), allow=("lid",))
        lifted = top.copy()
        lifted[2] += inst.params["lift"]
        yield Segment("right_lift_lid", np.stack([side, lifted]), (0.0, 0.0))

    def adhesions(self, inst: TaskInstance) -> tuple:
        # the tight lid: it sticks to the jar more strongly than the jar weighs, less than a grip holds
        return (Adhesion("lid", LID_STICK),)

    def on_physics(self, world) -> None:
        # the jar came up with the lid (the adhesion held) farther than it may, then fell
        rise = float(world.bodies["jar"].pose[2] - world.initial["jar"][2])
        if rise > SLIP_HEIGHT:
            world.state["jar_lifted"] = True
        if world.state.get("jar_lifted") and (rise < SLIP_HEIGHT or tilt(world.bodies["jar"].pose[3:]) > 0.5):
            world.state["jar_fell"] = True

    def on_step(self, world, tcp, gripper) -> None:
        st = world.state
        if st.get("separated"):
            return
        lid, jar = world.bodies["lid"], world.bodies["jar"]
        if "jar_in_lid" not in st:
            st["jar_in_lid"] = fp.prel(lid.pose, jar.pose)
        g = world.grasp["right"] if world.held_by("right") == "lid" else world.grasp["left"] \
            if world.held_by("left") == "lid" else None
        if g is None:
            return
        arm = "right" if world.held_by("right") == "lid" else "left"
        lid_now = fp.pmul(tcp[0 if arm == "left" else 1], g[1])
        rise = lid_now[2] - world.initial["lid"][2]
        if world.holders("jar"):
            if rise > 0.005:
                st["separated"] = True
                world.emit("lid_off", "lid", arm)
            return
        jar.pose = fp.pmul(lid_now, st["jar_in_lid"])  # stuck lid: the jar comes along
        if rise > SLIP_HEIGHT:
            st["separated"] = st["jar_fell"] = True
            world.emit("fell", "jar", detail=f"lifted by its lid {100 * rise:.1f} cm, nobody held it")
            world.drop("jar")

    def success(self, world) -> SuccessResult:
        st = world.state
        if st.get("jar_fell"):
            return SuccessResult(False, "the jar came up with the lid and fell")
        if world.holders("lid") != ("right",):
            return SuccessResult(False, f"lid held by {world.holders('lid') or 'nobody'} (expected the right gripper)")
        rise = world.bodies["lid"].pose[2] - world.initial["lid"][2]
        if rise < OPEN_MIN:
            return SuccessResult(False, f"lid lifted {100 * rise:.1f} cm < {100 * OPEN_MIN:.0f} cm")
        jar = world.bodies["jar"]
        moved = float(np.linalg.norm(jar.pose[:3] - world.initial["jar"][:3]))
        if moved > 0.01 or tilt(jar.pose[3:]) > np.deg2rad(5.0):
            return SuccessResult(False, f"the jar moved {100 * moved:.1f} cm / tilted")
        return SuccessResult(True, f"lid lifted {100 * rise:.1f} cm off the jar")
