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


def world_identity(world: str) -> dict:
    """What results and datasets record of their world: its name and the physics engine's version."""
    return {"name": world, "mujoco": mujoco.__version__} if world == "mujoco" else {"name": world}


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
                 config: MujocoConfig | None = None, world_config: WorldConfig | None = None):
        self.task = task
        self.cfg = world_config or WorldConfig()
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
        self._motion = None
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

    @property
    def grasp(self) -> dict:
        """arm -> (body, its pose in the TCP frame [7]) for what each gripper holds now, else None."""
        tcp = self.tcp
        out = {}
        for a, arm in enumerate(ARMS):
            body = self.sim.held[arm]
            out[arm] = None if body is None else (body, pose_mul(pose_inv(tcp[a]), self.bodies[body].pose))
        return out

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
        self.finish()
        rep = self.sim.execute(timed)
        self._absorb(rep.events, rep.details, self.step_index)
        self.step_index += rep.steps_sent
        self._read_back()
        return rep

    # ---- streaming sample by sample (the scripted experts' recorder) -------------------
    def stream(self, q, qd, qdd, gripper, rate_hz: float) -> None:
        """One controller sample: joint target q [12] with its velocity and acceleration, gripper
        openness [2]."""
        if self._motion is None:
            self._motion, self._seen, self._k0 = self.sim.start_motion(rate_hz, gripper), 0, self.step_index
        self.sim.advance(self._motion, q, qd, qdd, gripper)
        self.step_index += 1

    def sync(self) -> None:
        """Bring the world's view (events, riders) up to the streamed samples."""
        if self._motion is not None:
            self._absorb(self._motion.events[self._seen:], {}, self._k0)
            self._seen = len(self._motion.events)
        self._read_back()

    def finish(self) -> None:
        """End the streamed motion: let things settle; executed collisions and drops counted."""
        if self._motion is None:
            return
        details = self.sim.finish_motion(self._motion)
        self._absorb(self._motion.events[self._seen:], details, self._k0)
        self._motion = None
        self._read_back()

    def _absorb(self, events, details: dict, k0: int | None = None) -> None:
        """The backend's events as the world's (a slip of a hold is a broken hold), at the world
        step where they happened (``k0``: the world step of the motion's first sample)."""
        fell = self.sim.drops
        k0 = self.step_index if k0 is None else k0
        kinds = {"grasp": "grasp", "release": "release", "slip": "hold_broken", "drop": "drop",
                 "collision": "collision"}
        for e in events:
            if e.kind in kinds:
                self.events.append(Event(k0 + e.step, kinds[e.kind], e.object or "", e.arm, e.detail,
                                         fell.get(e.object) if e.kind == "drop" else None))
        self.collisions += details.get("collisions", [])

    def _settle(self, seconds: float = 0.3) -> None:
        """Let the sampled scene come to rest (its poses float 1 mm above their supports)."""
        m, d = self.sim.mj, self.sim.data
        for _ in range(int(seconds / m.opt.timestep)):
            mujoco.mj_step(m, d)
        self._read_back()

    def _on_sample(self, k: int, t: float) -> None:
        """After each streamed sample: the bodies' poses and the task's mechanism state."""
        self._take(self.sim.poses_now)
        self.task.on_physics(self)

    def _take(self, poses: dict) -> None:
        for name, b in self.bodies.items():
            b.pose = poses[name]

    def _read_back(self) -> None:
        """Bodies' poses, riders and the task's mechanism state from the physics state."""
        self._take(self.sim.object_poses)
        held = {h for h in self.sim.held.values() if h is not None}
        self.riders = {}
        for rider, support in self._resting_on().items():
            if rider not in held:
                self.riders[rider] = (support, pose_mul(pose_inv(self.bodies[support].pose), self.bodies[rider].pose))
        self.task.on_physics(self)

    def _resting_on(self) -> dict[str, str]:
        """rider -> the body it rests on: touching it with its centre above the contact."""
        out: dict[str, str] = {}
        for a, b, pos in self.sim.object_contacts():
            for rider, support in ((a, b), (b, a)):
                z = self.bodies[rider].pose[2]
                if z > pos[2] + 1e-3 and self.bodies[support].pose[2] < z:
                    out.setdefault(rider, support)
        return out

    def close(self) -> None:
        self.sim.disconnect()
