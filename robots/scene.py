"""Scene files (``rotri-scene/1`` YAML): base placements, the table, objects, home."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml


class SceneFileError(ValueError):
    """A scene file is malformed; the message names the field."""


def pose_to_matrix(pose) -> np.ndarray:
    """[x, y, z, qx, qy, qz, qw] -> 4x4 homogeneous matrix."""
    p = np.asarray(pose, dtype=float)
    if p.shape != (7,):
        raise SceneFileError(f"pose must have 7 numbers [x y z qx qy qz qw]. Got shape {p.shape}")
    x, y, z, w = p[3:] / np.linalg.norm(p[3:])
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p[:3]
    return T


def load_scene_yaml(path: str | Path) -> dict[str, Any]:
    """Read and validate a scene file; returns plain dicts and lists."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise SceneFileError(f"cannot read scene file {path}: {exc}") from exc
    return validate_scene(data, str(path))


def validate_scene(data: Any, where: str = "scene") -> dict[str, Any]:
    if not isinstance(data, dict):
        raise SceneFileError(f"{where}: expected a mapping, got {type(data).__name__}")
    if data.get("format") != "rotri-scene/1":
        raise SceneFileError(f"{where}: `format` must be 'rotri-scene/1'. Got {data.get('format')!r}")
    for key in ("bases", "table"):
        if key not in data:
            raise SceneFileError(f"{where}: missing field `{key}`")
    for side in ("left", "right"):
        if side not in data["bases"]:
            raise SceneFileError(f"{where}: missing field `bases.{side}`")
        pose_to_matrix(data["bases"][side])
    t = data["table"]
    if len(t.get("size", [])) != 3 or min(t["size"]) <= 0:
        raise SceneFileError(f"{where}: `table.size` must be 3 positive numbers. Got {t.get('size')}")
    pose_to_matrix(t.get("pose"))
    data.setdefault("objects", [])
    return data
