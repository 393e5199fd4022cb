"""The canonical hold situations, asked of every user of the one model of holds.

Each situation is a short TCP motion of both arms with gripper commands in a scene of free
objects; each user reads what is held at the end, and what rides on what:

* the grasp schedule (what the checker, the projection and the planner see),
* the projection's holds (its closure constraints come from them),
* the kinematic task world (:class:`rotri_exec.tasks.world.World`),
* the kinematic backend (:class:`rotri_exec.backends.sim.KinematicSim`), run on the joints the
  project's IK gives for the motion,
* MuJoCo contact physics for the pinch situations (where the answer is read from the pads'
  contacts after a short lift; slow: it steps the physics).

All users must give the expected answer, so they agree with each other.
"""

from __future__ import annotations

import numpy as np
import pytest

from rotri_exec.backends.sim import KinematicSim
from rotri_exec.checks import CheckConfig
from rotri_exec.grasping.holds import FINGERTIP, HoldConfig
from rotri_exec.grasping.schedule import grasp_schedule
from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.projection.holds import holds_from_schedule
from rotri_exec.spatial import matrix_to_quat, pose_to_matrix
from rotri_exec.tasks.base import Body, Part, Task
from rotri_exec.tasks.world import World
from rotri_exec.types import ARMS, JointTrajectory, Scene, SceneObject, Shape, TimedTrajectory

DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # tool z down, fingers closing along world y
# tool z along -y / +y (facing each other across y), fingers closing along world z
FACE_MINUS_Y = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
FACE_PLUS_Y = matrix_to_quat(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]))
# tool z along +y, fingers closing along world x (a side grasp from -y)
SIDE_PLUS_Y = matrix_to_quat(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))
OPEN, CLOSED = 1.0, 0.0
PARK_L = np.r_[0.30, 0.35, 0.35, DOWN]
PARK_R = np.r_[0.30, -0.35, 0.35, DOWN]
ITEM = Shape("box", (0.02, 0.04, 0.10))  # 2 cm across the pads' width, 4 cm across the closing axis
BALL_R = 0.075


def pose(xyz, q):
    return np.r_[np.asarray(xyz, float), q]


def lift(p, dz):
    out = np.array(p, float, copy=True)
    out[2] += dz
    return out


class Situation:
    """Keyframes [K, 2, 7] of the TCPs with gripper commands [K, 2], the objects, the expected
    holds at the end ``{arm: object | None}`` and riders ``{rider: carrier}``."""

    def __init__(self, name, objects, frames, grippers, held, riders=None):
        self.name = name
        self.objects = objects  # name -> (Shape, pose [7])
        self.frames = np.asarray(frames, float)
        self.grippers = np.asarray(grippers, float)
        self.held = held
        self.riders = riders or {}

    def scene(self) -> Scene:
        return Scene(tuple(SceneObject(n, s, np.asarray(p, float)) for n, (s, p) in self.objects.items()),
                     {"left": None, "right": None})

    def dense(self, n: int = 6):
        """TCP poses [T, 2, 7] moving linearly between keyframes (orientation of the target), the
        grippers stepping to each keyframe's command on its arrival."""
        poses, grip = [self.frames[0]], [self.grippers[0]]
        for a, b, g in zip(self.frames[:-1], self.frames[1:], self.grippers[1:]):
            for s in np.linspace(0.0, 1.0, n + 1)[1:]:
                p = b.copy()
                p[:, :3] = (1 - s) * a[:, :3] + s * b[:, :3]
                poses.append(p)
                grip.append(grip[-1] if s < 1.0 else g)
        return np.stack(poses), np.stack(grip)


def item_on_table(x=0.45, y=0.15):
    return {"item": (ITEM, np.r_[x, y, 0.05 + 0.001, 0, 0, 0, 1])}


def pinch_at(dx=0.0):
    objs = item_on_table()
    top = objs["item"][1][:3] + [dx, 0.0, 0.05 - 0.02]  # TCP 2 cm below the item's top
    above = top + [0, 0, 0.08]
    frames = [[pose(above, DOWN), PARK_R], [pose(top, DOWN), PARK_R], [pose(top, DOWN), PARK_R],
              [pose(top + [0, 0, 0.03], DOWN), PARK_R]]
    grips = [[OPEN, OPEN], [OPEN, OPEN], [CLOSED, OPEN], [CLOSED, OPEN]]
    return objs, frames, grips


