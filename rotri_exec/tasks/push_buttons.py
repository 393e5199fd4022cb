"""``push_buttons`` (symmetric): each arm presses its own button, at the same time.

Each button is a fixed base with a cap (a cylinder) on top. A closed gripper pressing
down with its fingertip (8 mm beyond the TCP along the tool) within the cap's radius
pushes the cap down with it (at most ``TRAVEL``); a press deeper than ``PRESS_DEPTH``
latches the button (it lights up and stays pressed after the cap springs back).
Success: both buttons latched.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.spatial import quat_rotate
from rotri_exec.tasks.base import (
    DOWN,
    Body,
    Coordination,
    Part,
    Segment,
    SuccessResult,
    Task,
    TaskInstance,
    box,
    cylinder,
    pose,
    yaw_quat,
)
from rotri_exec.tasks.physics import BodyPhysics, Slide
from rotri_exec.tasks.world import REST_GAP
from rotri_exec.types import ARMS

BASE = (0.07, 0.07, 0.025)  # [m]
CAP_R, CAP_H = 0.02, 0.015  # [m]
FINGERTIP = 0.008  # [m] fingertip beyond the TCP along the tool axis
PRESS_DEPTH = 0.004  # [m] cap travel that latches the button
TRAVEL = 0.008  # [m] maximum cap travel
PRESS_TARGET = 0.006  # [m] how deep the expert presses
CAP_SPRING = 300.0  # [N/m] button spring
CAP_PRELOAD = 0.006  # [m] the spring's rest above the cap's rest (1.8 N preload)


class PushButtons(Task):
    name = "push_buttons"
    coordination = Coordination.SYMMETRIC
    phrasings = ("press both buttons", "push the two buttons at the same time",
                 "each arm presses its own button", "press the left and the right button")
    primary = ("button_left_cap", "button_right_cap")

    def sample(self, seed: int) -> TaskInstance:
        rng = self.rng(seed)
        bodies = {}
        for arm, sign in (("left", 1.0), ("right", -1.0)):
            x, y = rng.uniform(0.36, 0.50), sign * rng.uniform(0.10, 0.24)
            yaw = rng.uniform(-0.6, 0.6)
            base = Body(f"button_{arm}", (Part(f"button_{arm}", box(*BASE), color=(0.2, 0.2, 0.2)),),
                        pose((x, y, 0.5 * BASE[2] + REST_GAP), yaw_quat(yaw)), movable=False, bottom=0.5 * BASE[2])
            cap = Body(f"button_{arm}_cap", (Part(f"button_{arm}_cap", cylinder(CAP_R, CAP_H),
                                                  color=(0.85, 0.1, 0.1) if arm == "left" else (0.1, 0.7, 0.2)),),
                       pose((x, y, BASE[2] + REST_GAP + 0.5 * CAP_H), yaw_quat(yaw)), movable=False,
                       bottom=0.5 * CAP_H)
            bodies[base.name] = base
            bodies[cap.name] = cap
        return TaskInstance(self.name, seed, bodies, self.instruction(rng),
                            {"hover": float(rng.uniform(0.05, 0.08))})

    def expert(self, inst: TaskInstance, world):
        tops = np.stack([world.bodies[f"button_{a}_cap"].pose[:3] + [0.0, 0.0, 0.5 * CAP_H] for a in ARMS])
        press = np.stack([pose(t + [0.0, 0.0, FINGERTIP - PRESS_TARGET], DOWN) for t in tops])
        above = press.copy()
        above[:, 2] += inst.params["hover"]
        caps = tuple(f"button_{a}_cap" for a in ARMS)
        yield Segment("close_grippers", world.tcp.copy(), (0.0, 0.0))
        yield Segment("above_buttons", above, (0.0, 0.0))
        yield Segment("press", press, (0.0, 0.0), allow=caps)
        yield Segment("release", above, (0.0, 0.0), allow=caps)

    def physics(self, inst: TaskInstance) -> dict:
        # each cap on a spring along its axis, preloaded up against its rest position; pressing
        # it PRESS_DEPTH down takes about 3 N
        spring = Slide((0.0, 0.0, 1.0), (-TRAVEL, 0.0), stiffness=CAP_SPRING, spring_ref=CAP_PRELOAD, damping=0.5)
        return {f"button_{a}_cap": BodyPhysics(spring, mass=0.01, exclude=(f"button_{a}",)) for a in ARMS}

    def on_physics(self, world) -> None:
        # a cap pushed PRESS_DEPTH down its spring latches, as in the kinematic world
        pressed = world.state.setdefault("pressed", {a: False for a in ARMS})
        for arm in ARMS:
            cap = f"button_{arm}_cap"
            depth = float(world.initial[cap][2] - world.bodies[cap].pose[2])
            low = world.state.setdefault("deepest", {}).get(arm, 0.0)
            world.state["deepest"][arm] = max(low, depth)
            if world.state["deepest"][arm] >= PRESS_DEPTH and not pressed[arm]:
                pressed[arm] = True
                world.emit("pressed", cap, arm, f"{1e3 * depth:.1f} mm")

    def on_step(self, world, tcp, gripper) -> None:
        pressed = world.state.setdefault("pressed", {a: False for a in ARMS})
        for a, arm in enumerate(ARMS):
            cap = world.bodies[f"button_{arm}_cap"]
            rest = world.initial[cap.name]
            tip = tcp[a, :3] + FINGERTIP * quat_rotate(tcp[a, 3:], np.array([0.0, 0.0, 1.0]))
            top_rest = rest[2] + 0.5 * CAP_H
            depth = 0.0
            if gripper[a] < 0.5 and np.hypot(*(tip[:2] - rest[:2])) <= CAP_R:
                depth = float(np.clip(top_rest - tip[2], 0.0, TRAVEL))
            cap.pose = rest.copy()
            cap.pose[2] -= depth
            if depth >= PRESS_DEPTH and not pressed[arm]:
                pressed[arm] = True
                world.emit("pressed", cap.name, arm, f"{1e3 * depth:.1f} mm")

    def success(self, world) -> SuccessResult:
        pressed = world.state.get("pressed", {})
        missing = [a for a in ARMS if not pressed.get(a)]
        if missing:
            return SuccessResult(False, f"button(s) not pressed: {', '.join(missing)}")
        return SuccessResult(True, "both buttons pressed")
