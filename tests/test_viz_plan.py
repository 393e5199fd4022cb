"""viz: a known plan's drawing -- tree paths, highlights against the report, playback, export."""

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from rotri_exec.exceptions import FormatVersionError, InvalidInput, NotFound, ShapeError
from rotri_exec.ik import tcp_poses
from rotri_exec.state import RobotState
from rotri_exec.types import TimedTrajectory
from rotri_exec.viz import (
    animate,
    close_viewer,
    export_html,
    from_plan_dict,
    highlight_pairs,
    html_nodes,
    offline_viewer,
    pairs_from_report,
    scene_nodes,
    scene_paths,
    server_viewer,
    show_plan,
    show_robot,
)
from rotri_exec.viz.animate import keyframe_indices
from rotri_exec.viz.demo import demo_plan, demo_proposal
from rotri_exec.viz.viewer import html_commands, node_matrix


@pytest.fixture(scope="module")
def plan(dual_model):
    return demo_plan(dual_model)


@pytest.fixture(scope="module")
def proposal(dual_model):
    return demo_proposal(dual_model)


@pytest.fixture(scope="module")
def drawn(dual_model, plan, proposal):
    vis = offline_viewer()
    out = show_plan(vis, dual_model, from_plan_dict(plan, dual_model, proposal))
    return vis, out


def _pinocchio_pair(model, q, a, b):
    """Distance and nearest points of a named pair by pinocchio's computeDistances (independent)."""
    names = [g.name for g in model.geom_model.geometryObjects]
    ia, ib = names.index(a), names.index(b)
    gm = pin.GeometryModel()
    for i in (ia, ib):
        gm.addGeometryObject(model.geom_model.geometryObjects[i])
    gm.addCollisionPair(pin.CollisionPair(0, 1))
    data, gd = model.model.createData(), pin.GeometryData(gm)
    pin.computeDistances(model.model, data, gm, gd, q)
    r = gd.distanceResults[0]
    return r.min_distance, np.stack([r.getNearestPoint1(), r.getNearestPoint2()])


def test_known_plan_report_is_a_real_collision(dual_model, plan):
    """The demo plan's report names the pair with the smallest distance, and it collides."""
    rep = plan["report_after"]
    (c,) = rep["checks"]
    step, (a, b) = c["where"]["step"], c["where"]["pair"]
    q = np.array(plan["q"])
    d, _w = _pinocchio_pair(dual_model, q[step], a, b)
    assert d < 0 and abs(d - c["worst"]) < 1e-6
    d_all = RobotState(dual_model, q[step]).compute_distances()
    assert abs(d_all.min() - d) < 1e-9
    # and the step before it is free for every pair (the first collision)
    assert RobotState(dual_model, q[step - 1]).compute_distances().min() >= 0


def test_known_plan_tree(drawn, dual_model, plan):
    vis, out = drawn
    paths = scene_paths(vis)
    nodes = set(scene_paths(vis, with_object=False))
    robot = {f"/robot/{g.name}" for g in dual_model.geom_model.geometryObjects[:dual_model.n_robot_geoms]}
    assert robot <= paths
    assert {"/scene/table", "/scene/objects/tray"} <= paths
    assert {f"/paths/{k}/{arm}" for k in ("proposed", "executed") for arm in ("left", "right")} <= paths
    assert {"/keyposes/0", "/keyposes/1", "/keyposes/2"} <= nodes and "/keyposes/3" not in nodes
    assert {"/keyposes/1/left/x", "/keyposes/1/right/z", "/keyposes/1/labels/left"} <= paths
    assert {"/rotri/triangle", "/rotri/edges/left_right", "/rotri/vertices/object"} <= nodes
    c = plan["report_after"]["checks"][0]["where"]["pair"]
    n = plan["report_after"]["near_misses"][0]["where"]["pair"]
    want = {f"{c[0]}--{c[1]}", f"{n[0]}--{n[1]}"}
    got = {p.split("/")[2] for p in paths if p.startswith("/highlights/") and not p.startswith("/highlights/before")}
    assert got == want
    assert out["step"] == plan["report_after"]["checks"][0]["where"]["step"]
    # the robot is drawn at that step
    st = RobotState(dual_model, np.array(plan["q"])[out["step"]])
    allnodes = scene_nodes(vis)
    i = [g.name for g in dual_model.geom_model.geometryObjects].index(c[0])
    np.testing.assert_allclose(node_matrix(allnodes[f"/meshcat/robot/{c[0]}"]), st.geom_data.oMg[i].homogeneous,
                               atol=1e-12)


