"""What the collision world needs to know: the compiled kernel switch and the allowed touches."""

from __future__ import annotations

from dataclasses import dataclass

from rotri_exec.validation import require


@dataclass(frozen=True)
class GeometryConfig:
    """Settings of :class:`~rotri_exec.geometry.world.CollisionWorld`.

    ``CheckConfig`` carries the same three fields (one value per concept for every stage), so a
    checks config may be passed wherever a geometry config is expected.

    Attributes:
        fast: use the compiled distance kernel when numba is installed (same answers as coal).
        contact_tol: a held object may touch what it rests on down to this signed distance [m].
        grasp_approach_depth: a hand may touch what it approaches (or retreats from) down to this
            signed distance [m].
    """

    fast: bool = True
    contact_tol: float = 0.001
    grasp_approach_depth: float = 0.01

    def __post_init__(self):
        require(self, non_negative=("contact_tol", "grasp_approach_depth"))
