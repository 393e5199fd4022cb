"""Multi-part bodies (``Scene.attached``): the parts of a held body move with it, collide with
what they sweep through, and are its support when it is let go (real IK, model, coal).

The bar of tests/test_checks_carried.py is grasped by both arms and slid 12 cm along +x. A
"fin" (a 2 x 50 x 4 cm plate, 3 cm behind the bar's -x face, wider than the bar) is attached
to it; a post stands where the fin passes and the bar does not (beyond the bar's ends in y).
"""

import json

import numpy as np
import pytest
from hard_cases.helpers import drawer_held_by_right, traj
from test_checks_carried import BAR, bar_moves

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.checks.context import CheckContext
from rotri_exec.checks.release import ReleaseSupportCheck
from rotri_exec.exceptions import InvalidInput, ObjectNotFound
from rotri_exec.grasping.schedule import grasp_schedule
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import Scene

FIN = {"name": "fin", "shape": {"type": "box", "size": [0.02, 0.50, 0.04]}, "pose": [0.38, 0.0, 0.02, 0, 0, 0, 1]}
POST = {"name": "post", "shape": {"type": "box", "size": [0.02, 0.02, 0.06]}, "pose": [0.47, 0.22, 0.03, 0, 0, 0, 1]}


def scene(attached: bool, **extra) -> Scene:
    return Scene.from_dict({"objects": [BAR, FIN, POST], "attached": {"fin": "bar"} if attached else {}, **extra})


@pytest.fixture(scope="module")
def slide(dual_model):
    """Lift the bar 1 cm, slide it 12 cm along +x (the fin, 3 cm behind it, passes through the post)."""
    from hard_cases.helpers import solve

    tg, gr = bar_moves([[0.45, 0.0, 0.03], [0.57, 0.0, 0.03]])
    return gr, solve(dual_model, tg)


def test_scene_attachment_validated_and_round_trips():
    sc = Scene.from_dict({"objects": [BAR, FIN, POST], "attached": {"fin": "bar", "post": "fin"}})
    assert sc.rigid_group("bar") == {"fin", "post"} and sc.rigid_group("post") == {"bar", "fin"}  # transitive
    assert Scene.from_dict(sc.to_dict()).attached == sc.attached
    assert "attached" not in scene(False).to_dict()  # written only when there is one (older readers)
    assert scene(False).rigid_group("bar") == frozenset()
    with pytest.raises(ObjectNotFound, match="lid"):
        Scene.from_dict({"objects": [BAR], "attached": {"lid": "bar"}})
    with pytest.raises(InvalidInput, match="itself"):
        Scene.from_dict({"objects": [BAR], "attached": {"bar": "bar"}})
    with pytest.raises(InvalidInput, match="scene.attached"):
        Scene.from_dict({"objects": [BAR, FIN], "attached": [["fin", "bar"]]})


def test_the_wire_format_carries_the_attachment():
    from rotri_exec.service.models import Scene as WireScene

    wire = WireScene.model_validate({"objects": [BAR, FIN], "attached": {"fin": "bar"}})
    assert Scene.from_dict(wire.model_dump()).rigid_group("fin") == {"bar"}