def test_highlight_colours_and_witness_points(drawn, plan):
    vis, _out = drawn
    nodes = scene_nodes(vis)
    col = plan["report_after"]["checks"][0]
    a, b = col["where"]["pair"]
    key = f"/meshcat/highlights/{a}--{b}"
    for sub in ("a", "b"):
        mat = nodes[f"{key}/{sub}"]["object"]["object"]["materials"][0]
        assert mat["color"] == 0xFF0000 and mat["type"] == "MeshBasicMaterial"
    nm = plan["report_after"]["near_misses"][0]["where"]["pair"]
    mat = nodes[f"/meshcat/highlights/{nm[0]}--{nm[1]}/a"]["object"]["object"]["materials"][0]
    assert mat["color"] == 0xFF8C00
    w = np.array(col["where"]["witness"])
    for k, sub in enumerate(("a", "b")):
        np.testing.assert_allclose(node_matrix(nodes[f"{key}/witness/{sub}"])[:3, 3], w[k], atol=1e-12)
    line = node_matrix(nodes[f"{key}/witness/line"])
    np.testing.assert_allclose((line @ [1, 0, 0, 1])[:3], w[1], atol=1e-5)


def test_witness_points_computed_when_the_report_has_none(dual_model, plan):
    """A checker report without witness points (and with link names) gets coal's, which
    match pinocchio's computeDistances for the same pair."""
    col = plan["report_after"]["checks"][0]
    a, b = col["where"]["pair"]
    step = col["where"]["step"]
    bare = {"format": "rotri-report/1", "feasible": False, "near_misses": [],
            "checks": [{"name": "collision", "passed": False, "worst": col["worst"], "unit": "m",
                        "where": {"step": step, "pair": [a, b]}, "margin": 0.01}]}
    vis = offline_viewer()
    q = np.array(plan["q"])
    (h,) = highlight_pairs(vis, dual_model, bare, q)
    d, w = _pinocchio_pair(dual_model, q[step], a, b)
    np.testing.assert_allclose(h.witness, w, atol=1e-6)
    # with link names instead of geometry names, the closest primitives of the links are found
    links = {"format": "rotri-report/1", "near_misses": [],
             "checks": [{"name": "collision", "passed": False, "where": {"step": step, "pair": [
                 dual_model.link_of([g.name for g in dual_model.geom_model.geometryObjects].index(a)),
                 dual_model.link_of([g.name for g in dual_model.geom_model.geometryObjects].index(b))]}}]}
    (h2,) = highlight_pairs(vis, dual_model, links, q)
    assert abs(h2.distance - d) < 1e-9
    # no step: the closest step of the pair is searched
    nostep = {"format": "rotri-report/1", "checks": [{"name": "collision", "passed": False,
                                                      "where": {"pair": [a, b]}}]}
    (h3,) = highlight_pairs(vis, dual_model, nostep, q)
    dists = [_pinocchio_pair(dual_model, qi, a, b)[0] for qi in q]
    assert h3.step == int(np.argmin(dists))


def test_report_parsing(plan):
    hits = pairs_from_report(plan["report_after"])
    assert [(h.kind, h.step) for h in hits] == [("collision", 48.0), ("near_miss", 48.0)] or \
        sorted(h.kind for h in hits) == ["collision", "near_miss"]
    # the checker's layout: a collision check with per-group worst pairs, near misses with "value"
    rep = {"format": "rotri-report/1", "checks": [
        {"name": "joint_limits", "passed": False, "worst": -0.1, "where": {"step": 3, "arm": "left"}},
        {"name": "collision", "passed": False, "worst": -0.004, "where": {"step": 7, "substep": 2, "pair": ["x", "y"]},
         "details": {"groups": {"inter_arm": {"worst": -0.004, "pair": ["x", "y"]},
                                "table": {"worst": -0.001, "pair": ["z", "table"]},
                                "self_left": {"worst": 0.05, "pair": ["u", "v"]}}}}],
        "near_misses": [{"name": "collision", "value": 0.004, "margin": 0.01, "where": {"step": 9, "pair": ["u", "v"]}},
                        {"name": "collision", "value": 0.002, "margin": 0.01, "where": {"step": 2, "pair": ["y", "x"]}}]}
    hits = {frozenset((h.a, h.b)): h for h in pairs_from_report(rep)}
    assert set(hits) == {frozenset("xy"), frozenset(("z", "table")), frozenset("uv")}
    assert hits[frozenset("xy")].kind == "collision" and hits[frozenset("xy")].swept
    assert hits[frozenset("xy")].step == 7 and hits[frozenset("xy")].distance == -0.004
    assert hits[frozenset("uv")].kind == "near_miss" and hits[frozenset("uv")].distance == 0.004
    with pytest.raises(InvalidInput):
        pairs_from_report({"format": "rotri-report/2"})
    with pytest.raises(InvalidInput):
        pairs_from_report({"format": "rotri-report/1", "checks": [{"passed": False, "where": {"pair": ["a"]}}]})


