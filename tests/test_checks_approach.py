"""Allowed touch before a grasp: the hand may press into what it is about to close on, bounded.

The case: the left TCP descends vertically onto a block 92 mm wide along the fingers' closing
axis; the open pads are 86 mm apart (robots/xarm6_description.py), so once the fingers are
inside each pad box overlaps the block by (92 - 86) / 2 = 3 mm; the gripper closes at the
bottom. Real model, IK, Coal, the executor's QP.
"""

import numpy as np
import pytest
from hard_cases.helpers import pose, solve, traj

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.config import ExecutorConfig
from rotri_exec.ik import tcp_poses
from rotri_exec.pipeline import Executor, PlanStatus
from rotri_exec.projection.holds import held_per_step
from rotri_exec.projection.proximity import make_proximity
from rotri_exec.projection.trajectory_state import TrajectoryState
from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn, Scene

BOTTOM = np.array([0.40, 0.20, 0.25])  # the left TCP where it closes
WIDTH = 0.092  # block width along the closing axis (world y for the DOWN orientation)
OPEN_GAP = 0.086  # between the open pads
DEPTH = 0.5 * (WIDTH - OPEN_GAP)  # 3 mm
STEP = 0.006  # descent per step [m]
N = 11  # open steps (60 mm of descent), then one closed step at the bottom


@pytest.fixture(scope="module")
def descent(dual_model):
    """Joint path [N + 1, 12] of the descent (the right arm stays at its home TCP) and grippers."""
    right = tcp_poses(dual_model, dual_model.home[None])[0, 1]
    z = STEP * np.arange(N)[::-1]  # 60 mm ... 0 above the bottom
    left = np.array([pose(BOTTOM + [0.0, 0.0, dz]) for dz in z] + [pose(BOTTOM)])
    targets = np.stack([left, np.repeat(right[None], N + 1, 0)], axis=1)
    q = solve(dual_model, targets)
    g = np.ones((N + 1, 2))
    g[-1, 0] = 0.0  # the left gripper closes at the bottom
    return q, g, targets


def block_scene(top_above_tcp: float = 0.010, height: float = 0.04, width: float = WIDTH, dy: float = 0.0) -> Scene:
    """The block under the bottom TCP (``dy`` off centre along the closing axis), its top
    ``top_above_tcp`` above it."""
    c = BOTTOM + [0.0, dy, top_above_tcp - 0.5 * height]
    return Scene.from_dict({"objects": [{"name": "block", "shape": {"type": "box", "size": [0.02, width, height]},
                                         "pose": list(c) + [0, 0, 0, 1]}]})


def collision(model, q, g, scene, **cfg):
    rep = FeasibilityChecker(model, CheckConfig(**cfg)).evaluate(traj(q, g), scene)
    return rep.check("collision")


def test_the_steps_before_a_grasp_approach_the_object(dual_model, descent):
    q, g, _ = descent
    ch = FeasibilityChecker(dual_model)
    s = ch.schedule(traj(q, g), block_scene())
    assert [e["event"] for e in s.events] == ["grasp"] and s.events[0]["step"] == N
    # the open steps whose TCP is within 20 mm of the closing TCP: 18, 12, 6, 0 mm above it
    assert np.flatnonzero(s.approaching[:, 0] >= 0).tolist() == [N - 4, N - 3, N - 2, N - 1]
    assert np.all(s.approaching[:, 1] < 0)
    assert s.approaching_at(N - 1) == {"left": "block"} and s.approaching_at(0) == {}
    # the collision layouts change where the approach starts (a run of its own)
    starts = [a for a, *_ in s.intervals(carried=True)]
    assert N - 4 in starts and N in starts
    # no grasp, no approach
    open_all = np.ones_like(g)
    assert np.all(ch.schedule(traj(q, open_all), block_scene()).approaching < 0)
    # the distance is configurable; 0 turns it off
    short = FeasibilityChecker(dual_model, CheckConfig(grasp_approach_distance=0.007)).schedule(traj(q, g), block_scene())
    assert np.flatnonzero(short.approaching[:, 0] >= 0).tolist() == [N - 2, N - 1]
    off = FeasibilityChecker(dual_model, CheckConfig(grasp_approach_distance=0.0)).schedule(traj(q, g), block_scene())
    assert np.all(off.approaching < 0)


