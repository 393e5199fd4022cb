"""Virtual pinhole cameras: intrinsics, mounts and extrinsics (OpenCV convention).

A camera frame has z forward (optical axis), x right, y down (OpenCV). Extrinsics are
stored as ``cam_to_world`` 4x4 matrices (the camera's pose in the world); a wrist camera
is mounted on a TCP frame and moves with it. The default rig (as in the paper): one
front camera and one camera on each wrist, 128 x 128 pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotri_exec.exceptions import ConfigError
from rotri_exec.spatial import matrix_to_pose, pose_to_matrix

MOUNTS = ("world", "left_tcp", "right_tcp")


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """4x4 camera-to-world pose of a camera at ``eye`` looking at ``target`` (OpenCV axes)."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ConfigError(f"look_at: view direction {z.tolist()} is parallel to up {up.tolist()}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Attributes:
        name: dataset name (``front``, ``wrist_left``...).
        width, height: image size [px].
        fov_y: vertical field of view [rad] (square pixels, principal point at the centre).
        mount: ``world`` or the TCP frame it is fixed to (``left_tcp`` / ``right_tcp``).
        offset: [7] camera pose in the mount frame.
        near: closest depth rendered [m].
    """

    name: str
    width: int = 128
    height: int = 128
    fov_y: float = np.deg2rad(60.0)
    mount: str = "world"
    offset: np.ndarray = field(default_factory=lambda: np.array([0.0, 0, 0, 0, 0, 0, 1]))
    near: float = 0.01

    def __post_init__(self):
        if self.width < 1 or self.height < 1:
            raise ConfigError(f"`width` and `height` must be >= 1. Got {self.width}, {self.height}")
        if not 0 < self.fov_y < np.pi:
            raise ConfigError(f"`fov_y` must be in (0, pi). Got {self.fov_y}")
        if self.mount not in MOUNTS:
            raise ConfigError(f"`mount` must be one of {', '.join(MOUNTS)}. Got {self.mount!r}")

    @property
    def K(self) -> np.ndarray:
        """[3, 3] intrinsics (pixel centres at integer + 0.5)."""
        f = 0.5 * self.height / np.tan(0.5 * self.fov_y)
        return np.array([[f, 0.0, 0.5 * self.width], [0.0, f, 0.5 * self.height], [0.0, 0.0, 1.0]])

    def cam_to_world(self, tcp: np.ndarray | None = None) -> np.ndarray:
        """4x4 pose of the camera; ``tcp`` [2, 7] (left, right) for wrist cameras."""
        M = pose_to_matrix(self.offset)
        if self.mount == "world":
            return M
        if tcp is None:
            raise ConfigError(f"camera {self.name!r} is mounted on {self.mount}: TCP poses are needed")
        return pose_to_matrix(tcp[0 if self.mount == "left_tcp" else 1]) @ M

    def pixel_rays(self) -> np.ndarray:
        """[H*W, 3] unit ray directions in the camera frame, row-major (v, u)."""
        K = self.K
        v, u = np.mgrid[0:self.height, 0:self.width]
        d = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0], (v + 0.5 - K[1, 2]) / K[1, 1], np.ones(u.shape)], -1)
        d = d.reshape(-1, 3)
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def default_cameras(size: int = 128) -> tuple[Camera, ...]:
    """Front camera over the table's far side plus one camera on each wrist."""
    front = Camera("front", size, size, np.deg2rad(55.0), "world",
                   matrix_to_pose(look_at((1.05, 0.0, 0.62), (0.42, 0.0, 0.08))))
    # wrist: 8 cm off the TCP's -x side, 5 cm up the tool (beside the finger roots, clear of
    # the gripper body at |x| < 3.5 cm), looking along the tool towards a point 12 cm ahead
    wrist_T = look_at((-0.08, 0.0, -0.05), (0.0, 0.0, 0.12), up=(-1.0, 0.0, 0.0))
    wrist = matrix_to_pose(wrist_T)
    return (front,
            Camera("wrist_left", size, size, np.deg2rad(75.0), "left_tcp", wrist),
            Camera("wrist_right", size, size, np.deg2rad(75.0), "right_tcp", wrist))
