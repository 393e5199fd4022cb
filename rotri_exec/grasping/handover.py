"""A handover's release deferred until the receiving grasp is measured.

A plan in which one gripper closes on an object and the other lets go of it later releases into a
grasp that exists only in the plan. With ``ExecutorConfig.confirm_handover`` the plan ends at that
release, the releasing gripper still closed (:func:`hold_until`); the next plan, from the measured
state, lets go. :func:`deferred_release` finds the release, :func:`with_note` says it in the plan's
reason.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.types import ARMS, JointTrajectory, Proposal


def deferred_release(report) -> dict | None:
    """The first release (``release_support``'s handovers) into a hold that begins in this
    trajectory, not a measured one: ``{step, arm, object, receiver, received_at}``, or None."""
    for h in report.check("release_support").details.get("handovers", []):
        if h["received_at"] is not None:
            return {**h, "receiver": ARMS[1 - ARMS.index(h["arm"])]}
    return None


def with_note(reason: str | None, deferred: dict | None) -> str | None:
    """``reason`` with the deferral's note (the plan ends at a release into an unmeasured grasp)."""
    if deferred is None:
        return reason
    d = deferred
    note = (f"ends at step {d['step']}, where the {d['arm']} gripper would let go of {d['object']!r} into the "
            f"{d['receiver']} gripper's grasp of step {d['received_at']}: that grasp is measured first")
    return f"{reason}; {note}" if reason else note


def hold_until(proposal: Proposal, path: JointTrajectory, deferred: dict) -> tuple[Proposal, JointTrajectory]:
    """(proposal, path) up to the deferred release step, the releasing gripper still closed there."""
    r, a = int(deferred["step"]), ARMS.index(deferred["arm"])
    if r < 1:  # the grasp schedule acts from step 1 on: a release needs the gripper closed before it
        raise ValueError(f"a release at step {r} cannot be deferred")
    g = np.array(path.gripper[: r + 1], float, copy=True)
    g[r, a] = g[r - 1, a]
    cut = proposal.head(r + 1)
    return cut.with_grippers(g), JointTrajectory(path.q[: r + 1], g, path.dt)