def test_touch_before_the_grasp_is_allowed_within_the_depth(dual_model, descent):
    q, g, _ = descent
    c = collision(dual_model, q, g, block_scene())
    assert c.passed
    # the pads overlap the block by the known 3 mm (what was allowed is reported)
    assert c.details["approach_touch_depth"] == pytest.approx(DEPTH, abs=1e-5)
    assert c.details["groups"]["grasp_approach"]["worst"] == pytest.approx(-DEPTH, abs=1e-5)
    assert "block" in c.details["groups"]["grasp_approach"]["pair"]


@pytest.mark.parametrize("depth", [0.0, 0.002])
def test_deeper_than_the_allowance_is_a_collision(dual_model, descent, depth):
    q, g, _ = descent
    c = collision(dual_model, q, g, block_scene(), grasp_approach_depth=depth)
    assert not c.passed
    assert c.worst == pytest.approx(-DEPTH, abs=1e-5)
    assert c.where["group"] == "grasp_approach" and "block" in c.where["pair"]
    assert N - 4 <= c.where["step"] < N


def test_touch_without_a_grasp_is_a_collision(dual_model, descent):
    q, g, _ = descent
    c = collision(dual_model, q, np.ones_like(g), block_scene())
    assert not c.passed and c.where["group"] == "object"
    assert c.worst == pytest.approx(-DEPTH, abs=1e-5)


def test_touch_farther_from_the_grasp_is_a_collision(dual_model, descent):
    """A block 40 mm above the bottom TCP: the fingers enter it 48 mm up, outside the 20 mm window."""
    q, g, _ = descent
    c = collision(dual_model, q, g, block_scene(top_above_tcp=0.040, height=0.07))
    assert not c.passed and c.where["group"] == "object"
    assert c.where["step"] < N - 4
    assert c.worst == pytest.approx(-DEPTH, abs=1e-5)


def test_only_the_approaching_hand_is_allowed(dual_model):
    """Layouts: the approaching arm's hand gets the group; its other links, the other arm's
    links and a hand already holding the object do not."""
    from rotri_exec.geometry.sets import GROUPS
    from rotri_exec.geometry.world import CollisionWorld

    world = CollisionWorld(dual_model, block_scene())
    geo = world.geometry
    k = geo.object_index["block"]

    def groups_of(lay):
        out = {}
        for (a, b), grp in zip(lay.pairs, lay.group):
            if b == k and a < geo.n_robot and a != geo.table:  # robot links against the block
                out[geo.names[a]] = GROUPS[grp]
        return out

    hand = ("link6", "gripper_body", "finger1", "finger2")
    free = groups_of(world.layout(approach={"left": "block"}))
    for name, grp in free.items():
        arm, link = name.split("_", 1)
        want = "grasp_approach" if arm == "left" and link.rsplit("_", 1)[0] in hand else "object"
        assert grp == want, name
    assert sum(v == "grasp_approach" for v in free.values()) == 4
    # the left holds it, the right approaches: the left hand has no pair, the right hand's is allowed
    held = groups_of(world.layout({"left": ("block", np.eye(4))}, approach={"right": "block"}))
    assert not any(n.startswith("left_") and n.split("_", 1)[1].rsplit("_", 1)[0] in hand for n in held)
    assert {n for n, v in held.items() if v == "grasp_approach"} == {
        n for n in held if n.startswith("right_") and n.split("_", 1)[1].rsplit("_", 1)[0] in hand}
    assert all(v == "held" for n, v in held.items() if v != "grasp_approach")


def test_the_projection_counts_an_allowed_touch_from_its_depth(dual_model, descent):
    q, g, _ = descent
    scene = block_scene()
    cfg = CheckConfig()
    sched = FeasibilityChecker(dual_model, cfg).schedule(traj(q, g), scene)
    prox = make_proximity(dual_model, scene, cfg)
    held = held_per_step(sched, len(q))
    assert held[N - 1]["approach"] == {"left": "block"} and "approach" not in held[0]
    state = TrajectoryState(dual_model, prox, 0.05, held).update(q)
    s = state.samples[N - 1]
    pads = [k for k, (a, b) in enumerate(s.pairs) if "block" in (a, b) and "finger" in a + b]
    assert len(pads) == 2
    for k in pads:  # each pad 3 mm in; the row sees the 10 mm allowance less that
        assert s.proximities[k].distance == pytest.approx(-DEPTH, abs=1e-5)
        assert s.distance[k] == pytest.approx(cfg.grasp_approach_depth - DEPTH, abs=1e-5)
    # without the grasp the same configuration gets no allowance
    bare = TrajectoryState(dual_model, prox, 0.05, held_per_step(
        FeasibilityChecker(dual_model, cfg).schedule(traj(q, np.ones_like(g)), scene), len(q))).update(q)
    assert min(bare.samples[N - 1].distance) == pytest.approx(-DEPTH, abs=1e-5)


