"""A handover lets go only into a measured hold (``ExecutorConfig.confirm_handover``).

The policy often proposes the receiving gripper's grasp and the holding gripper's release in
one chunk. The checker predicts the grasp from the hold model; a real gripper (or physics) may
still not make it (it slips off a bar's edge); a plan that lets go in the same chunk then drops
the item from the handover height ("held by nobody"). The executor ends such a plan at the
release with the holding gripper still closed; the next plan, from the measured state, lets go.

Real model, executor, world and the task's scripted expert: its recorded path with the right's
grasp piece and the left's release piece merged into one proposal. The kinematic world uses the
executor's own hold model, so the grasp it fails to make is staged: its right gripper closes on
nothing (the only test double here, standing in for a real gripper's miss).
"""

import dataclasses

import numpy as np
import pytest

from policy.evaluation.loop import ClosedLoop, EvalConfig
from policy.evaluation.metrics import summarize
from policy.evaluation.policies import ExpertReplayPolicy
from rotri_exec.config import ExecutorConfig
from rotri_exec.pipeline import Executor
from rotri_exec.tasks.registry import get_task
from rotri_exec.tasks.world import CLOSED_BELOW, World
from rotri_exec.timing import TimingConfig

SEED = 1000


class MergedHandover(ExpertReplayPolicy):
    """The expert's replay, the right's grasp and the left's release proposed as one piece;
    ``lift``: that piece's right TCP raised by this much [m] (world z, along the upright bar);
    ``drift``: the right TCP moving this far [m] (world x) between its grasp and the release,
    while both hold (a closure drift the projection must take out)."""

    def __init__(self, lift: float = 0.0, drift: float = 0.0, together: bool = False):
        super().__init__()
        self.lift, self.drift, self.together = lift, drift, together

    def reset(self, loop, inst, world) -> None:
        super().reset(loop, inst, world)
        r, p = self.rollout, self.pieces
        closes = lambda a, b, arm: r.gripper[a, arm] >= CLOSED_BELOW > r.gripper[b, arm]
        self.merged = i = next(i for i, (a, b) in enumerate(p) if closes(a, b, 1))
        (a, _), (b, c) = p[i], p[i + 1]
        assert r.gripper[b, 0] < CLOSED_BELOW <= r.gripper[c, 0], "the next piece is the left's release"
        self.pieces = p[:i] + [(a, c)] + p[i + 2:]
        self.rollout = r = dataclasses.replace(r, tcp=r.tcp.copy(), gripper=r.gripper.copy())
        r.tcp[a + 1:c + 1, 1, 2] += self.lift
        if self.together:  # the left opens at the very sample the right closes
            r.gripper[b:c + 1, 0] = 1.0
        r.tcp[b + 1:c + 1, 1, 0] += np.linspace(0.0, self.drift, c - b)


def _loop(model, task, confirm: bool, decisions: int) -> ClosedLoop:
    c = EvalConfig(max_decisions=decisions)
    ex = Executor(model, ExecutorConfig(budget_s=c.plan_budget_s, confirm_handover=confirm, timing=TimingConfig(
        velocity=c.velocity, acceleration=c.acceleration, rate_hz=c.control_hz)))
    return ClosedLoop(task, model, c, executor=ex)


@pytest.fixture(scope="module")
def task():
    return get_task("handover_item")