def test_unknown_pair_name_lists_the_valid_ones(dual_model, plan):
    rep = {"format": "rotri-report/1", "checks": [{"name": "c", "passed": False,
                                                   "where": {"step": 0, "pair": ["left_link9", "table"]}}]}
    with pytest.raises(NotFound, match="left_link3_capsule1"):
        highlight_pairs(offline_viewer(), dual_model, rep, np.array(plan["q"]))


def test_playback_keyframes_are_exact_samples_at_real_time(dual_model, plan):
    q = np.array(plan["q"])
    N = len(q)
    rate = 100.0
    timed = TimedTrajectory(t=np.arange(N) / rate, q=q, qd=np.zeros_like(q), qdd=np.zeros_like(q),
                            gripper=np.ones((N, 2)), rate_hz=rate)
    vis = offline_viewer()
    show_robot(vis, dual_model, q[0])
    idx = animate(vis, dual_model, timed, fps=30.0, rotri_object="tray")
    assert idx[0] == 0 and idx[-1] == N - 1
    # each 1/30 s tick is served by the first sample at or after it (within one 10 ms sample)
    ticks = np.arange(0.0, timed.t[-1] + 1e-12, 1 / 30)
    kept = timed.t[idx]
    for tick in ticks:
        assert np.any((kept >= tick - 1e-9) & (kept < tick + 1 / rate - 1e-9))
    assert len(idx) <= len(ticks) + 1
    root = scene_nodes(vis)["/"]["animation"]
    clips = {a["path"]: a["clip"] for a in root["animations"]}
    name = "left_link3_capsule1"
    clip = clips[f"/meshcat/robot/{name}"]
    assert clip["fps"] == 30.0
    tracks = {t["name"]: t for t in clip["tracks"]}
    times = np.array([k["time"] for k in tracks[".position"]["keys"]])
    np.testing.assert_allclose(times / clip["fps"], timed.t[idx], atol=1e-12)  # real time
    gi = [g.name for g in dual_model.geom_model.geometryObjects].index(name)
    st = RobotState(dual_model)
    for k, i in enumerate(idx):
        st.update(q[i])
        np.testing.assert_allclose(tracks[".position"]["keys"][k]["value"], st.geom_data.oMg[gi].translation,
                                   atol=1e-12)
    # every robot primitive, the objects and the RoTri nodes are animated
    want = {f"/meshcat/robot/{g.name}" for g in dual_model.geom_model.geometryObjects[:dual_model.n_robot_geoms]}
    assert want | {"/meshcat/scene/objects/tray", "/meshcat/rotri/triangle", "/meshcat/rotri/triangle/face"} <= \
        set(clips)
    assert ".scale" in {t["name"] for t in clips["/meshcat/rotri/triangle"]["tracks"]}
    # the static page's step slider: 0 .. N-1, seeking to each sample's time
    import re

    (ctl,) = [c for c in html_commands(vis.window.get_scene()) if c["type"] == "set_control"]
    assert (ctl["name"], ctl["min"], ctl["max"], ctl["step"]) == ("step", 0, N - 1, 1)
    times = np.array([float(x) for x in re.search(r"const t = \[([^\]]*)\]", ctl["callback"]).group(1).split(",")])
    np.testing.assert_allclose(times, timed.t - timed.t[0], atol=1e-6)
    with pytest.raises(InvalidInput):
        keyframe_indices(np.array([0.0, 0.1, 0.1]), 30.0)
    with pytest.raises(InvalidInput):
        animate(vis, dual_model, timed, rotri_object="mug")


