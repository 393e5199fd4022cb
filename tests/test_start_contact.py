"""A plan may start in a shallow contact and leave it (collision group ``start_contact``).

The left holds the box of tests/test_checks_release.py 10 cm above the table; a pillar stands
under it with its top ``depth`` into the box's bottom (the measured state: a held jar pushed a
few mm into the lid it carries, a finger left in a drawer that slipped). Real model, IK, Coal,
proxsuite, TOPP-RA: the executor end to end.
"""

import numpy as np
import pytest
from hard_cases.helpers import solve, traj
from test_checks_release import ABOVE_TCP, SIZE, _box, held_box

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import InvalidInput
from rotri_exec.pipeline import Executor, PlanStatus
from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn

HEIGHT = 0.10  # box bottom above the table [m]
T = 11


def start_in(model, depth: float, dz, extra=()):
    """(proposal: the left TCP moves along z by ``dz`` in T steps (or through the offsets ``dz``
    [n]), holding the box; its scene; q [n, 12]). ``extra``: more objects."""
    top = model.table_top_z + HEIGHT + depth
    pillar = _box("pillar", [0.40, 0.20, 0.5 * (model.table_top_z + top)], (0.05, 0.05, top - model.table_top_z))
    q, g, scene, tcp = held_box(model, HEIGHT, [pillar, *extra])
    offsets = np.linspace(0.0, dz, T) if np.ndim(dz) == 0 else np.asarray(dz, float)
    path = np.repeat(tcp[None], len(offsets), 0)
    path[:, 0, 2] += offsets
    g = np.tile([[0.0, 1.0]], (len(offsets), 1))
    prop = Proposal(RobotStateIn.create(q[0], g[0]), ArmTrajectory.create(path[:, 0], g[:, 0]),
                    ArmTrajectory.create(path[:, 1], g[:, 1]), 0.05, scene=scene)
    return prop, scene, solve(model, path, q[0])


def test_the_premise_box_and_pillar(dual_model):
    prop, scene, q = start_in(dual_model, 0.002, 0.05)
    assert scene.object("box").pose[2] == pytest.approx(dual_model.table_top_z + HEIGHT + 0.5 * SIZE[2])
    assert scene.object("box").pose[2] - ABOVE_TCP == pytest.approx(prop.left.pose[0, 2])
    off = FeasibilityChecker(dual_model, CheckConfig(start_contact_depth=0.0))
    col = off.evaluate(traj(q[:1], np.array([[0.0, 1.0]])), scene).check("collision")
    assert not col.passed and sorted(col.where["pair"]) == ["box", "pillar"]
    assert col.worst == pytest.approx(-0.002, abs=1e-6)  # 2 mm into it, beyond contact_tol (1 mm)


def test_a_plan_leaves_the_contact_it_starts_in(dual_model):
    prop, _, _ = start_in(dual_model, 0.002, 0.05)  # lift 5 cm off the pillar
    plan = Executor(dual_model).plan(prop)
    assert plan.feasible, plan.reason
    col = plan.report_after.check("collision")
    (c,) = col.details["start_contacts"]
    assert sorted(c["pair"]) == ["box", "pillar"] and c["depth"] == pytest.approx(0.002, abs=1e-6)
    assert c["group"] == "held_support" and c["allowed"] == pytest.approx(0.003, abs=1e-6)  # depth + contact_tol
    assert 0 < c["until_step"] < len(plan.timed.q) - 1  # separated on the way up
    # without the allowance the same measured state is refused before anything is planned
    ex = Executor(dual_model, ExecutorConfig(checks=CheckConfig(start_contact_depth=0.0)))
    with pytest.raises(InvalidInput, match="start configuration is in collision"):
        ex.plan(prop)


def test_a_plan_may_not_press_deeper_than_it_starts(dual_model):
    prop, scene, q = start_in(dual_model, 0.002, -0.01)  # lower the box 1 cm further into the pillar
    ch = FeasibilityChecker(dual_model)
    col = ch.evaluate(traj(q, np.tile([[0.0, 1.0]], (T, 1))), scene).check("collision")
    assert not col.passed and col.where["group"] == "start_contact"
    assert col.worst == pytest.approx(-0.012, abs=1e-4)  # 12 mm deep at the end
    assert col.details["start_contacts"][0]["until_step"] == T - 1  # never separated
    plan = Executor(dual_model).plan(prop)  # projected: never deeper than the start depth plus contact_tol
    assert plan.status is PlanStatus.PROJECTED, plan.reason
    d = ch.evaluate(plan.timed.as_joint_trajectory(), scene).check("collision")
    assert d.passed and d.details["groups"]["start_contact"]["worst"] >= -0.003 - 1e-6


def test_a_deep_start_collision_is_refused(dual_model):
    prop, _, _ = start_in(dual_model, 0.006, 0.05)  # 6 mm > start_contact_depth (5 mm)
    with pytest.raises(InvalidInput, match="start configuration is in collision"):
        Executor(dual_model).plan(prop)


