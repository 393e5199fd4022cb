"""`FeasibilityChecker`: every check of a joint trajectory, aggregated in one report."""

from __future__ import annotations

import logging
import time

import numpy as np

from rotri_exec.budget import NEVER, Deadline
from rotri_exec.exceptions import InvalidInput, ShapeError
from rotri_exec.geometry.fk import JointFK
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.grasping.schedule import GraspSchedule, schedule_with
from rotri_exec.model import DualArmModel
from rotri_exec.types import JointTrajectory, Proposal, Scene, as_array

from .config import CHECK_NAMES, CheckConfig
from .context import CheckContext
from .registry import build_checks
from .report import FeasibilityReport, NearMiss

log = logging.getLogger(__name__)


def validate_trajectory(traj: JointTrajectory) -> JointTrajectory:
    """Re-validate a trajectory (the dataclass can be built without ``create``)."""
    if not isinstance(traj, JointTrajectory):
        raise InvalidInput("trajectory", f"expected a rotri_exec.types.JointTrajectory, got {type(traj).__name__}")
    q = as_array(traj.q, "trajectory.q", (None, 12))
    if len(q) == 0:
        raise InvalidInput("trajectory.q", "empty trajectory")
    g = as_array(traj.gripper, "trajectory.gripper", (len(q), 2))
    if np.any((g < 0) | (g > 1)):
        i = tuple(int(k) for k in np.argwhere((g < 0) | (g > 1))[0])
        raise InvalidInput(f"trajectory.gripper{list(i)}", f"gripper openness must be in [0, 1]. Got {g[i]:g}")
    dt = traj.dt
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise InvalidInput("trajectory.dt", f"must be > 0. Got {dt}")
    return JointTrajectory(q, g, None if dt is None else float(dt))


class FeasibilityChecker:
    """Joint limits, joint velocity, reachability, swept collisions, RoTri consistency and
    release support (no object let go of in mid-air): the checks of :data:`CHECK_NAMES`
    (:mod:`.registry`), run in that order on one :class:`CheckContext` and reported in that order.

    Args:
        model: the dual-arm model (immutable; shared).
        config: tolerances (validated on construction).
        warmup: load the compiled distance kernel now (about a second, once per process), so
            that the first ``evaluate`` inside a latency budget does not pay for it.
    """

    def __init__(self, model: DualArmModel, config: CheckConfig | None = None, warmup: bool = True):
        if not isinstance(model, DualArmModel):
            raise InvalidInput("model", f"expected a DualArmModel, got {type(model).__name__}")
        self.model = model
        self.cfg = config or CheckConfig()
        self.fk = JointFK(model)
        self.checks = build_checks(self.cfg)  # name -> check, in CHECK_NAMES order
        self._worlds: dict = {}
        if warmup:
            w = self.world(None)
            if w.fast:
                w.group_minima(model.home[None], w.layout())
                w.close_pairs(model.home[None], w.layout(), 0.05)  # the projection's close pairs
                w.closer_than(model.home, w.layout(), np.zeros(len(w.layout().pairs)))  # the planner's validity

    def world(self, scene: Scene | None = None) -> CollisionWorld:
        """The collision world of a scene (cached per scene object)."""
        key = id(scene)
        hit = self._worlds.get(key)
        if hit is None or hit[0] is not scene:
            if len(self._worlds) > 16:
                self._worlds.clear()
            hit = (scene, CollisionWorld(self.model, scene, self.cfg))
            self._worlds[key] = hit
        return hit[1]

    def forget(self) -> None:
        """Drop the kept collision checks (a caller starting unrelated work)."""
        for check in self.checks.values():
            if hasattr(check, "forget"):
                check.forget()

    def schedule(self, traj: JointTrajectory, scene: Scene | None, tcp: np.ndarray | None = None) -> GraspSchedule:
        return schedule_with(self.model, traj, scene, self.cfg, tcp)

    def evaluate(self, traj: JointTrajectory, scene: Scene | None = None, proposal: Proposal | None = None,
                 object_poses: np.ndarray | None = None, deadline: Deadline | None = None) -> FeasibilityReport:
        """Check a joint trajectory.

        Args:
            traj: q [T, 12], gripper [T, 2], optional nominal dt [s].
            scene: objects and what is held at the start; None: the proposal's scene, or none.
            proposal: enables reachability (targets vs FK) and the predicted-RoTri comparison.
            object_poses: optional measured object poses [T, N, 4, 4] (sorted names), for the
                single-arm closure drift of recorded episodes.
            deadline: a :class:`~rotri_exec.budget.Deadline` checked between chunks of the swept
                collision check (a report is complete or not made).
        Raises:
            InvalidInput (and subclasses): NaN, wrong shapes, unknown object names.
            BudgetExceeded: the deadline passed (stage ``checks``).
        """
        deadline = deadline or NEVER
        t0 = time.perf_counter()
        traj = validate_trajectory(traj)
        if proposal is not None and not isinstance(proposal, Proposal):
            raise InvalidInput("proposal", f"expected a rotri_exec.types.Proposal, got {type(proposal).__name__}")
        if scene is None and proposal is not None:
            scene = proposal.scene
        if scene is not None and not isinstance(scene, Scene):
            raise InvalidInput("scene", f"expected a rotri_exec.types.Scene, got {type(scene).__name__}")
        T = len(traj.q)
        if proposal is not None and proposal.T != T:
            raise ShapeError("proposal.dense", f"{T} steps (as the trajectory)", (proposal.T,))
        tcp = self.fk.tcp(traj.q)
        ctx = CheckContext(traj=traj, model=self.model, tcp=tcp, schedule=self.schedule(traj, scene, tcp),
                           world=self.world(scene), scene=scene, proposal=proposal, object_poses=object_poses,
                           table_z=self.model.table_top_z, deadline=deadline)
        reports = {name: self.checks[name].evaluate(ctx) for name in CHECK_NAMES}
        checks = list(reports.values())
        near = []
        for c in checks:
            c.advisory = c.name in self.cfg.advisory
            if c.near_miss:
                near.append(NearMiss(c.name, float(c.worst), c.margin, dict(c.where)))
        coll = reports["collision"]
        if coll.passed and not coll.details.get("certified_free", True) and not coll.near_miss:
            near.append(NearMiss("collision_swept", float(coll.details["swept_lower_bound"]), coll.margin,
                                 dict(coll.where)))
        rep = FeasibilityReport(checks, near, T, int(coll.details.get("n_configurations", 0)),
                                1e3 * (time.perf_counter() - t0))
        if not rep.feasible:
            log.info("infeasible: %s", ", ".join(c.name for c in rep.failed))
        return rep