def test_held_tray_moves_with_the_grippers_in_the_animation(dual_model, plan):
    q = np.array(plan["q"])
    d = dict(plan, scene={"objects": [{"name": "tray", "shape": {"type": "box", "size": [0.1, 0.1, 0.02]},
                                       "pose": [0.4, 0.3, 0.2, 0, 0, 0, 1]}], "held": {"left": "tray"}},
             gripper=np.zeros((len(q), 2)).tolist())
    view = from_plan_dict(d, dual_model)
    vis = offline_viewer()
    show_plan(vis, dual_model, view, step=0)
    clip = {a["path"]: a["clip"] for a in scene_nodes(vis)["/"]["animation"]["animations"]}["/meshcat/scene/objects/tray"]
    pos = np.array([k["value"] for k in {t["name"]: t for t in clip["tracks"]}[".position"]["keys"]])
    idx = keyframe_indices(view.t, 30.0)
    tcp = tcp_poses(dual_model, q)[idx, 0, :3]
    off = pos - tcp
    assert np.ptp(np.linalg.norm(off, axis=1)) < 1e-9  # rigid (distance to the TCP is constant)
    assert np.linalg.norm(pos[-1] - pos[0]) > 0.1  # and it did move


def test_export_is_self_contained_and_replays_the_same_tree(tmp_path, drawn):
    vis, _ = drawn
    out = export_html(vis, tmp_path / "plan.html")
    html = out.read_text()
    assert "<script src" not in html and "http://" not in html.split("<script>")[0]
    assert "MeshCat.Viewer" in html
    replay = html_nodes(html)
    live = scene_nodes(vis)
    assert set(replay) == set(live)
    for p in live:
        a, b = node_matrix(live[p]), node_matrix(replay[p])
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    assert any(c["type"] == "set_animation" for c in html_commands(html))


def test_server_viewer_builds_the_same_tree(dual_model, plan, proposal):
    """The real meshcat server (zmq subprocess on localhost) ends up with the same scene."""
    view = from_plan_dict(plan, dual_model, proposal)
    off = offline_viewer()
    show_plan(off, dual_model, view, playback=False)
    vis = server_viewer()
    try:
        assert vis.url().startswith("http://127.0.0.1:")
        show_plan(vis, dual_model, view, playback=False)
        served = html_nodes(vis.static_html())
    finally:
        close_viewer(vis)
    assert vis.window.server_proc.poll() is not None  # stopped
    assert set(served) == set(scene_nodes(off))


def test_bad_plan_documents(dual_model, plan):
    with pytest.raises(FormatVersionError):
        from_plan_dict(dict(plan, format="rotri-plan/2"), dual_model)
    with pytest.raises(ShapeError):
        from_plan_dict(dict(plan, q=np.zeros((5, 11)).tolist()), dual_model)
    with pytest.raises(InvalidInput, match="t"):
        from_plan_dict({k: v for k, v in plan.items() if k != "t"}, dual_model)
    with pytest.raises(InvalidInput):
        from_plan_dict(dict(plan, q=[[float("nan")] * 12] * 60), dual_model)
    with pytest.raises(FormatVersionError):
        from_plan_dict(dict(plan, report_after={"format": "x"}), dual_model)


def test_cli_view_html(tmp_path, dual_model, plan, proposal):
    from rotri_exec import formats

    pf, qf = tmp_path / "plan.json", tmp_path / "proposal.json"
    pf.write_text(formats.dumps(plan))
    qf.write_text(formats.dumps(formats.proposal_to_dict(proposal)))
    out = tmp_path / "v.html"
    cmd = [sys.executable, "-m", "rotri_exec.cli", "view", str(pf), "--proposal", str(qf), "--html", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    assert "showing step 48" in r.stdout and "collision" in r.stdout
    paths = {p[len("/meshcat"):] for p, n in html_nodes(out.read_text()).items() if n["object"]}
    assert "/paths/proposed/left" in paths and "/robot/left_link3_capsule1" in paths
    # a proposal on its own
    r = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "view", str(qf), "--html", str(out)],
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    # bad input: exit 2 with the field named
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(dict(plan, q=[[0.0] * 11])))
    r = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "view", str(bad), "--html", str(out)],
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 2 and "q" in r.stderr