def test_an_attached_part_moves_with_the_held_one_and_hits_what_it_sweeps(dual_model, slide):
    gr, q = slide
    sc = scene(True)
    sched = grasp_schedule(dual_model, traj(q, gr), sc)
    ib, ifin, ipost = (sched.names.index(n) for n in ("bar", "fin", "post"))
    grasp = next(e["step"] for e in sched.events if e["event"] == "grasp")
    assert {"step": grasp, "arm": None, "event": "carry", "object": "fin", "carrier": "bar"} in sched.events
    rel = np.linalg.inv(pose_to_matrix(np.array(BAR["pose"], float))) @ pose_to_matrix(np.array(FIN["pose"], float))
    np.testing.assert_allclose(sched.object_poses[grasp:, ifin], sched.object_poses[grasp:, ib] @ rel, atol=1e-9)
    assert sched.object_poses[-1, ifin, 0, 3] == pytest.approx(FIN["pose"][0] + 0.12, abs=1e-3)
    np.testing.assert_allclose(sched.object_poses[:, ipost], np.tile(pose_to_matrix(np.array(POST["pose"], float)),
                                                                     (len(q), 1, 1)), atol=1e-12)
    c = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), sc).check("collision")
    assert not c.passed and sorted(c.where["pair"]) == ["fin", "post"] and c.where["group"] == "held_support"
    # the fin passes right through the post: it goes in by the post's 2 cm extent across the fin's path
    assert c.details["penetration_depth"] == pytest.approx(0.02, abs=2e-3)
    # the same motion with the fin as a free object: it stays behind, and nothing the bar moves reaches the post
    free = grasp_schedule(dual_model, traj(q, gr), scene(False))
    np.testing.assert_allclose(free.object_poses[-1, ifin], pose_to_matrix(np.array(FIN["pose"], float)), atol=1e-12)
    assert FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), scene(False)).check("collision").passed


def _moved_and_let_go(dual_model, attached: bool):
    """The left holds the bar from the start, 10 cm above the table, with a leg attached under it
    reaching to 1 mm above the table; it moves the bar 10 cm along +x (a fake TCP), then opens."""
    T, dx = 12, 0.10
    bar = {**BAR, "pose": [0.45, 0.0, 0.12, 0, 0, 0, 1]}
    leg = {"name": "leg", "shape": {"type": "box", "size": [0.02, 0.02, 0.099]}, "pose": [0.45, 0.0, 0.0505, 0, 0, 0, 1]}
    sc = Scene.from_dict({"objects": [bar, leg], "held": {"left": "bar"}, "attached": {"leg": "bar"} if attached else {}})
    tcp = np.tile(np.eye(4), (T, 2, 1, 1))
    s = np.clip(np.arange(T) / (T - 4), 0.0, 1.0)  # there after T - 4 steps, then still while it opens
    tcp[:, 0, :3, 3] = np.array(bar["pose"][:3]) + dx * s[:, None] * [1, 0, 0]
    tcp[:, 1, :3, 3] = [0.45, -1.0, 0.5]  # the right TCP far away
    grip = np.tile([[0.0, 1.0]], (T, 1))
    grip[-2:, 0] = 1.0
    sched = grasp_schedule(dual_model, traj(np.tile(dual_model.home, (T, 1)), grip), sc, tcp=tcp)
    return sched, ReleaseSupportCheck(CheckConfig()).evaluate(CheckContext(schedule=sched, scene=sc,
                                                                          table_z=dual_model.table_top_z))


def test_a_body_let_go_by_one_part_rests_on_another(dual_model):
    sched, rep = _moved_and_let_go(dual_model, attached=True)
    assert [e["event"] for e in sched.events if e["arm"] is not None] == ["release"]
    ileg = sched.names.index("leg")
    assert sched.object_poses[-1, ileg, 0, 3] == pytest.approx(0.45 + 0.10, abs=1e-9)  # it came along
    assert rep.passed and rep.details["support"] == "table"
    assert rep.details["drop_height"] == pytest.approx(0.001, abs=1e-6)  # the leg's 1 mm, not the bar's 10 cm
    # the leg as a free object stays behind: the bar is let go 10 cm above the table, 6 cm beside the
    # leg's top; the leg is not below it, so the bar falls its 10 cm onto the table
    _, free = _moved_and_let_go(dual_model, attached=False)
    assert not free.passed and free.details["support"] == "table"
    assert free.details["drop_height"] == pytest.approx(0.10, abs=1e-3)


