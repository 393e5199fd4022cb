"""Objects carried on a held object: a box on a held bar rides along (real IK, model, coal).

The bar (the tray) of tests/test_checks_rotri.py lies on the table (top face at z = 0.04);
both grippers close on it at step GRASP and lift it. A 4 cm box either rests on its top face
(0.5 mm gap, within contact_tol) or stands on the table 2 cm beside it.
"""

import coal
import numpy as np
import pinocchio as pin
import pytest
from hard_cases.helpers import DOWN_X, line, pose, solve, traj

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.geometry.world import distance_request
from rotri_exec.grasping.carry import lowest_along, rests_on, top_face
from rotri_exec.grasping.schedule import GraspPhase, grasp_schedule
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import Scene, Shape

BAR = {"name": "bar", "shape": {"type": "box", "size": [0.06, 0.36, 0.04]}, "pose": [0.45, 0.0, 0.02, 0, 0, 0, 1]}
A = 0.04  # box edge [m]
GAP = 0.0005  # resting gap above the bar's top face [m]
ON_BAR = [0.45, 0.0, 0.04 + GAP + 0.5 * A, 0, 0, 0.0998334, 0.9950042]  # yawed 11.5 deg
BESIDE = [0.45 + 0.03 + 0.02 + 0.5 * A, 0.0, 0.5 * A, 0, 0, 0, 1]  # on the table, 2 cm from the bar's +x face
GRASP = 5


def box(p):
    return {"name": "box", "shape": {"type": "box", "size": [A, A, A]}, "pose": p}


def bar_moves(waypoints, arms=("left", "right")):
    """Approach and close on the bar at step GRASP, then move the bar centre through ``waypoints``
    (10 steps each). Returns targets [T, 2, 7] and grippers [T, 2] (an arm not in ``arms`` stays open)."""
    tg, gr = [], []
    closed = [0.0 if a in arms else 1.0 for a in ("left", "right")]
    for z in line(0.12, 0.02, GRASP):
        tg.append([pose([0.45, 0.15, z], DOWN_X), pose([0.45, -0.15, z], DOWN_X)])
        gr.append([1.0, 1.0])
    c = np.array([0.45, 0.0, 0.02])
    for _ in range(2):
        tg.append([pose(c + [0, 0.15, 0], DOWN_X), pose(c - [0, 0.15, 0], DOWN_X)])
        gr.append(closed)
    for w in waypoints:
        for p in line(c, w, 11)[1:]:
            tg.append([pose(p + [0, 0.15, 0], DOWN_X), pose(p - [0, 0.15, 0], DOWN_X)])
            gr.append(closed)
        c = np.asarray(w, float)
    return np.array(tg), np.array(gr)


@pytest.fixture(scope="module")
def lift(dual_model):
    tg, gr = bar_moves([[0.45, 0.0, 0.22]])
    return gr, solve(dual_model, tg)


@pytest.fixture(scope="module")
def sweep(dual_model):
    """Lift the bar 1 cm and slide it 12 cm along +x: through the box standing beside it."""
    tg, gr = bar_moves([[0.45, 0.0, 0.03], [0.57, 0.0, 0.03]])
    return gr, solve(dual_model, tg)


def test_resting_test_on_shapes():
    """top face and lowest point by hand: a box, a standing and a lying cylinder."""
    I = np.eye(4)
    n, h = top_face(Shape("box", (0.1, 0.2, 0.3)), I)
    assert n.tolist() == [0, 0, 1] and h == pytest.approx(0.15)
    flip = pose_to_matrix(np.array([0, 0, 0, 1.0, 0, 0, 0]))  # upside down: the top is local -z
    assert top_face(Shape("box", (0.1, 0.2, 0.3)), flip)[0].tolist() == [0, 0, -1]
    lying = pose_to_matrix(np.array([0, 0, 0, np.sqrt(0.5), 0, 0, np.sqrt(0.5)]))  # axis along world -y
    n, h = top_face(Shape("cylinder", (0.05, 0.3)), lying)
    np.testing.assert_allclose(lying[:3, :3] @ n, [0, 0, 1], atol=1e-12)
    assert h == pytest.approx(0.05)
    assert lowest_along(Shape("cylinder", (0.05, 0.3)), lying, np.array([0, 0, 1.0])) == pytest.approx(-0.05)
    # a 45-deg yawed unit cube: lowest along x is -sqrt(2)/2
    yaw = pose_to_matrix(np.array([0, 0, 0, 0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)]))
    assert lowest_along(Shape("box", (1.0, 1.0, 1.0)), yaw, np.array([1.0, 0, 0])) == pytest.approx(-np.sqrt(0.5))
    plate, P = Shape("box", (0.4, 0.4, 0.02)), I
    cube = Shape("box", (0.05, 0.05, 0.05))
    at = lambda x, y, z: pose_to_matrix(np.array([x, y, z, 0, 0, 0, 1.0]))
    assert rests_on(plate, P, cube, at(0, 0, 0.0355), 0.001, 0.2) is not None  # 0.5 mm gap
    assert rests_on(plate, P, cube, at(0, 0, 0.0375), 0.001, 0.2) is None  # 2.5 mm gap
    assert rests_on(plate, P, cube, at(0.2255, 0, 0.0), 0.001, 0.2) is None  # touching its side
    tilted = pose_to_matrix(np.array([0, 0, 0, np.sin(0.15), 0, 0, np.cos(0.15)]))  # 17 deg about x
    assert rests_on(plate, tilted, cube, tilted @ at(0, 0, 0.0355), 0.001, np.radians(10)) is None


