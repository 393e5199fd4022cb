"""The kinematic world's rules on hand-built cases: grasp sites, closure drift, tilt, squeeze,
rail, stuck lid, buttons; and the fast single-pose math against rotri_exec.spatial."""

import numpy as np
import pytest

from rotri_exec import spatial
from rotri_exec.grasping.holds import FINGERTIP, HoldConfig
from rotri_exec.tasks import fastpose as fp
from rotri_exec.tasks.lift_ball import SQUEEZE, LiftBall

SLIP_TOL, SQUEEZE_TOL = HoldConfig().slip_tol, HoldConfig().press_max
from rotri_exec.tasks.lift_lid import LiftLid
from rotri_exec.tasks.lift_tray import INSERT, LiftTray
from rotri_exec.tasks.push_buttons import CAP_H, PushButtons
from rotri_exec.tasks.put_item_in_drawer import TRAVEL, PutItemInDrawer
from rotri_exec.tasks.world import REST_GAP, World, tilt

OPEN, CLOSED = np.ones(2), np.zeros(2)


def random_poses(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.concatenate([rng.uniform(-1, 1, (n, 3)), spatial.canonicalize_quat(q)], 1)


def test_fast_pose_math_agrees_with_spatial(rng):
    A, B = random_poses(rng, 50), random_poses(rng, 50)
    for a, b in zip(A, B):
        assert np.allclose(fp.pmul(a, b), spatial.pose_mul(a, b), atol=1e-12)
        assert np.allclose(fp.pinv(a), spatial.pose_inv(a), atol=1e-12)
        assert fp.angle(a[3:], b[3:]) == pytest.approx(float(spatial.rotation_angle(a[3:], b[3:])), abs=1e-9)
        z = spatial.quat_rotate(a[3:], np.array([0.0, 0, 1]))
        assert fp.tilt(a[3:]) == pytest.approx(np.arccos(np.clip(z[2], -1, 1)), abs=1e-9)


def tray_world(seed=0):
    task = LiftTray()
    inst = task.sample(seed)
    w = World(task, inst.bodies)
    tray = w.bodies["tray"]
    grasp = np.stack([tray.site_pose("end_left"), tray.site_pose("end_right")])
    w.step(grasp, OPEN)
    w.step(grasp, CLOSED)
    return task, w, grasp


def test_closing_on_the_plate_grasps_and_closing_beyond_its_end_does_not():
    task, w, grasp = tray_world()
    assert set(w.holders("tray")) == {"left", "right"}
    assert w.riders["item"][0] == "tray"
    for shift, held in ((np.array([0.0, 0.0, 0.02]), True),  # 2 cm above: the open fingers still span the plate
                        (None, False)):  # drawn back out of the plate's end: the pads close on air
        w2 = World(task, task.sample(0).bodies)
        off = grasp.copy()
        for a in range(2):
            approach = spatial.quat_rotate(grasp[a, 3:], np.array([0.0, 0.0, 1.0]))
            off[a, :3] += shift if shift is not None else -(INSERT + 0.01) * approach
        w2.step(off, OPEN)
        w2.step(off, CLOSED)
        assert (w2.holders("tray") == ("left", "right")) == held


def test_gripper_state_reads_the_binary_grippers_not_the_command():
    task = LiftTray()
    w = World(task, task.sample(0).bodies)
    tray = w.bodies["tray"]
    grasp = np.stack([tray.site_pose("end_left"), tray.site_pose("end_right")])
    w.step(grasp, np.array([0.9, 0.7]))
    assert w.gripper_state.tolist() == [1.0, 1.0]
    w.step(grasp, np.array([0.3, 0.6]))  # left closes (below 0.5) on its site, right stays open
    assert w.gripper_state.tolist() == [0.0, 1.0]
    assert w.holders("tray") == ("left",)
    w.step(grasp, np.array([0.49, 0.1]))
    assert w.gripper_state.tolist() == [0.0, 0.0]


def test_level_lift_carries_tray_and_item_exactly():
    _, w, grasp = tray_world()
    item0, tray0 = w.bodies["item"].pose.copy(), w.bodies["tray"].pose.copy()
    up = grasp.copy()
    up[:, 2] += 0.2
    w.step(up, CLOSED)
    assert np.allclose(w.bodies["tray"].pose[:3], tray0[:3] + [0, 0, 0.2], atol=1e-12)
    assert np.allclose(w.bodies["item"].pose[:3], item0[:3] + [0, 0, 0.2], atol=1e-12)
    assert w.task.success(w).success


def test_closure_drift_breaks_the_bimanual_hold_and_the_tray_drops():
    _, w, grasp = tray_world()
    apart = grasp.copy()
    apart[:, 2] += 0.1
    apart[1, 1] -= 0.011  # right TCP drifts 11 mm away from the left: beyond 1 cm
    w.step(apart, CLOSED)
    assert w.holders("tray") == ()
    assert any(e.kind == "hold_broken" for e in w.events)
    stand_top = w.bodies["stand"].pose[2] + w.bodies["stand"].bottom
    assert w.bodies["tray"].pose[2] == pytest.approx(stand_top + REST_GAP + w.bodies["tray"].bottom, abs=1e-9)
    assert not w.task.success(w).success



def test_a_drop_reports_how_far_the_body_fell():
    _, w, grasp = tray_world()
    up = grasp.copy()
    up[:, 2] += 0.1
    w.step(up, CLOSED)  # lifted 10 cm, the closure kept
    w.step(up, OPEN)  # both let go: it falls back onto the stand
    drop = next(e for e in w.events if e.kind == "drop" and e.body == "tray")
    assert drop.height == pytest.approx(0.1, abs=1e-9) and drop.detail == "onto stand"


@pytest.mark.parametrize("deg, falls", [(8.0, False), (12.0, True)])
def test_item_falls_off_beyond_ten_degrees_of_tilt(deg, falls):
    _, w, grasp = tray_world()
    # rotate both TCPs rigidly about the tray's centre (the closure is kept exactly)
    c = w.bodies["tray"].pose.copy()
    R = np.concatenate([[0, 0, 0.15], spatial.quat_exp(np.array([np.deg2rad(deg), 0.0, 0.0]))])
    pivot = np.concatenate([c[:3], [0, 0, 0, 1]])
    M = spatial.pose_mul(spatial.pose_mul(pivot, R), spatial.pose_inv(pivot))
    w.step(spatial.pose_mul(M[None], grasp), CLOSED)
    assert set(w.holders("tray")) == {"left", "right"}
    assert tilt(w.bodies["tray"].pose[3:]) == pytest.approx(np.deg2rad(deg), abs=1e-9)
    assert (w.riders.get("item", (None,))[0] != "tray") == falls
    if falls:  # straight down onto what is below it (the stand or the table), lying flat
        item = w.bodies["item"]
        _, z = w.support_height(item.pose[:2], item.pose[2], exclude=("item", "tray"))
        assert item.pose[2] == pytest.approx(z + REST_GAP + item.bottom, abs=1e-9)
        assert tilt(item.pose[3:]) < 1e-9
        assert not w.task.success(w).success


def ball_world(gap_change=0.0):
    task = LiftBall()
    inst = task.sample(1)
    w = World(task, inst.bodies)
    c, r = w.bodies["ball"].pose[:3], inst.params["radius"]
    d = r + FINGERTIP - SQUEEZE
    from rotri_exec.tasks.lift_ball import LEFT_Q, RIGHT_Q

    tcp = np.stack([np.r_[c + [0, d, 0], LEFT_Q], np.r_[c - [0, d, 0], RIGHT_Q]])
    w.step(tcp, OPEN)
    w.step(tcp, CLOSED)
    return w, tcp


# the hands press 2 SQUEEZE in all; the squeeze keeps while the total press stays within
# [-slip_tol, press_max] (the hold rule's window; a squeeze has no closure tolerance of its own)
@pytest.mark.parametrize("change, held", [(0.0, True), (2 * SQUEEZE + SLIP_TOL - 0.0015, True),
                                          (2 * SQUEEZE + SLIP_TOL + 0.0015, False),
                                          (-(SQUEEZE_TOL - 2 * SQUEEZE) + 0.0015, True),
                                          (-(SQUEEZE_TOL - 2 * SQUEEZE) - 0.0015, False)])
def test_ball_drops_when_the_gap_leaves_diameter_plus_minus_tolerance(change, held):
    w, tcp = ball_world()
    assert len(w.holders("ball")) == 2
    t = tcp.copy()
    t[:, 2] += 0.05
    t[0, 1] += 0.5 * change
    t[1, 1] -= 0.5 * change
    w.step(t, CLOSED)
    assert (len(w.holders("ball")) == 2) == held
    z = w.bodies["ball"].pose[2]
    r = w.bodies["ball"].parts[0].shape.size[0]
    assert (z > r + 0.04) == held  # lifted with the TCPs, or back on the table


def test_drawer_slides_on_its_rail_clamps_and_breaks_off_rail():
    task = PutItemInDrawer()
    inst = task.sample(2)
    w = World(task, inst.bodies)
    d0 = w.bodies["drawer"].pose.copy()
    h = w.bodies["drawer"].site_pose("handle")
    home = np.stack([np.r_[0.35, 0.3, 0.3, 1, 0, 0, 0], h])
    w.step(home, np.array([1.0, 1.0]))
    w.step(home, np.array([1.0, 0.0]))
    assert w.held_by("right") == "drawer"
    rail = spatial.quat_rotate(d0[3:], np.array([1.0, 0, 0]))
    for s in (0.05, TRAVEL + 0.005):  # within travel, then a bit beyond: clamped
        t = home.copy()
        t[1, :3] = h[:3] - s * rail
        w.step(t, np.array([1.0, 0.0]))
        moved = float((d0[:3] - w.bodies["drawer"].pose[:3]) @ rail)
        assert moved == pytest.approx(min(s, TRAVEL), abs=1e-9)
        assert np.allclose(w.bodies["drawer"].pose[3:], d0[3:], atol=1e-12)
    t[1, 2] += 0.015  # pulled 1.5 cm up off the rail: the hold breaks, the drawer stays
    w.step(t, np.array([1.0, 0.0]))
    assert w.held_by("right") is None
    assert float((d0[:3] - w.bodies["drawer"].pose[:3]) @ rail) == pytest.approx(TRAVEL, abs=1e-9)


def test_stuck_lid_lifts_an_unheld_jar_which_falls():
    task = LiftLid()
    inst = task.sample(0)
    w = World(task, inst.bodies)
    top = w.bodies["lid"].site_pose("top")
    tcp = np.stack([np.r_[0.35, 0.3, 0.3, 1, 0, 0, 0], top])
    w.step(tcp, np.array([1.0, 1.0]))
    w.step(tcp, np.array([1.0, 0.0]))
    jar0 = w.bodies["jar"].pose.copy()
    t = tcp.copy()
    t[1, 2] += 0.02
    w.step(t, np.array([1.0, 0.0]))
    assert w.bodies["jar"].pose[2] == pytest.approx(jar0[2] + 0.02, abs=1e-9)  # came along
    t[1, 2] += 0.1
    w.step(t, np.array([1.0, 0.0]))
    assert w.state.get("jar_fell")
    assert w.bodies["jar"].pose[2] == pytest.approx(jar0[2], abs=1e-9)  # back on the table
    assert not task.success(w).success


def test_button_latches_only_when_pressed_within_its_cap():
    task = PushButtons()
    inst = task.sample(0)
    w = World(task, inst.bodies)
    caps = [w.bodies[f"button_{a}_cap"].pose[:3] + [0, 0, 0.5 * CAP_H] for a in ("left", "right")]
    # left fingertip 5 mm into its cap; right 3 cm to the side, as deep
    tcp = np.stack([np.r_[caps[0] + [0, 0, 0.008 - 0.005], 1, 0, 0, 0],
                    np.r_[caps[1] + [0.03, 0, 0.008 - 0.005], 1, 0, 0, 0]])
    w.step(tcp, CLOSED)
    assert w.state["pressed"] == {"left": True, "right": False}
    cap = w.bodies["button_left_cap"]
    assert cap.pose[2] == pytest.approx(w.initial[cap.name][2] - 0.005, abs=1e-9)
    assert not task.success(w).success