def test_the_drawer_pulled_by_its_handle_moves_whole_and_may_be_let_go(dual_model):
    """put_item_in_drawer's world as the executor sees it: the right pulls the handle 10 cm along the
    rail (a fake TCP) and opens; every drawer part moves by the same 10 cm, the cabinet stays, and the
    release is supported (measured from the whole drawer, not from the handle alone)."""
    w, sc, handle = drawer_held_by_right(dual_model)
    T = 12
    R = pose_to_matrix(handle)
    rail = pose_to_matrix(w.bodies["drawer"].pose)[:3, 0]
    tcp = np.tile(np.eye(4), (T, 2, 1, 1))
    tcp[:, 0] = pose_to_matrix(dual_model.tcp_poses(dual_model.home)[0])
    tcp[:, 1] = R
    tcp[:, 1, :3, 3] = R[:3, 3] - np.minimum(np.linspace(0.0, 0.11, T), 0.10)[:, None] * rail
    grip = np.tile([[1.0, 0.0]], (T, 1))
    grip[-1, 1] = 1.0
    sched = grasp_schedule(dual_model, traj(np.tile(dual_model.home, (T, 1)), grip), sc, tcp=tcp)
    moved = {n: sched.object_poses[-1, i, :3, 3] - sched.object_poses[0, i, :3, 3] for i, n in enumerate(sched.names)}
    for part in w.bodies["drawer"].parts:
        np.testing.assert_allclose(moved[part.name], -0.10 * rail, atol=1e-9)
    for part in w.bodies["cabinet"].parts:
        np.testing.assert_allclose(moved[part.name], 0.0, atol=1e-12)
    rep = ReleaseSupportCheck(CheckConfig()).evaluate(CheckContext(schedule=sched, scene=sc, table_z=dual_model.table_top_z))
    assert rep.details["releases"] == 1 and rep.passed
    assert rep.details["drop_height"] < 0.005  # the drawer's floor on its rail / the table
    alone = ReleaseSupportCheck(CheckConfig()).evaluate(CheckContext(
        schedule=grasp_schedule(dual_model, traj(np.tile(dual_model.home, (T, 1)), grip), Scene(sc.objects, sc.held), tcp=tcp),
        scene=Scene(sc.objects, sc.held), table_z=dual_model.table_top_z))
    assert not alone.passed  # the handle alone, 7 cm up and pulled away from the drawer: a drop


def test_two_hands_on_two_parts_of_one_body_are_one_bimanual_hold(dual_model, slide):
    """The bar's ends split into two parts attached to each other: each hand grasps one, and the
    schedule holds one body with both hands (phase BOTH), so the closure check sees them."""
    from rotri_exec.grasping.schedule import GraspPhase

    gr, q = slide
    half = lambda name, y: {"name": name, "shape": {"type": "box", "size": [0.06, 0.18, 0.04]},
                            "pose": [0.45, y, 0.02, 0, 0, 0, 1]}
    sc = Scene.from_dict({"objects": [half("bar_left", 0.09), half("bar_right", -0.09)],
                          "attached": {"bar_right": "bar_left"}})
    sched = grasp_schedule(dual_model, traj(q, gr), sc)
    grasp = next(e["step"] for e in sched.events if e["event"] == "grasp")
    assert np.all(sched.phase[grasp:] == GraspPhase.BOTH)
    il, ir = sched.names.index("bar_left"), sched.names.index("bar_right")
    assert np.all(sched.held[grasp:] == il)  # the left's part stands for the body
    rel = np.linalg.inv(pose_to_matrix(np.array(half("bar_left", 0.09)["pose"]))) @ pose_to_matrix(
        np.array(half("bar_right", -0.09)["pose"]))
    np.testing.assert_allclose(sched.object_poses[grasp:, ir], sched.object_poses[grasp:, il] @ rel, atol=1e-9)
    rep = FeasibilityChecker(dual_model).evaluate(traj(q, gr, 0.1), sc)
    assert rep.check("rotri_closure").passed  # the slide keeps both TCPs' relative pose (IK within 1 mm)
    # the right shoulder turned 0.05 rad after the grasp: the hands pull the body apart, and the
    # closure check sees it (as two separate holds it would not)
    q2 = q.copy()
    q2[grasp + 5:, 6] += 0.05
    bad = FeasibilityChecker(dual_model).evaluate(traj(q2, gr, 0.1), sc).check("rotri_closure")
    assert not bad.passed and bad.worst < 0


