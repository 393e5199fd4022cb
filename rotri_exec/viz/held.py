"""Where scene objects are along a trajectory: the held object moves with its gripper.

Display logic only (the checker has its own grasp phases): an object listed in
``scene.held[arm]`` is attached to that arm's TCP at step 0; a gripper that closes
(openness falls to <= ``CLOSED``) near a free object grasps it; a gripper that opens
(rises above ``CLOSED``) releases what it holds. While held, the object keeps the
TCP -> object transform of the grasp step; an object held by both arms follows the
arm that grasped it first.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.model import DualArmModel
from rotri_exec.spatial import matrix_to_pose, pose_to_matrix
from rotri_exec.types import ARMS, Scene

CLOSED = 0.5  # openness at or below which a gripper holds
GRASP_REACH = 0.03  # [m] beyond an object's bounding radius within which a closing TCP grasps it


def default_scene(model: DualArmModel) -> Scene:
    """The robot's default scene objects (from its scene file)."""
    return Scene.from_dict({"objects": model.scene_data.get("objects", [])})


def object_trajectories(scene: Scene, tcp: np.ndarray, gripper: np.ndarray) -> tuple[dict, np.ndarray]:
    """World poses of every scene object along a trajectory.

    Args:
        scene: objects at their start poses and what is held at step 0.
        tcp: [N, 2, 7] world TCP poses (left, right).
        gripper: [N, 2] openness (1 open, 0 closed).

    Returns:
        ({name: [N, 7] poses}, holder [N, n_objects] index of the holding arm, -1 free).
    """
    N = len(tcp)
    names = list(scene.names)
    Tobj = {o.name: pose_to_matrix(o.pose) for o in scene.objects}
    grasp = {}  # name -> (arm index, tcp->object 4x4)
    holder = -np.ones((N, len(names)), int)
    out = {n: np.zeros((N, 7)) for n in names}
    for a, arm in enumerate(ARMS):
        h = scene.held.get(arm)
        if h is not None and h not in grasp:
            grasp[h] = (a, np.linalg.inv(pose_to_matrix(tcp[0, a])) @ Tobj[h])
    for i in range(N):
        Ttcp = [pose_to_matrix(tcp[i, a]) for a in range(2)]
        if i > 0:
            for a in range(2):
                was, now = gripper[i - 1, a] <= CLOSED, gripper[i, a] <= CLOSED
                if was and not now:  # opening: release
                    for n in [n for n, (ga, _) in grasp.items() if ga == a]:
                        del grasp[n]
                elif now and not was:  # closing: grasp the nearest free object in reach
                    free = [o for o in scene.objects if o.name not in grasp]
                    d = [np.linalg.norm(Tobj[o.name][:3, 3] - Ttcp[a][:3, 3]) - o.shape.bounding_radius
                         for o in free]
                    if d and min(d) <= GRASP_REACH:
                        o = free[int(np.argmin(d))]
                        grasp[o.name] = (a, np.linalg.inv(Ttcp[a]) @ Tobj[o.name])
        for n, (a, rel) in grasp.items():
            Tobj[n] = Ttcp[a] @ rel
            holder[i, names.index(n)] = a
        for n in names:
            out[n][i] = matrix_to_pose(Tobj[n])
    return out, holder