@pytest.mark.parametrize("drift, together", [(0.0, False), (0.01, False), (0.0, True)])
def test_a_handover_in_one_plan_grasps_first_then_lets_go_in_the_next(dual_model, task, drift, together):
    """The merged piece plans up to the release (projected where the right drifts 1 cm while both
    hold; the left opening at the sample the right closes is a release into an unmeasured grasp
    too), the right grasps, and the left lets go in the next decision."""
    pol = MergedHandover(drift=drift, together=together)
    loop = _loop(dual_model, task, True, 12)
    plans, calls, plan = [], [], loop.executor.plan
    loop.executor.plan = lambda *a, **k: calls.append((a, k)) or plans.append(plan(*a, **k)) or plans[-1]
    res = loop.run_episode(pol, SEED)
    i = pol.merged
    d = res.decisions[i]
    (k,) = [k for k, p in enumerate(plans) if "deferred_release" in p.details]  # (the expert's segments are planned too)
    p = plans[k]
    deferred = p.details["deferred_release"]
    # the raw report is the proposal's as given (with its release); the plan is the cut one
    assert p.report_before.check("release_support").details["handovers"][0]["step"] == deferred["step"]
    assert p.report_before.n_steps >= len(p.path)
    assert p.to_dict()["deferred_release"] == deferred
    assert (deferred["arm"], deferred["receiver"], deferred["object"]) == ("left", "right", "item")
    assert 0 < deferred["received_at"] <= deferred["step"] == len(p.path) - 1  # the plan ends at the release step
    assert (p.timed.gripper[-1] < CLOSED_BELOW).all()  # both still closed at its end
    assert d.events == ["grasp item right (pinch box)"], d.events  # the release waited
    assert "the left gripper would let go of 'item' into the right gripper's grasp" in d.reason
    assert d.outcome.value == ("projected" if drift else "unchanged"), d.reason
    assert bool(d.raw_closure) == bool(drift)  # the drift was in the proposal, not executed
    assert not d.executed_closure
    if drift:  # the same proposal with no time for its projection: refused, the cut still reported
        a, kw = calls[k]
        ex = Executor(dual_model)
        project = ex.projector.project

        def spent_at_projection(*pa, deadline, **pk):  # the budget runs out as the projection starts
            deadline.t_end = deadline.t_start
            return project(*pa, deadline=deadline, **pk)

        ex.projector.project = spent_at_projection
        tight = ex.plan(*a, **kw)
        assert tight.status.value == "infeasible" and tight.reason_code.value == "budget_exceeded"
        assert tight.details["budget"]["stage"] == "projection"
        assert tight.details["deferred_release"] == deferred and "that grasp is measured first" in tight.reason
        assert tight.to_dict()["deferred_release"] == deferred and len(tight.path) == len(p.path)
    assert res.decisions[i + 1].state["held"] == {"left": "item", "right": "item"}
    assert res.decisions[i + 1].events[0] == "release item left"
    assert res.success, res.reason  # the expert's success, one decision later
    assert not any("drop" in e for x in res.decisions for e in x.events)


@pytest.fixture
def right_gripper_misses(monkeypatch):
    """The world's right gripper closes on nothing (a real gripper slipping off the bar)."""
    grasp = World._try_grasp
    monkeypatch.setattr(World, "_try_grasp", lambda self, a, arm: None if arm == "right" else grasp(self, a, arm))


def test_a_grasp_the_world_does_not_make_drops_nothing(dual_model, task, right_gripper_misses):
    """The right closes on the bar: the checker sees it between the pads, the world's gripper
    misses it. Without the confirmation the left lets go and the bar falls; with it the left
    still holds the bar, and the next proposal's release is refused (the right holds nothing)."""
    pol = MergedHandover()
    res = _loop(dual_model, task, False, pol_decisions := 8).run_episode(pol, SEED)
    i = pol.merged
    assert i + 2 <= pol_decisions
    d = res.decisions[i]
    assert d.events == ["release item left", "drop item (onto table)"]
    # the checker saw a handover into the right's grasp; the world dropped the bar from its height
    assert not d.executed_drop and d.world_drop
    assert summarize([res])["world_drops"] == 1

    pol = MergedHandover()
    res = _loop(dual_model, task, True, i + 2).run_episode(pol, SEED)
    d, nxt = res.decisions[i], res.decisions[i + 1]
    assert d.events == [] and "that grasp is measured first" in d.reason
    assert nxt.state["held"] == {"left": "item", "right": None}
    assert nxt.outcome.value == "infeasible" and "the left gripper lets go of 'item'" in nxt.reason
    assert not any("drop" in e for x in res.decisions for e in x.events)
    assert summarize([res])["world_drops"] == 0
    np.testing.assert_array_less(0.15, nxt.state["bodies"]["item"][2])  # still up at the handover height
