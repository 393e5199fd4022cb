"""A task's world under MuJoCo contact physics, with the interface of the kinematic world.

:class:`PhysicsWorld` holds one task instance as a MuJoCo scene
(:func:`rotri_exec.tasks.physics.task_mjcf`) run by :class:`~rotri_exec.backends.mujoco_sim.MujocoSim`,
and answers what the task's success predicate and the closed loop ask the kinematic
:class:`~rotri_exec.tasks.world.World`, read from the physics state:

* ``bodies[name].pose``: each body's pose from physics (the parts move with their body);
* ``holders(body)`` / ``held_by(arm)``: the physics backend's holds (a pinch between both
  pads, or a squeeze between both hands with nothing else touching);
* ``riders``: a body resting on another body (touching it, above its centre, not held);
* ``events``: grasp, release, drop (with the height fallen), hold_broken (a slip),
  collision (an executed contact no plan should make);
* ``state``: what a task's mechanism records, from :meth:`Task.on_physics`.

It executes timed joint trajectories (:meth:`execute`), not TCP steps: physics needs the
joints, and the measured joints after a motion are the next plan's start.
"""

from __future__ import annotations

import logging

import numpy as np

from rotri_exec.backends.mujoco_sim import MujocoConfig, MujocoSim, mujoco
from rotri_exec.model import DualArmModel
from rotri_exec.spatial import pose_inv, pose_mul
from rotri_exec.tasks.base import Task, TaskInstance
from rotri_exec.tasks.physics import task_mjcf
from rotri_exec.tasks.world import ARMS, Event, WorldConfig
from rotri_exec.types import TimedTrajectory

log = logging.getLogger(__name__)


class PhysicsWorld:
    """One task instance in MuJoCo.

    Args:
        task: the task (its mechanisms and :meth:`Task.on_physics`).
        inst: the sampled instance.
        model: the dual-arm model (bases, table).
        q0: [12] start joints (default: the model's home).
        config: how plans are run (:class:`MujocoConfig`).
    """

    kind = "mujoco"

    def __init__(self, task: Task, inst: TaskInstance, model: DualArmModel, q0: np.ndarray | None = None,
                 config: MujocoConfig | None = None, world_config: WorldConfig = WorldConfig()):
        self.task = task
        self.cfg = world_config
        self.model = model
        self.table_z = model.table_top_z if np.isfinite(model.table_top_z) else 0.0
        self.bodies = {k: b.copy() for k, b in inst.bodies.items()}
        q0 = model.home.copy() if q0 is None else np.asarray(q0, float)
        self.sim = MujocoSim(model, config=config, q0=q0, xml=task_mjcf(task, inst, model),
                             bodies=tuple(inst.bodies))
        self.sim.connect()
        self.sim.add_observer(self._on_sample)
        self.events: list[Event] = []
        self.state: dict = {}
        self.step_index = 0
        self.riders: dict[str, tuple[str, np.ndarray]] = {}
        self.collisions: list[dict] = []
        self.initial = self.poses()
        self._settle()
        self.initial = self.poses()  # at rest, as the success predicates compare against

    # ---- queries (as World) --------------------------------------------------------------
    @property
    def tcp(self) -> np.ndarray:
        """[2, 7] measured TCP poses."""
        return self.model.tcp_poses(self.q)

    @property
    def q(self) -> np.ndarray:
        return self.sim.current_state().q

    @property
    def gripper_state(self) -> np.ndarray:
        return self.sim.current_state().gripper

    def holders(self, body: str) -> tuple[str, ...]:
        return tuple(a for a in ARMS if self.sim.held[a] == body)

    def held_by(self, arm: str) -> str | None:
        return self.sim.held[arm]

    def poses(self) -> dict[str, np.ndarray]:
        return {k: b.pose.copy() for k, b in self.bodies.items()}

    def emit(self, kind: str, body: str, arm: str | None = None, detail: str = "", height: float | None = None) -> None:
        self.events.append(Event(self.step_index, kind, body, arm, detail, height))

    # ---- motion ----------------------------------------------------------------------
    def execute(self, timed: TimedTrajectory):
        """Run a timed trajectory in physics (then the backend's settling time); returns the
        backend's :class:`~rotri_exec.backends.base.ExecutionReport`."""
        rep = self.sim.execute(timed)
        for e in rep.events:
            if e.kind in ("grasp", "release"):
                self.emit(e.kind, e.object, e.arm, e.detail)
            elif e.kind == "slip":
                self.emit("hold_broken", e.object, e.arm, e.detail)
            elif e.kind == "drop":
                fell = {x["object"]: x["height"] for x in rep.details.get("drops", [])}
                self.emit("drop", e.object, None, e.detail, fell.get(e.object))
            elif e.kind == "collision":
                self.emit("collision", "", None, e.detail)
        self.collisions += rep.details.get("collisions", [])
        self.step_index += rep.steps_sent
        self._read_back()
        return rep

    def _settle(self, seconds: float = 0.3) -> None:
        """Let the sampled scene come to rest (its poses float 1 mm above their supports)."""
        m, d = self.sim.mj, self.sim.data
        for _ in range(int(seconds / m.opt.timestep)):
            mujoco.mj_step(m, d)
        self._read_back()

    def _on_sample(self, k: int, t: float) -> None:
        """After each streamed sample: the bodies' poses and the task's mechanism state."""
        poses = self.sim.object_poses
        for name, b in self.bodies.items():
            b.pose = poses[name]
        self.task.on_physics(self)

    def _read_back(self) -> None:
        """Bodies' poses, riders and the task's mechanism state from the physics state."""
        poses = self.sim.object_poses
        for name, b in self.bodies.items():
            b.pose = poses[name]
        held = {h for h in self.sim.held.values() if h is not None}
        self.riders = {}
        for rider, support in self._resting_on().items():
            if rider not in held:
                self.riders[rider] = (support, pose_mul(pose_inv(self.bodies[support].pose), self.bodies[rider].pose))
        self.task.on_physics(self)

    def _resting_on(self) -> dict[str, str]:
        """rider -> the body it rests on: touching it with its centre above the contact."""
        sim, d = self.sim, self.sim.data
        out: dict[str, str] = {}
        for i in range(d.ncon):
            c = d.contact[i]
            o1, o2 = sim._owner[c.geom1], sim._owner[c.geom2]
            if o1[0] != "object" or o2[0] != "object":
                continue
            a, b = o1[2], o2[2]
            if a == b:
                continue
            pos = np.asarray(c.pos)
            for rider, support in ((a, b), (b, a)):
                if self.bodies[rider].pose[2] > pos[2] + 1e-3 and self.bodies[support].pose[2] < self.bodies[rider].pose[2]:
                    out.setdefault(rider, support)
        return out

    def close(self) -> None:
        self.sim.disconnect()