def test_highlighted_pairs_match_the_checkers_report(dual_model):
    """The real checker on the demo trajectory: every colliding group's pair is
    highlighted in red at the checker's step, with the checker's distance."""
    checks = pytest.importorskip("rotri_exec.checks")
    from rotri_exec.types import JointTrajectory
    from rotri_exec.viz.demo import demo_trajectory
    from rotri_exec.viz.held import default_scene

    q = demo_trajectory(dual_model)
    scene = default_scene(dual_model)
    report = checks.FeasibilityChecker(dual_model, checks.CheckConfig()).evaluate(
        JointTrajectory.create(q, dt=0.02), scene, None).to_dict()
    col = next(c for c in report["checks"] if c["name"] == "collision")
    assert not col["passed"]
    want = {frozenset(col["where"]["pair"])}
    want |= {frozenset(g["pair"]) for g in col["details"]["groups"].values() if g["worst"] < 0}
    want_near = {frozenset(n["where"]["pair"]) for n in report["near_misses"] if n["where"].get("pair")}
    vis = offline_viewer()
    hits = highlight_pairs(vis, dual_model, report, q, scene)
    assert {frozenset((h.a, h.b)) for h in hits if h.kind == "collision"} == want
    assert {frozenset((h.a, h.b)) for h in hits if h.kind == "near_miss"} == want_near - want
    worst = next(h for h in hits if frozenset((h.a, h.b)) == frozenset(col["where"]["pair"]))
    assert worst.step == col["where"]["step"]
    d, _ = _pinocchio_pair(dual_model, q[col["where"]["step"]], worst.a, worst.b)
    assert abs(d - col["worst"]) < 1e-6
    paths = scene_paths(vis)
    assert f"/highlights/{worst.key}/a" in paths and f"/highlights/{worst.key}/witness/line" in paths


def test_infeasible_plan_draws_its_path_and_the_report_before(dual_model, plan, proposal):
    """The executor's infeasible plan has no timed q; its ``path`` (what report_before
    indexes) is drawn and report_before highlighted on it."""
    d = dict(plan, q=[], t=[], qd=[], qdd=[], gripper=[], path=plan["q"], report_after=None,
             status="infeasible")
    vis = offline_viewer()
    out = show_plan(vis, dual_model, from_plan_dict(d, dual_model))
    col = plan["report_before"]["checks"][0]
    assert out["step"] == col["where"]["step"]
    a, b = col["where"]["pair"]
    assert {f"/highlights/{a}--{b}/a", f"/highlights/{a}--{b}/b"} <= scene_paths(vis)
    # both reports: the one before goes under /highlights/before, with ghosts on the
    # proposal's IK path (recomputed: the demo plan's q is that IK path)
    d2 = dict(plan, path=plan["q"])
    view2 = from_plan_dict(d2, dual_model, proposal)
    np.testing.assert_allclose(view2.q_before, np.array(plan["q"]), atol=1e-12)
    vis2 = offline_viewer()
    out2 = show_plan(vis2, dual_model, view2)
    assert f"/highlights/before/{a}--{b}/a" in scene_paths(vis2)
    assert {h.key for h in out2["pairs_before"]} == {h.key for h in out2["pairs"]}
    # without the proposal, the steps of report_before cannot be placed: witness points only
    vis3 = offline_viewer()
    show_plan(vis3, dual_model, from_plan_dict(d2, dual_model))
    p3 = scene_paths(vis3)
    assert f"/highlights/before/{a}--{b}/witness/line" in p3 and f"/highlights/before/{a}--{b}/a" not in p3
    with pytest.raises(InvalidInput, match="nothing to draw"):
        from_plan_dict(dict(plan, q=[], t=[], path=None), dual_model)


def test_table_contact_is_a_patch_and_touching_groups_are_not_collisions(dual_model, plan):
    q = np.array(plan["q"])
    rep = {"format": "rotri-report/1", "checks": [{
        "name": "collision", "passed": False, "worst": -0.01,
        "where": {"step": 0, "substep": 0, "pair": ["right_finger1_box", "table"]},
        "details": {"groups": {"held_support": {"worst": -2e-12, "step": 0, "pair": ["table", "tray"]}}}}]}
    vis = offline_viewer()
    hits = highlight_pairs(vis, dual_model, rep, q)
    assert [h.key for h in hits] == ["right_finger1_box--table"]
    nodes = scene_nodes(vis)
    patch = nodes["/meshcat/highlights/right_finger1_box--table/b"]
    g = patch["object"]["object"]["geometries"][0]
    assert max(g["width"], g["height"], g["depth"]) <= 0.12 + 1e-12  # not the 1.4 m table
    np.testing.assert_allclose(node_matrix(patch)[:3, 3], hits[0].witness[1], atol=1e-12)
    assert abs(hits[0].witness[1][2] - dual_model.table_top_z) < 1e-9  # on the table top