def squeeze(press_each):
    c = np.array([0.44, 0.0, BALL_R + 0.001])
    objs = {"ball": (Shape("sphere", (BALL_R,)), np.r_[c, 0, 0, 0, 1])}
    d = BALL_R + FINGERTIP - press_each
    at = [pose(c + [0, d, 0], FACE_MINUS_Y), pose(c - [0, d, 0], FACE_PLUS_Y)]
    back = [pose(c + [0, d + 0.06, 0], FACE_MINUS_Y), pose(c - [0, d + 0.06, 0], FACE_PLUS_Y)]
    frames = [back, at, at, [lift(at[0], 0.03), lift(at[1], 0.03)]]
    grips = [[CLOSED, CLOSED]] * 4
    return objs, frames, grips


def handover():
    objs = item_on_table(0.45, 0.10)
    c = objs["item"][1][:3]
    top = c + [0, 0, 0.03]
    up = 0.12
    side = c + [0.0, -0.02, -0.02]  # the right's pads across the item's lower part, from -y
    frames = [[pose(top + [0, 0, 0.08], DOWN), PARK_R], [pose(top, DOWN), PARK_R], [pose(top, DOWN), PARK_R],
              [pose(top + [0, 0, up], DOWN), pose(side + [0, -0.08, up], SIDE_PLUS_Y)],
              [pose(top + [0, 0, up], DOWN), pose(side + [0, 0, up], SIDE_PLUS_Y)],
              [pose(top + [0, 0, up], DOWN), pose(side + [0, 0, up], SIDE_PLUS_Y)],
              [pose(top + [0, 0, up], DOWN), pose(side + [0, 0, up], SIDE_PLUS_Y)]]
    grips = [[OPEN, OPEN], [OPEN, OPEN], [CLOSED, OPEN], [CLOSED, OPEN], [CLOSED, OPEN], [CLOSED, CLOSED],
             [OPEN, CLOSED]]
    return objs, frames, grips


def rider():
    sx, sy, sz = 0.16, 0.32, 0.02
    c = np.array([0.45, 0.0, 0.10])
    tray = (Shape("box", (sx, sy, sz)), np.r_[c, 0, 0, 0, 1])
    cube = (Shape("box", (0.04, 0.04, 0.04)), np.r_[c + [0, 0, 0.5 * sz + 0.02 + 0.0005], 0, 0, 0, 1])
    ty = 0.5 * sy - 0.022
    at = [pose(c + [0, ty, 0], FACE_MINUS_Y), pose(c - [0, ty, 0], FACE_PLUS_Y)]
    back = [pose(c + [0, ty + 0.08, 0], FACE_MINUS_Y), pose(c - [0, ty + 0.08, 0], FACE_PLUS_Y)]
    frames = [back, at, at, [lift(at[0], 0.05), lift(at[1], 0.05)]]
    grips = [[OPEN, OPEN], [OPEN, OPEN], [CLOSED, CLOSED], [CLOSED, CLOSED]]
    return {"tray": tray, "cube": cube}, frames, grips


SITUATIONS = [
    Situation("pinch at the grasp point", *pinch_at(0.0), {"left": "item", "right": None}),
    Situation("pinch 2 cm off (beside the item)", *pinch_at(0.02), {"left": None, "right": None}),
    Situation("squeeze inside the window (2 mm each)", *squeeze(0.002), {"left": "ball", "right": "ball"}),
    Situation("squeeze short of touching (3 mm gap each)", *squeeze(-0.003), {"left": None, "right": None}),
    Situation("squeeze too deep (11 mm each)", *squeeze(0.011), {"left": None, "right": None}),
    Situation("handover", *handover(), {"left": None, "right": "item"}),
    Situation("rider on a held tray", *rider(), {"left": "tray", "right": "tray"}, {"cube": "tray"}),
]


