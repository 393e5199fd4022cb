"""Plans start at the measured state: a proposal whose first sample is a step ahead (a policy's
next action) or closes a gripper at once is anchored, so that move is checked, timed and accepted
by the backends; a first sample far ahead is bridged by interpolated samples."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rotri_exec.anchor import POS_TOL, anchor_at_state, bridge_count, start_gap
from rotri_exec.backends import ExecutionStatus, KinematicSim, SimConfig
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import ConfigError
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.ik import tcp_poses
from rotri_exec.pipeline import Executor
from rotri_exec.spatial import rotation_angle
from rotri_exec.types import ArmTrajectory, Keyposes, Proposal, RobotStateIn

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "proposal_tray_lift.json"


def _from(p: Proposal, k: int, state: RobotStateIn) -> Proposal:
    """``p`` from dense step k on, planned from ``state`` (keyposes before k dropped)."""
    kp = p.keyposes
    keep = np.flatnonzero(kp.index >= k)
    sub = lambda tr, idx: ArmTrajectory(tr.pose[idx], tr.gripper[idx])
    kp = Keyposes(sub(kp.left, keep), sub(kp.right, keep), kp.index[keep] - k)
    return dataclasses.replace(p, state=state, left=sub(p.left, slice(k, None)), right=sub(p.right, slice(k, None)),
                               keyposes=kp, rotri=p.rotri[k:])


@pytest.fixture(scope="module")
def demo():
    return proposal_from_dict(load_file(EXAMPLE))


@pytest.fixture(scope="module")
def executors(dual_model):
    return Executor(dual_model), Executor(dual_model, ExecutorConfig(anchor_start=False))


def test_a_proposal_at_the_state_is_left_as_it_is(dual_model, demo):
    tcp = tcp_poses(dual_model, demo.state.q[None])[0]
    p, gap = anchor_at_state(demo, demo.state, tcp)
    assert gap.at_state and gap.pos.max() <= POS_TOL
    assert p is demo and p.T == demo.T


def test_a_step_ahead_is_prepended_with_shifted_keyposes(dual_model, demo):
    ahead = _from(demo, 1, demo.state)
    tcp = tcp_poses(dual_model, demo.state.q[None])[0]
    p, gap = anchor_at_state(ahead, demo.state, tcp)
    expected = np.linalg.norm(ahead.targets()[0, :, :3] - tcp[:, :3], axis=1)
    np.testing.assert_allclose(gap.pos, expected, atol=1e-12)
    assert not gap.at_state and expected.min() > 0.005  # the demo moves 13 mm per step
    assert p.T == ahead.T + 1
    np.testing.assert_allclose(p.targets()[0], tcp, atol=1e-12)
    np.testing.assert_array_equal(p.targets()[1:], ahead.targets())
    np.testing.assert_array_equal(p.grippers()[0], demo.state.gripper)
    np.testing.assert_array_equal(p.keyposes.index, ahead.keyposes.index + 1)
    np.testing.assert_array_equal(p.rotri[1:], ahead.rotri)


def test_the_plan_starts_at_the_measured_joints_and_the_backend_accepts_it(dual_model, demo, executors):
    anchored, raw = executors
    ahead = _from(demo, 1, demo.state)
    plan = anchored.plan(ahead)
    assert plan.feasible
    np.testing.assert_array_equal(plan.timed.q[0], demo.state.q)  # exactly the measured joints
    assert plan.details["start_anchored"]["pos_mm"] == pytest.approx(
        (1e3 * start_gap(ahead, demo.state, tcp_poses(dual_model, demo.state.q[None])[0], 0.5).pos).round(3))
    assert plan.to_dict()["start_anchored"] == plan.details["start_anchored"]  # on the wire (rotri-plan/1)
    assert anchored.plan(demo).to_dict()["start_anchored"] is None  # the bundled proposal starts at its state
    sim = KinematicSim(dual_model, ahead.scene, q0=demo.state.q)
    with sim:
        assert sim.execute(plan.timed).status is ExecutionStatus.COMPLETED
    # without anchoring the plan starts at the IK of the first target: the backend refuses it
    off = raw.plan(ahead)
    assert np.abs(off.timed.q[0] - demo.state.q).max() > SimConfig().start_tolerance
    sim = KinematicSim(dual_model, ahead.scene, q0=demo.state.q)
    with sim:
        assert sim.execute(off.timed).status is ExecutionStatus.REFUSED_START


def test_a_gripper_closing_at_the_first_sample_is_a_grasp_in_the_checks(dual_model, demo, executors):
    """State: at the grasp pose, grippers open; the proposal closes both at its first sample and
    lifts. Anchored, the checks see the grasp (and judge the lift's closure); not anchored, the
    grippers are closed from step 0 on with nothing between them, as if nothing were held."""
    anchored, raw = executors
    close = int(np.flatnonzero(demo.grippers()[:, 0] < 0.5)[0])
    ik = anchored.ik.solve(demo.targets(), demo.state.q)
    state = RobotStateIn.create(ik.q[close - 1], (1.0, 1.0))
    lift = _from(demo, close, state)
    assert np.all(lift.grippers()[0] < 0.5)
    closure = anchored.check(lift).check("rotri_closure")  # the bundled lift drifts 5 mm in closure
    assert not closure.passed and closure.details["max_drift_mm"] == pytest.approx(5.0, abs=0.1)
    assert "skipped" in raw.check(lift).check("rotri_closure").details  # not anchored: the drift is missed
    plan = anchored.plan(lift)
    assert plan.status.value == "projected" and plan.report_after.check("rotri_closure").passed
    sim = KinematicSim(dual_model, lift.scene, q0=state.q)
    with sim:
        rep = sim.execute(plan.timed)
    assert rep.status is ExecutionStatus.COMPLETED
    tray = rep.objects["tray"]
    assert tray[-1, 2] - tray[0, 2] > 0.9 * (lift.targets()[-1, 0, 2] - lift.targets()[0, 0, 2])  # lifted with the TCPs


def test_a_far_first_target_is_bridged_at_most_a_step_apart(dual_model, demo, executors):
    """A first target 6 steps ahead of the state (the demo moves 13 mm per step, ~8 cm): samples
    at equal spacing, no TCP moving more than bridge_step or turning more than bridge_rot per
    step, grippers as measured; the plan is feasible (without the bridge: one giant step)."""
    k = 6
    ahead = _from(demo, k, demo.state)
    tcp = tcp_poses(dual_model, demo.state.q[None])[0]
    gap = start_gap(ahead, demo.state, tcp, 0.5)
    step, rot = 0.02, 0.2
    n = int(np.ceil(max(gap.pos.max() / step, gap.rot.max() / rot))) - 1
    assert n >= 2
    p, _ = anchor_at_state(ahead, demo.state, tcp, 0.5, step, rot)
    assert p.T == ahead.T + 1 + n
    head = p.targets()[: n + 2]  # the state, the bridge, the first target
    np.testing.assert_allclose(head[0], tcp, atol=1e-12)
    np.testing.assert_array_equal(head[-1], ahead.targets()[0])
    np.testing.assert_array_equal(p.targets()[n + 1:], ahead.targets())
    moves = np.linalg.norm(np.diff(head[..., :3], axis=0), axis=-1)  # [n + 1, 2]
    assert moves.max() <= step + 1e-12
    np.testing.assert_allclose(moves, np.broadcast_to(gap.pos / (n + 1), moves.shape), atol=1e-9)
    turns = np.array([rotation_angle(head[i + 1, :, 3:], head[i, :, 3:]) for i in range(n + 1)])
    assert turns.max() <= rot + 1e-9
    np.testing.assert_allclose(turns.sum(0), gap.rot, atol=1e-7)  # along the geodesic
    np.testing.assert_array_equal(p.grippers()[: n + 1], np.repeat(np.asarray(demo.state.gripper)[None], n + 1, 0))
    np.testing.assert_array_equal(p.keyposes.index, ahead.keyposes.index + 1 + n)
    assert len(p.rotri) == p.T
    # no bridge: the state and the first target are one step apart
    p0, _ = anchor_at_state(ahead, demo.state, tcp, 0.5)
    assert p0.T == ahead.T + 1
    # the executor plans it (its default bridge) from the measured joints, within the limits
    anchored, _ = executors
    plan = anchored.plan(ahead)
    assert plan.feasible and plan.path.shape[0] == ahead.T + 1 + bridge_count(gap, anchored.config.bridge_step,
                                                                              anchored.config.bridge_rot)
    np.testing.assert_array_equal(plan.timed.q[0], demo.state.q)


@pytest.mark.parametrize("field", ["bridge_step", "bridge_rot"])
def test_a_negative_bridge_is_a_config_error(field):
    with pytest.raises(ConfigError, match=field):
        ExecutorConfig(**{field: -0.01})