def test_export_plan_html_of_an_executor_plan_object(tmp_path, dual_model, proposal):
    """What `rotri-exec demo` calls: a rotri_exec.plan.Plan with the checker's reports."""
    checks = pytest.importorskip("rotri_exec.checks")
    plan_mod = pytest.importorskip("rotri_exec.plan")
    from rotri_exec.types import JointTrajectory
    from rotri_exec.viz import export_plan_html
    from rotri_exec.viz.demo import demo_trajectory
    from rotri_exec.viz.held import default_scene

    q = demo_trajectory(dual_model)
    scene = default_scene(dual_model)
    report = checks.FeasibilityChecker(dual_model, checks.CheckConfig()).evaluate(
        JointTrajectory.create(q, dt=0.02), scene, None)
    N = len(q)
    timed = TimedTrajectory(t=np.arange(N) * 0.02, q=q, qd=np.zeros_like(q), qdd=np.zeros_like(q),
                            gripper=np.ones((N, 2)), rate_hz=50.0)
    plan = plan_mod.Plan(plan_mod.PlanStatus.INFEASIBLE, "test", timed=timed, path=q,
                         report_before=report, report_after=report)
    out = export_plan_html(dual_model, plan, proposal, scene, tmp_path / "plan.html")
    nodes = html_nodes(out.read_text())
    pair = report.check("collision").where["pair"]
    assert f"/meshcat/highlights/{pair[0]}--{pair[1]}/a" in nodes
    assert f"/meshcat/highlights/before/{pair[0]}--{pair[1]}/a" in nodes
    assert "/meshcat/paths/proposed/left" in nodes and "/meshcat/keyposes/2/left" in nodes


def test_pair_with_the_held_object_is_drawn_where_the_object_is(dual_model, plan):
    from rotri_exec.spatial import pose_to_matrix
    from rotri_exec.viz.held import object_trajectories

    q = np.array(plan["q"])
    scene = {"objects": [{"name": "box", "shape": {"type": "box", "size": [0.05, 0.05, 0.05]},
                          "pose": [0.35, 0.3, 0.18, 0, 0, 0, 1]}], "held": {"left": "box"}}
    step = 40
    rep = {"format": "rotri-report/1", "checks": [{"name": "collision", "passed": False, "worst": -0.001,
                                                   "where": {"step": step, "pair": ["right_finger1_box", "box"]}}]}
    d = dict(plan, scene=scene, gripper=np.zeros((len(q), 2)).tolist(), report_after=rep)
    view = from_plan_dict(d, dual_model)
    vis = offline_viewer()
    show_plan(vis, dual_model, view, playback=False)
    poses, _ = object_trajectories(view.scene, tcp_poses(dual_model, q), view.gripper)
    ghost = node_matrix(scene_nodes(vis)["/meshcat/highlights/right_finger1_box--box/b"])
    np.testing.assert_allclose(ghost, pose_to_matrix(poses["box"][step]), atol=1e-12)
    assert np.linalg.norm(poses["box"][step, :3] - poses["box"][0, :3]) > 0.05  # it moved with the gripper


def test_a_collision_with_a_cylinder_object_is_highlighted(dual_model):
    """A wrist inside a cylinder (the lift_lid jar's shape): the failure page draws the pair
    (meshcat's cylinder has a top and a bottom radius, no ``radius``) with the checker's distance."""
    from rotri_exec.checks import FeasibilityChecker
    from rotri_exec.types import JointTrajectory, Scene

    q = dual_model.home.copy()
    p = tcp_poses(dual_model, q[None])[0, 0, :3]
    scene = Scene.from_dict({"objects": [{"name": "jar", "shape": {"type": "cylinder", "radius": 0.10, "length": 0.12},
                                          "pose": list(p) + [0, 0, 0, 1]}]})
    rep = FeasibilityChecker(dual_model).evaluate(JointTrajectory.create(q[None]), scene)
    col = rep.check("collision")
    assert not col.passed and "jar" in col.where["pair"]
    hits = highlight_pairs(offline_viewer(), dual_model, rep.to_dict(), q[None], scene)
    jar = [h for h in hits if "jar" in (h.a, h.b)]
    assert jar and min(h.distance for h in jar) == pytest.approx(col.worst, abs=1e-6)