# ---- the users ---------------------------------------------------------------------------------
def schedule_answer(model, sit: Situation):
    tcp7, grip = sit.dense()
    tcp = np.stack([[pose_to_matrix(p) for p in step] for step in tcp7])
    traj = JointTrajectory(np.zeros((len(tcp7), 12)), grip, None)
    cfg = CheckConfig()
    s = grasp_schedule(model, traj, sit.scene(), cfg.grasp_threshold, cfg.grasp_slack, tcp)
    last = len(s) - 1
    held = {a: (h[0] if h else None) for a, h in s.held_at(last).items()}
    riders = {n: c for n, (c, _) in s.carried_at(last).items()}
    return held, riders, s


class _NoHooks(Task):
    name = "hold_table"

    def sample(self, seed):  # pragma: no cover - the table builds its bodies itself
        raise NotImplementedError


def world_answer(sit: Situation):
    bodies = {}
    for n, (shape, p) in sit.objects.items():
        support = None
        if n == "tray":
            support = (np.array([0.0, 0.0, 0.5 * shape.size[2]]), 0.5 * shape.size[0], 0.5 * shape.size[1])
        bottom = shape.size[0] if shape.type == "sphere" else 0.5 * shape.size[2]
        bodies[n] = Body(n, (Part(n, shape),), np.asarray(p, float), support=support, bottom=bottom)
    w = World(_NoHooks(), bodies, table_z=0.0)
    tcp7, grip = sit.dense()
    for p, g in zip(tcp7, grip):
        w.step(p, g)
    held = {a: w.held_by(a) for a in ARMS}
    riders = {r: s for r, (s, _) in w.riders.items()}
    return held, riders


def sim_answer(model, sit: Situation):
    tcp7, grip = sit.dense()
    ik = TrajectoryIK(model).solve(tcp7, model.home)
    got = tcp_poses(model, ik.q)
    assert np.abs(got[..., :3] - tcp7[..., :3]).max() < 1e-3, f"{sit.name}: the IK misses the TCP targets"
    dt = 0.05
    timed = TimedTrajectory(np.arange(len(ik.q)) * dt, ik.q, np.gradient(ik.q, dt, axis=0), np.zeros_like(ik.q),
                            grip, 1.0 / dt)
    sim = KinematicSim(model, sit.scene(), q0=ik.q[0], gripper0=grip[0])
    sim.connect()
    rep = sim.execute(timed)
    assert rep.ok, rep.reason
    riders = {n: c for n, (c, _, _) in sim._riders.items()}
    return sim.held, riders


@pytest.mark.parametrize("sit", SITUATIONS, ids=[s.name for s in SITUATIONS])
def test_every_user_gives_the_expected_holds(dual_model, sit):
    held, riders, schedule = schedule_answer(dual_model, sit)
    assert held == sit.held, f"grasp schedule: {held}"
    assert riders == sit.riders, f"grasp schedule riders: {riders}"
    # the projection's closure constraints are the schedule's bimanual holds, from their first step
    both = {(int(t), schedule.names[k]) for t, k in enumerate(schedule.held[:, 0])
            if k >= 0 and schedule.held[t, 1] == k and (t == 0 or schedule.held[t - 1, 0] != k
                                                         or schedule.held[t - 1, 1] != k)}
    assert {(h.first, h.object) for h in holds_from_schedule(schedule)} == both
    if sit.held["left"] is not None and sit.held["left"] == sit.held["right"]:
        assert both, "a bimanual hold at the end is a closure constraint"
    w_held, w_riders = world_answer(sit)
    assert w_held == sit.held, f"task world: {w_held}"
    assert w_riders == sit.riders, f"task world riders: {w_riders}"
    s_held, s_riders = sim_answer(dual_model, sit)
    assert s_held == sit.held, f"kinematic backend: {s_held}"
    assert s_riders == sit.riders, f"kinematic backend riders: {s_riders}"


def test_the_squeeze_window_is_the_rule_s():
    """The situations sit on either side of the hold rule's thresholds, not on them."""
    c = HoldConfig()
    assert 2 * 0.002 <= c.press_max and 2 * 0.011 > c.press_max
    assert c.press_max == 2 * CheckConfig().grasp_approach_depth
    assert 2 * -0.003 < -2 * c.touch_tol <= 2 * -0.0


