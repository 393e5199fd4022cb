"""What the viewer draws, read from a ``rotri-plan/1`` or ``rotri-proposal/1`` document.

:class:`PlanView` holds numpy arrays only: the executed joint trajectory (a plan's q, or
the IK of a proposal's dense targets), its timing, the proposed TCP targets, keyposes,
the feasibility reports and the scene. Viz only reads these documents; it never feeds
the executor.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from rotri_exec import formats
from rotri_exec.exceptions import FormatVersionError, InvalidInput
from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.types import NQ, Proposal, Scene, as_array
from rotri_exec.viz.held import default_scene

log = logging.getLogger(__name__)

PLAN_FORMAT = "rotri-plan/1"
PROPOSAL_FORMAT = "rotri-proposal/1"


@dataclass
class PlanView:
    """Arrays to draw.

    Attributes:
        q: [N, 12] executed (or IK) joint trajectory [rad].
        gripper: [N, 2] openness (left, right).
        t: [N] sample times [s], or None when the trajectory is not timed.
        proposed: [T, 2, 7] proposed TCP targets (world), or None.
        keypose_index: [K] dense step of each keypose (into ``proposed``), or None.
        keyposes: [K, 2, 7] keypose TCP poses, or None.
        reports: {"before": rotri-report/1 dict, "after": ...} where present.
        scene: the scene objects (the robot's default when the document has none).
        object: the manipulated object (RoTri triangle), or None.
        status, reason: a plan's status and reason (None for a proposal).
        kind: "plan" or "proposal".
        path: [T, 12] a plan's joint path before timing (``path`` of rotri-plan/1), or None.
        q_before: [T, 12] the joint trajectory ``report_before``'s steps index: the IK of
            the proposal's dense targets (a proposal's ``q``; for a plan, recomputed with
            the default :class:`~rotri_exec.ik.TrajectoryIK` from the proposal's start, as
            the pipeline's IK stage does with its default config; without a proposal, an
            infeasible plan's ``path``), or None.
    """

    q: np.ndarray
    gripper: np.ndarray
    t: np.ndarray | None = None
    proposed: np.ndarray | None = None
    keypose_index: np.ndarray | None = None
    keyposes: np.ndarray | None = None
    reports: dict = field(default_factory=dict)
    scene: Scene | None = None
    object: str | None = None
    status: str | None = None
    reason: str | None = None
    kind: str = "plan"
    path: np.ndarray | None = None
    q_before: np.ndarray | None = None
    gripper_before: np.ndarray | None = None  # [T, 2] openness along q_before

    @property
    def N(self) -> int:
        return len(self.q)

    def executed_tcp(self, model: DualArmModel) -> np.ndarray:
        """[N, 2, 7] world TCP poses along ``q``."""
        return tcp_poses(model, self.q)

    def manipulated_object(self) -> str | None:
        """The RoTri object: the declared one, else the only (or first held) scene object."""
        if self.object is not None:
            return self.object
        if self.scene is None or not self.scene.objects:
            return None
        for arm in ("left", "right"):
            if self.scene.held.get(arm):
                return self.scene.held[arm]
        return self.scene.objects[0].name


def _proposal_parts(proposal: Proposal, model: DualArmModel) -> dict:
    kp_idx = kp = None
    if proposal.keyposes is not None:
        kp_idx = proposal.keyposes.index
        kp = np.stack([proposal.keyposes.left.pose, proposal.keyposes.right.pose], axis=1)
    return {"proposed": proposal.targets(), "keypose_index": kp_idx, "keyposes": kp,
            "scene": proposal.scene if proposal.scene is not None else default_scene(model),
            "object": proposal.object}


def from_proposal(proposal: Proposal, model: DualArmModel, ik_result=None) -> PlanView:
    """A proposal's view: its dense targets as the proposed paths, the robot along their IK.

    The drawn joint trajectory is the IK of the T dense targets from the start state
    (N = T samples, ``dt`` apart when the proposal gives ``dt``), so that step indices
    are the proposal's dense indices, as in a checker's report of the proposal.

    Args:
        proposal: the validated proposal.
        model: the dual-arm model.
        ik_result: an :class:`rotri_exec.ik.IKResult` for the dense targets (solved here
            from the proposal's start state when None).
    """
    if ik_result is None:
        ik_result = TrajectoryIK(model).solve(proposal.targets(), proposal.state.q)
        if not ik_result.ok:
            log.warning("proposal IK: %s (drawn as solved)", ik_result.summary())
    q = np.asarray(ik_result.q, float)
    grip = proposal.grippers()
    t = None if proposal.dt is None else proposal.dt * np.arange(len(q))
    return PlanView(q=q, gripper=grip, t=t, kind="proposal", q_before=q, gripper_before=grip,
                    **_proposal_parts(proposal, model))


def from_plan_dict(d: dict, model: DualArmModel, proposal: Proposal | None = None) -> PlanView:
    """A ``rotri-plan/1`` dict (plus, optionally, the proposal it was planned from).

    Optional fields read beyond design.md's list: ``path`` ([T][12], the joint path before
    timing, which ``report_before`` indexes; drawn when an infeasible plan has no timed
    ``q``), ``scene`` (rotri-proposal/1 scene), ``object``, ``proposed`` ([T][2][7]).
    """
    if not isinstance(d, dict):
        raise InvalidInput("plan", f"expected a JSON object, got {type(d).__name__}")
    if d.get("format") != PLAN_FORMAT:
        raise FormatVersionError("format", PLAN_FORMAT, d.get("format"))
    for key in ("q", "t"):
        if key not in d:
            raise InvalidInput(key, "missing required field")
    path = None
    if d.get("path") is not None and len(d["path"]):
        path = as_array(d["path"], "path", (None, NQ))
    q = as_array(d["q"], "q", (None, NQ)) if len(d["q"]) else np.zeros((0, NQ))
    N = len(q)
    if N == 0 and path is None:
        raise InvalidInput("q", "empty trajectory and no `path`: nothing to draw")
    q_before = grip_before = None
    if N == 0:  # an infeasible plan: draw the untimed joint path
        q, t, q_before = path, None, path
        N = len(q)
        grip = np.ones((N, 2))
        grip_before = grip
    else:
        t = as_array(d["t"], "t", (N,))
        grip = as_array(d["gripper"], "gripper", (N, 2)) if d.get("gripper") is not None else np.ones((N, 2))
    reports = {}
    for k in ("before", "after"):
        r = d.get(f"report_{k}")
        if r is not None:
            if not isinstance(r, dict) or r.get("format") != "rotri-report/1":
                raise FormatVersionError(f"report_{k}.format", "rotri-report/1",
                                         r.get("format") if isinstance(r, dict) else r)
            reports[k] = r
    view = PlanView(q=q, gripper=grip, t=t, reports=reports, status=d.get("status"), reason=d.get("reason"),
                    path=path, q_before=q_before, gripper_before=grip_before)
    if proposal is not None:
        for k, v in _proposal_parts(proposal, model).items():
            setattr(view, k, v)
        if "before" in reports:
            view.q_before = TrajectoryIK(model).solve(proposal.targets(), proposal.state.q).q
            view.gripper_before = proposal.grippers()
    if d.get("scene") is not None:
        view.scene = Scene.from_dict(d["scene"], "scene")
    if view.scene is None:
        view.scene = default_scene(model)
    if d.get("object") is not None:
        view.object = str(d["object"])
    if d.get("proposed") is not None:
        view.proposed = as_array(d["proposed"], "proposed", (None, 2, 7))
    return view


def load_document(path, model: DualArmModel, proposal_path=None) -> PlanView:
    """Read a plan or proposal JSON file (decided by its ``format``)."""
    d = formats.load_file(path)
    fmt = d.get("format") if isinstance(d, dict) else None
    proposal = None
    if proposal_path is not None:
        proposal = formats.proposal_from_dict(formats.load_file(proposal_path))
    if fmt == PROPOSAL_FORMAT:
        return from_proposal(formats.proposal_from_dict(d), model)
    if fmt == PLAN_FORMAT:
        return from_plan_dict(d, model, proposal)
    raise FormatVersionError("format", f"{PLAN_FORMAT} or {PROPOSAL_FORMAT}", fmt)
