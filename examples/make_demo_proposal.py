"""Write examples/proposal_tray_lift.json: the bundled demo proposal.

A bimanual lift of the default scene's tray (a 6 x 36 x 4 cm bar lying on the table),
as a policy might propose it, with two mistakes the executor must fix:

* during the approach the right arm swings towards the left one (a bump of 0.35 m in y
  at mid-approach): the arms graze each other;
* during the lift the right TCP drifts 5 mm towards the left one: the closed chain
  through the tray would be squeezed (closure drift).

Run: python examples/make_demo_proposal.py  (deterministic; the committed file is its output)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rotri_exec.formats import to_jsonable
from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.rotri import rotri_vector

DT = 0.1
BUMP = 0.35  # [m] right-arm swing towards the left arm during the approach
DRIFT = 0.005  # [m] closure drift during the lift
GRASP_Q = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])  # TCP down, fingers closing along world x
GRASP_Y = 0.15  # [m] grasp points at y = +-0.15 on the tray
TRAY = {"name": "tray", "shape": {"type": "box", "size": [0.06, 0.36, 0.04]},
        "pose": [0.45, 0.0, 0.02, 0.0, 0.0, 0.0, 1.0]}


def slerp(a, b, s):
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    th = np.arccos(min(1.0, d))
    if th < 1e-9:
        return a.copy()
    return (np.sin((1 - s) * th) * a + np.sin(s * th) * b) / np.sin(th)


def build(bump: float = BUMP, drift: float = DRIFT) -> dict:
    model = DualArmModel.load()
    home = tcp_poses(model, model.home[None])[0]
    x, z_grasp = TRAY["pose"][0], TRAY["pose"][2]
    segments = []  # (steps, function s -> (left pose, right pose), gripper)
    poses, grip = [], []
    # A: approach above the grasp points (20 steps), rotating the gripper by 90 deg
    for s in np.linspace(0, 1, 20):
        pair = []
        for a, sign in ((0, 1), (1, -1)):
            p0, p1 = home[a, :3], np.array([x, sign * GRASP_Y, 0.12])
            p = p0 + (p1 - p0) * s
            if a == 1:
                p[1] += bump * np.sin(np.pi * s)
            pair.append(np.concatenate([p, slerp(home[a, 3:], GRASP_Q, s)]))
        poses.append(pair)
        grip.append([1.0, 1.0])
    # B: descend to the grasp height (10 steps)
    for s in np.linspace(0, 1, 11)[1:]:
        poses.append([np.concatenate([[x, sign * GRASP_Y, 0.12 + (z_grasp - 0.12) * s], GRASP_Q])
                      for sign in (1, -1)])
        grip.append([1.0, 1.0])
    # C: close both grippers and wait (3 steps)
    for _ in range(3):
        poses.append([np.concatenate([[x, sign * GRASP_Y, z_grasp], GRASP_Q]) for sign in (1, -1)])
        grip.append([0.0, 0.0])
    # D: lift by 0.2 m (27 steps); the right TCP drifts towards the left one
    for s in np.linspace(0, 1, 28)[1:]:
        z = z_grasp + 0.2 * s
        poses.append([np.concatenate([[x, GRASP_Y, z], GRASP_Q]),
                      np.concatenate([[x, -GRASP_Y + drift * s, z], GRASP_Q])])
        grip.append([0.0, 0.0])
    P = np.array(poses)  # [T, 2, 7]
    G = np.array(grip)
    T = len(P)
    # predicted RoTri: the tray follows the midpoint of the two TCPs once grasped
    tray = np.tile(np.array(TRAY["pose"], float), (T, 1))
    grasp = 30
    tray[grasp:, 2] = TRAY["pose"][2] + (P[grasp:, 0, 2] - P[grasp, 0, 2])
    rotri = rotri_vector(P[:, 0], P[:, 1], tray)
    keys = [19, 29, 30, T - 1]
    return to_jsonable({
        "format": "rotri-proposal/1",
        "robot": "dual_xarm6",
        "state": {"q": model.home, "gripper": {"left": 1.0, "right": 1.0}},
        "dt": DT,
        "dense": {arm: {"pose": P[:, a], "gripper": G[:, a]} for a, arm in enumerate(("left", "right"))},
        "keyposes": {**{arm: {"pose": P[keys, a], "gripper": G[keys, a]} for a, arm in enumerate(("left", "right"))},
                     "index": keys},
        "scene": {"objects": [TRAY], "held": {"left": None, "right": None}},
        "object": "tray",
        "rotri": rotri,
    })


def main() -> None:
    text = json.dumps(build()) + "\n"
    root = Path(__file__).resolve().parents[1]
    # the example, and the copy bundled in the package for `rotri-exec demo`
    for out in (root / "examples" / "proposal_tray_lift.json", root / "rotri_exec" / "data" / "proposal_tray_lift.json"):
        out.write_text(text)
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