def _parted(at_height: float):
    """A squeeze lifted 3 cm, lowered by ``3 cm - at_height``, then the hands part 3 cm each."""
    objs, frames, grips = squeeze(0.002)
    top = frames[-1]
    low = [lift(top[0], at_height - 0.03), lift(top[1], at_height - 0.03)]
    apart = [low[0] + np.r_[0, 0.03, 0, 0, 0, 0, 0], low[1] - np.r_[0, 0.03, 0, 0, 0, 0, 0]]
    return Situation("parted", objs, [*frames, low, apart], [*grips, grips[-1], grips[-1]],
                     {"left": None, "right": None})


@pytest.mark.parametrize("height, supported", [(0.03, False), (0.0, True)])
def test_hands_parting_a_squeeze_are_a_release_the_support_check_judges(dual_model, height, supported):
    """Parting the hands lets go of the squeezed ball: in mid-air it would fall (the release check
    refuses it), set down first it rests on the table."""
    from rotri_exec.checks import FeasibilityChecker

    sit = _parted(height)
    tcp7, grip = sit.dense()
    ik = TrajectoryIK(dual_model).solve(tcp7, dual_model.home)
    traj = JointTrajectory(ik.q, grip, 0.05)
    held, _, schedule = schedule_answer(dual_model, sit)
    assert held == sit.held and [e["event"] for e in schedule.events].count("slip") == 2
    rep = FeasibilityChecker(dual_model).evaluate(traj, sit.scene())
    check = rep.check("release_support")
    assert check.details["releases"] == 1
    assert check.passed == supported, check.where
    if not supported:
        assert check.details["drop_height"] > CheckConfig().release_drop


def test_holds_read_from_contacts_are_the_same_two_kinds():
    """The contact reading (MuJoCo's, a robot's sensors) of pinches and squeezes."""
    from rotri_exec.grasping.holds import held_from_contacts

    none = [[set(), set()], [set(), set()]]
    pinch_left = [[{"item"}, {"item"}], [set(), set()]]
    y = np.array([0.0, 1.0, 0.0])
    # both pads of the left press the item; the right only touches it: the left pinches it
    assert held_from_contacts(pinch_left, {"item": {"left": y, "right": -y}}, {"item"}) == ["item", None]
    # fingers closed on nothing between them pinch nothing
    assert held_from_contacts(pinch_left, {}, set(), openings=(0.0, 0.0)) == [None, None]
    # both hands press the ball from opposite sides, off the table: a squeeze
    assert held_from_contacts(none, {"ball": {"left": y, "right": -y}}, set()) == ["ball", "ball"]
    # the same on the table: it rests, the hands do not carry it yet
    assert held_from_contacts(none, {"ball": {"left": y, "right": -y}}, {"ball"}) == [None, None]
    # both hands on the same side push it, they do not squeeze it
    assert held_from_contacts(none, {"ball": {"left": y, "right": y}}, set()) == [None, None]
    # one hand pinches what the other touches: no squeeze for the other hand
    assert held_from_contacts(pinch_left, {"item": {"left": y, "right": -y}}, set()) == ["item", None]


def test_the_vectorised_squeeze_totals_equal_the_rule_step_by_step(dual_model):
    """squeeze_totals (the schedule's onset search) gives squeeze_of's total where the rule holds,
    -inf elsewhere, on a ball approached, pressed, lifted and parted with changing grippers."""
    from rotri_exec.grasping.holds import opening_of, squeeze_of, squeeze_totals

    sit = _parted(0.03)
    tcp7, grip = sit.dense()
    grip = np.clip(grip + np.linspace(0.0, 0.6, len(grip))[:, None] * [1, 0.5], 0.0, 1.0)  # open as they go
    tcp = np.stack([[pose_to_matrix(p) for p in step] for step in tcp7])
    shape, pose7 = sit.objects["ball"]
    P = pose_to_matrix(pose7)
    openings = np.vectorize(opening_of)(grip)
    got = squeeze_totals(tcp, openings, shape, P)
    want = []
    for t in range(len(tcp)):
        sq = squeeze_of(tcp[t], tuple(openings[t]), shape, P)
        want.append(sq.total if sq.holds(HoldConfig()) else -np.inf)
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert np.isfinite(got).any() and not np.isfinite(got).all()