def _proposal(q, g, targets, scene) -> Proposal:
    return Proposal(RobotStateIn.create(q[0], g[0]), ArmTrajectory.create(targets[:, 0], g[:, 0]),
                    ArmTrajectory.create(targets[:, 1], g[:, 1]), 0.1, scene=scene)


def test_the_executor_keeps_an_allowed_touch_and_pushes_out_without_it(dual_model, descent):
    q, g, targets = descent
    scene = block_scene()
    plan = Executor(dual_model).plan(_proposal(q, g, targets, scene))
    assert plan.status is PlanStatus.UNCHANGED and plan.report_after.feasible
    # without the allowance the grasp cannot be planned at all: the block is wider than the open
    # gripper, so no motion that ends closed around it avoids the touch (every stage runs on the
    # executor's checks config: the projection and the fallback planner refuse it as well)
    strict = Executor(dual_model, ExecutorConfig(checks=CheckConfig(grasp_approach_depth=0.0)))
    plan0 = strict.plan(_proposal(q, g, targets, scene))
    assert not plan0.feasible
    c = plan0.report_before.check("collision")
    assert not c.passed and c.where["group"] == "grasp_approach" and c.worst == pytest.approx(-DEPTH, abs=1e-5)
    # a block the open gripper clears (80 mm) set 5 mm off centre: one pad 2 mm in. Allowed, the
    # plan keeps it; without the allowance the projection moves the hand off it
    off = block_scene(width=0.080, dy=0.005)
    assert Executor(dual_model).plan(_proposal(q, g, targets, off)).status is PlanStatus.UNCHANGED
    plan1 = strict.plan(_proposal(q, g, targets, off))
    assert plan1.status is PlanStatus.PROJECTED and plan1.report_after.feasible
    c1 = FeasibilityChecker(dual_model, CheckConfig(grasp_approach_depth=0.0)).evaluate(
        traj(plan1.path, g), off).check("collision")
    assert c1.passed and c1.worst >= 0.0
    assert strict.checker.schedule(traj(plan1.path, g), off).events[0]["event"] == "grasp"  # still grasped


def test_the_world_batch_honours_the_approach_of_each_row(dual_model, descent):
    """CollisionWorld.nearest_pairs_batch with the projection's per-step held dicts gives each
    row what nearest_pairs gives it (the allowance where the row approaches the block)."""
    from rotri_exec.geometry.world import CollisionWorld

    q, g, _ = descent
    scene = block_scene()
    world = CollisionWorld(dual_model, scene)
    held = held_per_step(FeasibilityChecker(dual_model).schedule(traj(q, g), scene), len(q))
    rows = [N - 5, N - 2, N - 1]
    batch = world.nearest_pairs_batch(q[rows], [held[t] for t in rows], threshold=0.05)
    for t, got in zip(rows, batch):
        want = world.nearest_pairs(q[t], held=held[t], threshold=0.05, approach=held[t].get("approach"))
        assert [(p.name_a, p.name_b, p.group, p.allowance) for p in got] == \
            [(p.name_a, p.name_b, p.group, p.allowance) for p in want]
        assert [p.distance for p in got] == pytest.approx([p.distance for p in want], abs=1e-9)
    pads = [p for p in batch[-1] if p.name_b == "block" and "finger" in p.name_a]
    assert pads and all(p.group == "grasp_approach" and p.allowance == pytest.approx(0.01) for p in pads)


