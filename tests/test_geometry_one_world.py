"""The planner's state validity, the projection's distances and the checker ask one collision world:
on random configurations near scene objects they give the same signed distance (to 1e-6 m) and the
same in-collision verdict."""

import numpy as np
import pytest

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.ik import tcp_poses
from rotri_exec.planning import StateValidity
from rotri_exec.projection.kernel_proximity import KernelProximity
from rotri_exec.projection.proximity import RobotProximity, make_proximity
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import JointTrajectory, Scene, SceneObject, Shape

TIE = 1e-6  # [m] a distance this close to 0 may get either verdict


def _scene(model) -> Scene:
    """A box under the left gripper, a can beside the right one, a ball between the arms."""
    tcp = tcp_poses(model, model.home[None])[0]
    at = lambda p, dz: np.array([p[0], p[1], p[2] + dz, 0, 0, 0, 1.0])
    return Scene((SceneObject("box", Shape("box", (0.08, 0.06, 0.05)), at(tcp[0], -0.06)),
                  SceneObject("can", Shape("cylinder", (0.03, 0.12)), at(tcp[1] + [0.0, 0.06, 0, 0, 0, 0, 0], 0.0)),
                  SceneObject("ball", Shape("sphere", (0.04,)), at(0.5 * (tcp[0] + tcp[1]), 0.0))))


def _near(model, rng, n: int) -> np.ndarray:
    """Configurations around home whose grippers sweep through the objects (some penetrate)."""
    q = model.home + rng.normal(0.0, 0.12, (n, 12))
    return np.clip(q, model.lower, model.upper)


@pytest.fixture(scope="module")
def setup(dual_model):
    scene = _scene(dual_model)
    checker = FeasibilityChecker(dual_model, CheckConfig(start_contact_depth=0.0))
    return scene, checker


def test_checker_projection_and_planner_agree_near_objects(dual_model, setup, rng):
    scene, checker = setup
    Q = _near(dual_model, rng, 60)
    world = checker.world(scene)
    coal_source = make_proximity(dual_model, scene)  # its own world: Coal per pair
    kernel_source = KernelProximity(RobotProximity(dual_model), world)  # the checker's world, compiled
    validity = StateValidity(dual_model, 0.0, scene)  # the planner's, with no clearance
    verdicts = {True: 0, False: 0}
    for q in Q:
        traj = JointTrajectory.create(q[None])
        rep = checker.evaluate(traj, scene).check("collision")
        want = {g: v["worst"] for g, v in rep.details["groups"].items() if v["worst"] < 1.0}
        # the checker's holding state (an open hand near an object approaches it) for the projection
        sched = checker.schedule(traj, scene)
        held = {**sched.held_at(0), "approach": sched.approaching_at(0)}
        for source, threshold in ((coal_source, np.inf), (kernel_source, 1.0)):
            got: dict = {}
            for p in source.nearest_pairs(q, held, threshold):
                got[p.group] = min(got.get(p.group, np.inf), p.distance)
            got = {g: d for g, d in got.items() if d < 1.0}
            assert set(got) == set(want), (got, want)
            for g, d in want.items():
                assert abs(got[g] - d) < 1e-6, (g, got[g], d)
        d = min(want.values())
        if abs(d) > TIE:
            assert validity(q) == (d > 0.0), d
            verdicts[d > 0.0] += 1
    # the sample sees both verdicts, object pairs among the nearest
    assert verdicts[True] >= 5 and verdicts[False] >= 5, verdicts
    nearest = [coal_source.nearest_pairs(q, None, 0.01) for q in Q]
    assert any(p.name_b in scene.names for ps in nearest for p in ps)


def test_planner_and_projection_agree_with_a_held_object(dual_model, setup, rng):
    """The box held by the left gripper (no pairs with its fingers), a clearance on the robot's own
    pairs: the planner refuses exactly where a pair is closer than its margin."""
    scene, _ = setup
    tcp = pose_to_matrix(tcp_poses(dual_model, dual_model.home[None])[0, 0])
    held = {"left": ("box", np.linalg.inv(tcp) @ pose_to_matrix(scene.object("box").pose)), "right": None}
    world = CollisionWorld(dual_model, scene)
    validity = StateValidity(dual_model, 0.01, scene, held, world=world)
    source = make_proximity(dual_model, scene, world=world)
    robot = {"self_left", "self_right", "inter_arm", "table"}
    seen = {True: 0, False: 0}
    for q in _near(dual_model, rng, 60):
        pairs = source.nearest_pairs(q, held, 0.05)
        assert not any({p.name_a, p.name_b} & {"box"} and p.name_a.startswith("left_finger") for p in pairs)
        slack = min((p.distance - (0.01 if p.group in robot else 0.0) for p in pairs), default=np.inf)
        if abs(slack) > TIE:
            assert validity(q) == (slack > 0.0), slack
            seen[slack > 0.0] += 1
    assert seen[True] >= 5 and seen[False] >= 5, seen
