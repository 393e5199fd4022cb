"""MujocoSim: plans executed under contact physics (real MuJoCo, the generated MJCF)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from rotri_exec.backends import ExecutionStatus, create_backend
from rotri_exec.backends.mujoco_sim import MujocoConfig, MujocoSim
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.pipeline import Executor, default_scene
from rotri_exec.timing import TimeParameterizer, TimingConfig
from rotri_exec.types import JointTrajectory, TimedTrajectory

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def demo(dual_model):
    ex = Executor(dual_model)
    proposal = proposal_from_dict(load_file(ROOT / "examples" / "proposal_tray_lift.json"))
    scene = proposal.scene or default_scene(dual_model)
    plan = ex.plan(proposal, scene=scene)
    assert plan.feasible
    return plan, scene


def test_the_demo_plan_lifts_the_tray_in_physics(dual_model, demo):
    plan, scene = demo
    with create_backend("mujoco", dual_model, scene) as sim:
        rep = sim.execute(plan.timed)
    assert rep.status is ExecutionStatus.COMPLETED
    z0 = scene.object("tray").pose[2]
    assert rep.final_object_poses["tray"][2] - z0 > 0.15
    assert {(e.arm, e.object) for e in rep.events_of("grasp")} == {("left", "tray"), ("right", "tray")}
    assert (rep.held[-1] == 0).all()  # both grippers hold the tray (the only object) at the end
    assert rep.details["collisions"] == [] and rep.details["drops"] == []
    assert rep.details["tracking"]["tcp_max"] < 0.002  # the servo with feedforward tracks within 2 mm
    pads = [c for c in rep.details["contacts"] if "finger" in " ".join(c["pair"])]
    assert pads and all(c["force"] > 0 for c in pads)


def test_without_feedforward_the_servo_lags_far_behind(dual_model, demo):
    plan, scene = demo
    with MujocoSim(dual_model, scene, MujocoConfig(feedforward=False)) as sim:
        rep = sim.execute(plan.timed)
    assert rep.details["tracking"]["tcp_max"] > 0.01


def test_letting_go_at_the_top_is_a_drop(dual_model, demo):
    plan, scene = demo
    t = plan.timed
    g = t.gripper.copy()
    g[-20:] = 1.0  # both open at the top of the lift
    opened = dataclasses.replace(t, gripper=g)
    with MujocoSim(dual_model, scene) as sim:
        rep = sim.execute(opened)
    assert {e.arm for e in rep.events_of("release")} == {"left", "right"}
    assert [e.object for e in rep.events_of("drop")] == ["tray"]
    assert rep.final_object_poses["tray"][2] < 0.05  # it fell back to the table


def _straight(dual_model, q0, q1, n=20) -> TimedTrajectory:
    q = np.linspace(q0, q1, n)
    path = JointTrajectory(q, np.ones((n, 2)), None)
    res = TimeParameterizer(dual_model, TimingConfig()).parameterize(path)
    return res.timed


def test_an_arm_pressed_into_the_table_is_an_executed_collision(dual_model):
    from rotri_exec.ik import TrajectoryIK

    q0 = dual_model.home.copy()
    target = dual_model.tcp_poses(q0)[0].copy()
    target[2] = -0.03  # the left TCP 3 cm below the table top, straight down from home
    q1 = q0.copy()
    q1[:6] = TrajectoryIK(dual_model).solve_pose("left", target, q0[:6])[0]
    assert dual_model.tcp_poses(q1)[0, 2] < -0.02
    with MujocoSim(dual_model, None) as sim:
        rep = sim.execute(_straight(dual_model, q0, q1))
    pairs = [tuple(c["pair"]) for c in rep.details["collisions"]]
    assert any("table" in p and any(x.startswith("left_") for x in p) for p in pairs), pairs
    assert rep.events_of("collision")


def test_a_far_start_and_an_odd_rate_are_refused(dual_model, demo):
    plan, scene = demo
    with MujocoSim(dual_model, scene, q0=dual_model.home + 0.1) as sim:
        assert sim.execute(plan.timed).status is ExecutionStatus.REFUSED_START
    t = plan.timed
    odd = TimedTrajectory(np.arange(len(t.t)) / 300.0, t.q, t.qd, t.qdd, t.gripper, 300.0)
    with MujocoSim(dual_model, scene) as sim:
        assert sim.execute(odd).status is ExecutionStatus.REFUSED_PLAN


def test_physics_is_deterministic(dual_model, demo):
    plan, scene = demo
    runs = []
    for _ in range(2):
        with MujocoSim(dual_model, scene) as sim:
            runs.append(sim.execute(plan.timed))
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    np.testing.assert_array_equal(runs[0].objects["tray"], runs[1].objects["tray"])


def test_the_demo_command_in_physics_ends_on_success(tmp_path, capsys):
    from rotri_exec.cli import main

    rc = main(["demo", "--world", "mujoco", "--out", str(tmp_path), "--no-html"])
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and out[-1].strip().startswith("tray lifted by") and out[-1].endswith("SUCCESS"), out[-3:]
    assert any("mujoco" in line and "executed collisions 0" in line for line in out)