def test_the_retreat_after_a_release_may_touch_what_was_let_go(dual_model, descent):
    """Down, close on the block, open and rise the same way: after the release the open pads
    overlap the block again (3 mm) while the TCP is within 20 mm of where it let go."""
    q, g, _ = descent
    up = q[::-1][1:]  # from the bottom back up (the bottom itself is the release step)
    qq = np.vstack([q, q[-1:], up])
    gg = np.vstack([g, np.tile([[1.0, 1.0]], (1 + len(up), 1))])
    rel = N + 1  # the gripper opens here
    s = FeasibilityChecker(dual_model).schedule(traj(qq, gg), block_scene())
    assert [(e["event"], e["step"]) for e in s.events] == [("grasp", N), ("release", rel)]
    # the open steps within 20 mm of the release TCP: 0, 0, 6, 12, 18 mm above it
    assert np.flatnonzero(s.approaching[:, 0] >= 0).tolist() == [N - 4, N - 3, N - 2, N - 1] + list(range(rel, rel + 5))
    c = collision(dual_model, qq, gg, block_scene())
    assert c.passed and c.details["approach_touch_depth"] == pytest.approx(DEPTH, abs=1e-5)
    c0 = collision(dual_model, qq, gg, block_scene(), grasp_approach_depth=0.0)
    assert not c0.passed and c0.where["group"] == "grasp_approach"


def test_an_object_between_the_fingers_at_the_start_may_be_touched_leaving_it(dual_model, descent):
    """Start at the bottom with the block between the open fingers but not held (a grasp the world
    refused), rise: the first steps may touch it; the same without the allowance collide."""
    q, _, _ = descent
    up = q[::-1][1:]
    for grip in (1.0, 0.0):  # open, or closed on nothing: the hand still around the block
        gg = np.full((len(up), 2), 1.0)
        gg[:, 0] = grip
        s = FeasibilityChecker(dual_model).schedule(traj(up, gg), block_scene())
        assert s.events == [] and np.flatnonzero(s.approaching[:, 0] >= 0).tolist() == [0, 1, 2, 3]
        c = collision(dual_model, up, gg, block_scene())
        assert c.passed and c.details["approach_touch_depth"] == pytest.approx(DEPTH, abs=1e-5)
        assert not collision(dual_model, up, gg, block_scene(), grasp_approach_depth=0.0,
                             start_contact_depth=0.0).passed
        # without the approach allowance the start contact allowance takes it: the touch the
        # trajectory starts in (3 mm) may last, no deeper than at the start plus contact_tol
        c = collision(dual_model, up, gg, block_scene(), grasp_approach_depth=0.0)
        depths = [x["depth"] for x in c.details["start_contacts"]]  # both fingers, 3 mm each
        assert c.passed and depths == pytest.approx([DEPTH] * len(depths), abs=1e-5) and len(depths) == 2
        assert all("block" in x["pair"] for x in c.details["start_contacts"])
        assert all(x["allowed"] == pytest.approx(DEPTH + 0.001, abs=1e-5) for x in c.details["start_contacts"])
    # a gripper that changes state ends the start window (closing here grasps the block instead)
    gg = np.ones((len(up), 2))
    gg[2:, 0] = 0.0
    s = FeasibilityChecker(dual_model).schedule(traj(up, gg), block_scene())
    assert np.flatnonzero(s.approaching[:, 0] >= 0).tolist() == [0, 1]


def test_two_held_objects_touching_is_resting_contact(dual_model):
    """A lid held by one arm on a jar held by the other: their pair is resting contact
    (held_support: a collision only below -contact_tol), as for a held object on a free one."""
    from rotri_exec.geometry.sets import GROUPS
    from rotri_exec.geometry.world import CollisionWorld

    scene = Scene.from_dict({"objects": [
        {"name": "jar", "shape": {"type": "cylinder", "radius": 0.03, "length": 0.12}, "pose": [0.4, 0, 0.06, 0, 0, 0, 1]},
        {"name": "lid", "shape": {"type": "cylinder", "radius": 0.034, "length": 0.025}, "pose": [0.4, 0, 0.132, 0, 0, 0, 1]}]})
    world = CollisionWorld(dual_model, scene)
    geo = world.geometry
    pair = {geo.object_index["jar"], geo.object_index["lid"]}
    for held in ({"left": ("jar", np.eye(4)), "right": ("lid", np.eye(4))}, {"left": ("jar", np.eye(4))}):
        lay = world.layout(held)
        groups = [GROUPS[g] for (a, b), g in zip(lay.pairs, lay.group) if {int(a), int(b)} == pair]
        assert groups == ["held_support"], held