def _check(model, q, scene):
    return FeasibilityChecker(model).evaluate(traj(q, np.tile([[0.0, 1.0]], (len(q), 1))), scene).check("collision")


def test_each_start_contact_keeps_its_own_depth(dual_model):
    """Box 1.5 mm into the pillar and 4 mm into a wall beside it, lowered 3 mm: the pillar pair goes
    to 4.5 mm, past its own 2.5 mm though within the wall's 5 mm: a collision of the pillar pair."""
    face = 0.40 + 0.5 * SIZE[0]  # the box's +x face
    z = dual_model.table_top_z + HEIGHT + 0.5 * SIZE[2]
    wall = _box("wall", [face - 0.004 + 0.02, 0.20, z], (0.04, 0.02, 0.04))  # between the pads (y +-25 mm)
    _, scene, q = start_in(dual_model, 0.0015, -0.003, [wall])
    col = _check(dual_model, q, scene)
    depths = {c["pair"][0] if c["pair"][0] != "box" else c["pair"][1]: c["depth"] for c in col.details["start_contacts"]}
    assert depths == pytest.approx({"pillar": 0.0015, "wall": 0.004}, abs=1e-6)
    assert not col.passed and sorted(col.where["pair"]) == ["box", "pillar"]
    assert col.worst == pytest.approx(-0.0045, abs=1e-4)
    _, scene, q = start_in(dual_model, 0.0015, -0.0009, [wall])  # 2.4 mm: within its own bound
    assert _check(dual_model, q, scene).passed


def test_a_start_contact_once_left_is_not_allowed_back(dual_model):
    """2 mm into the pillar, up 3 cm clear of it, back down 2.9 mm into it: the allowance ended
    when the pair separated, so the way back is a collision of its own group again."""
    down = np.concatenate([np.linspace(0.0, 0.03, 7), np.linspace(0.03, -0.0009, 8)[1:]])
    _, scene, q = start_in(dual_model, 0.002, down)
    col = _check(dual_model, q, scene)
    assert not col.passed and col.where["group"] == "held_support" and sorted(col.where["pair"]) == ["box", "pillar"]
    assert col.worst == pytest.approx(-0.0029, abs=1e-4)
    assert col.where["step"] == len(down) - 1
    up = np.linspace(0.0, 0.03, 7)  # only up: fine
    _, scene, q = start_in(dual_model, 0.002, up)
    assert _check(dual_model, q, scene).passed


def test_the_robot_may_not_start_inside_itself(dual_model):
    """An inter-arm collision at the start is no start contact, however shallow."""
    from rotri_exec.checks.collision import START_GROUPS
    from rotri_exec.geometry.sets import GROUP_ID

    assert not {GROUP_ID[g] for g in ("self_left", "self_right", "inter_arm")} & START_GROUPS


def test_an_audit_flags_a_recorded_start_contact(dual_model, tmp_path):
    """The allowance is the executor's, for its measured start: an offline audit judges a recorded
    episode's first step like every other (``start_contact_depth=0`` by default) and reports the
    2 mm contact there; ``--start-contact-depth 0.005`` excuses it as the executor would."""
    from rotri_exec.audit import AuditConfig, EpisodeAuditor
    from rotri_exec.audit.episode import audit_check_config
    from rotri_exec.cli import main
    from rotri_exec.episodes import Episode, list_refs, write_episode

    _, scene, q = start_in(dual_model, 0.002, 0.05)
    box, pillar = scene.object("box"), scene.object("pillar")
    box_path = np.repeat(box.pose[None], T, 0)
    box_path[:, 2] += np.linspace(0.0, 0.05, T)
    g = np.tile([[0.0, 1.0]], (T, 1))
    ep = Episode.create(q=q, gripper=g, rate_hz=20.0, held=np.tile([[0, -1]], (T, 1)), object="box",
                        objects={"box": (box.shape.to_dict(), box_path),
                                 "pillar": (pillar.shape.to_dict(), np.repeat(pillar.pose[None], T, 0))})
    (tmp_path / "data").mkdir()
    path = write_episode(tmp_path / "data" / "start.h5", ep)

    def collision(config):
        out = EpisodeAuditor(config).audit(next(list_refs([path])))
        (f,) = [f for f in out.findings if f.check == "collision"]
        return out, f

    assert AuditConfig().checks.start_contact_depth == 0.0  # one meaning of "the defaults" (manifests, resumes)
    out, f = collision(AuditConfig())
    assert out.status.value == "failed" and not f.passed and f.step == 0
    assert f.worst == pytest.approx(-0.002, abs=1e-5)
    out, f = collision(AuditConfig(checks=audit_check_config(start_contact_depth=0.005)))
    assert f.passed and out.status.value == "passed"
    args = [str(path.parent), "--workers", "1", "--no-progress", "--no-meshcat"]
    assert main(["audit", *args, "--out", str(tmp_path / "r0")]) == 1
    assert main(["audit", *args, "--out", str(tmp_path / "r5"), "--start-contact-depth", "0.005"]) == 0