def test_box_resting_on_the_lifted_bar_rides_and_is_no_collision(dual_model, lift):
    gr, q = lift
    sc = Scene.from_dict({"objects": [BAR, box(ON_BAR)]})
    sched = grasp_schedule(dual_model, traj(q, gr), sc)
    ib, ix = sched.names.index("bar"), sched.names.index("box")
    assert {"step": GRASP, "arm": None, "event": "carry", "object": "box", "carrier": "bar"} in sched.events
    assert np.all(sched.carrier[:GRASP, ix] == -1) and np.all(sched.carrier[GRASP:, ix] == ib)
    # the grasp-time relative pose, from the scene poses (an independent composition)
    rel = np.linalg.inv(pose_to_matrix(np.array(BAR["pose"], float))) @ pose_to_matrix(np.array(ON_BAR))
    bar = sched.object_poses[:, ib]
    np.testing.assert_allclose(sched.object_poses[GRASP:, ix], bar[GRASP:] @ rel, atol=1e-9)
    np.testing.assert_allclose(sched.object_poses[:GRASP + 1, ix], np.tile(pose_to_matrix(np.array(ON_BAR)), (GRASP + 1, 1, 1)),
                               atol=1e-9)
    assert sched.object_poses[-1, ix, 2, 3] == pytest.approx(ON_BAR[2] + 0.2, abs=5e-4)  # lifted with the bar
    rep = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), sc)
    c = rep.check("collision")
    assert c.passed, rep.summary()
    # bar vs box is not checked (the box rides on the bar); the box against the arms is (the fingers at y = +-0.15 m)
    assert c.details["groups"]["held"]["worst"] > 0.05
    assert rep.feasible


def test_box_beside_the_bar_stays_put_and_the_swept_bar_hits_it(dual_model, sweep):
    gr, q = sweep
    sc = Scene.from_dict({"objects": [BAR, box(BESIDE)]})
    sched = grasp_schedule(dual_model, traj(q, gr), sc)
    ix = sched.names.index("box")
    assert np.all(sched.carrier[:, ix] == -1) and not [e for e in sched.events if e["event"] == "carry"]
    np.testing.assert_allclose(sched.object_poses[:, ix], np.tile(pose_to_matrix(np.array(BESIDE, float)), (len(q), 1, 1)),
                               atol=1e-12)
    c = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), sc).check("collision")
    assert not c.passed
    assert sorted(c.where["pair"]) == ["bar", "box"] and c.where["group"] == "held_support"
    # the bar (x half-width 3 cm) fully overlaps the 4 cm box in x, and in z over [0.01, 0.04]
    assert c.details["penetration_depth"] == pytest.approx(0.03, abs=2e-3)
    assert GRASP + 2 + 10 < c.where["step"] < len(q)  # during the slide, not the 1 cm lift
    # the same sweep with the box riding on the bar: it moves with it, nothing collides
    on = Scene.from_dict({"objects": [BAR, box(ON_BAR)]})
    assert FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), on).check("collision").passed