def test_scene_at_a_step_has_what_moved_and_what_is_held(dual_model):
    """``planning.splice.scene_at`` (the planner's scene at a replan start): the bar and its leg where the
    schedule carried them, held at a step before the release and let go after it."""
    from rotri_exec.planning.splice import scene_at

    sched, _ = _moved_and_let_go(dual_model, attached=True)
    sc = Scene.from_dict({"objects": [{**BAR, "pose": [0.45, 0.0, 0.12, 0, 0, 0, 1]},
                                      {"name": "leg", "shape": {"type": "box", "size": [0.02, 0.02, 0.099]},
                                       "pose": [0.45, 0.0, 0.0505, 0, 0, 0, 1]}],
                          "held": {"left": "bar"}, "attached": {"leg": "bar"}})
    rel = next(e["step"] for e in sched.events if e["event"] == "release")
    before, after = scene_at(sched, sc, rel - 1), scene_at(sched, sc, len(sched) - 1)
    assert before.held == {"left": "bar", "right": None} and after.held == {"left": None, "right": None}
    for s in (before, after):
        assert s.object("bar").pose[0] == pytest.approx(0.55, abs=1e-9)
        assert s.object("leg").pose[0] == pytest.approx(0.55, abs=1e-9) and s.attached == {"leg": "bar"}


def test_episode_attachments_round_trip_and_reach_the_audit(tmp_path, dual_model):
    """An episode's ``attached`` parts are written, read back, validated and in ``scene_at``, so an
    audit of a recorded drawer demonstration knows the handle is part of the drawer."""
    from rotri_exec.episodes import Episode, read_episode, write_episode

    box = {"type": "box", "size": [0.04, 0.04, 0.04]}
    objs = {"a": (box, np.tile([0.4, 0.2, 0.1, 0, 0, 0, 1.0], (3, 1))),
            "b": (box, np.tile([0.4, 0.25, 0.1, 0, 0, 0, 1.0], (3, 1)))}
    ep = Episode.create(q=np.tile(dual_model.home, (3, 1)), gripper=np.ones((3, 2)), rate_hz=20.0, objects=objs,
                        attached={"b": "a"})
    back = read_episode(write_episode(tmp_path / "e.h5", ep))
    assert back.attached == {"b": "a"} and back.scene_at(1).attached == {"b": "a"}
    assert read_episode(write_episode(tmp_path / "f.h5", Episode.create(
        q=np.tile(dual_model.home, (3, 1)), gripper=np.ones((3, 2)), rate_hz=20.0, objects=objs))).attached == {}
    with pytest.raises(InvalidInput, match="attached/b"):
        Episode.create(q=np.tile(dual_model.home, (3, 1)), gripper=np.ones((3, 2)), rate_hz=20.0, objects=objs,
                       attached={"b": "c"})


def test_a_recorded_drawer_demonstration_passes_its_audit(tmp_path):
    """The recorder writes the drawer's attachments: the expert's release of the handle after the
    pull (the drawer on its rail) is not a drop, and the audit passes every check (with the handle
    alone in the audit's scene, release_support would fail on every drawer demonstration)."""
    from rotri_exec.cli import main
    from rotri_exec.episodes import read_episode

    data = tmp_path / "demos"
    assert main(["demos", "--task", "put_item_in_drawer", "--episodes", "1", "--seed", "0", "--workers", "1",
                 "--no-progress", "--out", str(data)]) == 0
    (path,) = sorted(data.glob("*.hdf5"))
    ep = read_episode(path)
    drawer = {n for n in ep.objects if n.startswith("drawer")}
    assert drawer and set(ep.attached) | set(ep.attached.values()) == drawer
    rc = main(["audit", str(path), "--out", str(tmp_path / "rep"), "--workers", "1", "--no-progress", "--no-meshcat"])
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    failed = [f["check"] for e in rep["episodes"] for f in e["findings"] if not f["passed"]]
    assert rc == 0 and failed == []