def test_carried_box_against_the_other_arm_reports_the_pair(dual_model):
    """Left alone lifts the bar by 10 cm; the right arm then lowers an open finger into the riding box."""
    tg, gr = bar_moves([[0.45, 0.0, 0.12]], arms=("left",))
    # right TCP: from its place beside the bar, up and over to x = 0.45 + 0.043 (its -x finger over
    # the box centre), then down to z = 0.175: the finger (world z >= 0.167) dips 13 mm into the box
    # (top 0.1805) and stays clear of the bar (top 0.14)
    r0 = tg[-1, 1, :3]
    path = [line(r0, [0.493, -0.15, 0.3], 6)[1:], line([0.493, -0.15, 0.3], [0.493, 0.0, 0.3], 6)[1:],
            line([0.493, 0.0, 0.3], [0.493, 0.0, 0.175], 11)[1:]]
    extra = [[tg[-1, 0], pose(p, DOWN_X)] for p in np.concatenate(path)]
    tg = np.concatenate([tg, np.array(extra)])
    gr = np.concatenate([gr, np.tile([[0.0, 1.0]], (len(extra), 1))])
    q = solve(dual_model, tg)
    sc = Scene.from_dict({"objects": [BAR, box(ON_BAR)]})
    checker = FeasibilityChecker(dual_model)
    sched = checker.schedule(traj(q, gr), sc)
    assert np.all(sched.phase[GRASP:] == GraspPhase.LEFT)
    ix = sched.names.index("box")
    c = checker.evaluate(traj(q, gr, 0.1), sc).check("collision")
    assert not c.passed and c.where["group"] == "held"
    assert (c.where["step"], c.where["substep"]) == (len(q) - 1, 0)  # the finger goes deepest at the end
    # independent: every right-arm geometry against the box at its carried pose, by Pinocchio + coal
    data, gm = dual_model.model.createData(), dual_model.geom_model
    gd = pin.GeometryData(gm)
    pin.updateGeometryPlacements(dual_model.model, data, gm, gd, q[-1])
    Pb = sched.object_poses[-1, ix]
    Tb = coal.Transform3s(Pb[:3, :3], Pb[:3, 3])
    d = {g.name: coal.distance(g.geometry, coal.Transform3s(gd.oMg[i].rotation, gd.oMg[i].translation),
                               coal.Box(A, A, A), Tb, distance_request(), coal.DistanceResult())
         for i, g in enumerate(gm.geometryObjects) if g.name.startswith("right_")}
    name = min(d, key=d.get)
    assert "finger" in name and d[name] == pytest.approx(-0.0135, abs=2e-3)  # 13.5 mm deep (see above)
    assert sorted(c.where["pair"]) == sorted([name, "box"])
    assert c.worst == pytest.approx(d[name], abs=1e-6)
    # the Coal engine agrees with the kernel
    slow = FeasibilityChecker(dual_model, CheckConfig(fast=False)).evaluate(traj(q, gr, 0.1), sc).check("collision")
    assert slow.where["pair"] == c.where["pair"] and slow.worst == pytest.approx(c.worst, abs=1e-6)


def test_a_rider_falls_off_when_its_support_tilts(dual_model, lift):
    """The scene's bar is held from the start and rolled 21 deg about the x axis: the box stops riding."""
    _, q = lift
    T = len(q)
    tcp = np.tile(np.eye(4), (T, 2, 1, 1))  # a fake left TCP that rolls about x (TCP = bar frame)
    ang = np.linspace(0.0, np.radians(21.0), T)  # no step within float noise of 10 deg
    tcp[:, 0, 1, 1], tcp[:, 0, 1, 2], tcp[:, 0, 2, 1], tcp[:, 0, 2, 2] = np.cos(ang), -np.sin(ang), np.sin(ang), np.cos(ang)
    tcp[:, 0, :3, 3] = BAR["pose"][:3]
    tcp[:, 1] = np.eye(4)
    tcp[:, 1, :3, 3] = [0.45, -1.0, 0.5]  # the right TCP far away
    sc = Scene.from_dict({"objects": [BAR, box(ON_BAR)], "held": {"left": "bar", "right": None}})
    grip = np.tile([[0.0, 1.0]], (T, 1))
    sched = grasp_schedule(dual_model, traj(q, grip), sc, tcp=tcp)
    ix = sched.names.index("box")
    fell = [e for e in sched.events if e["event"] == "fell_off"]
    s = int(np.argmax(ang > np.radians(10.0)))  # the first step beyond 10 deg
    assert fell == [{"step": s, "arm": None, "event": "fell_off", "object": "box", "carrier": "bar"}]
    assert np.all(sched.carrier[:s, ix] == 0) and np.all(sched.carrier[s:, ix] == -1)
    # it follows the bar up to that step (as a released object), then stays where it was
    rel = np.linalg.inv(pose_to_matrix(np.array(BAR["pose"], float))) @ pose_to_matrix(np.array(ON_BAR))
    bar = sched.object_poses[:, sched.names.index("bar")]
    np.testing.assert_allclose(sched.object_poses[:s + 1, ix], bar[:s + 1] @ rel, atol=1e-9)
    np.testing.assert_allclose(sched.object_poses[s:, ix], np.tile(bar[s] @ rel, (T - s, 1, 1)), atol=1e-12)
    assert np.degrees(ang[s]) > 10.0 > np.degrees(ang[s - 1])
