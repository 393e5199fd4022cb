"""The policy's compiled kernels, built once at install time (``rotri-exec warmup``).

The point encoder's farthest point sampling is a numba loop with ``cache=True``; its first
call in a fresh install compiles it. Calling it here on a small cloud with the dtype the
encoder passes writes numba's on-disk cache, so the first proposal of a closed loop loads
it instead.
"""

from __future__ import annotations

import time

import torch

from policy.encoders.pointnet2 import farthest_point_sample


def warm() -> dict[str, float]:
    """Compile (or load) the policy's kernels; seconds per kernel."""
    t0 = time.perf_counter()
    farthest_point_sample(torch.rand(1, 64, 3, generator=torch.Generator().manual_seed(0)), 8)
    return {"farthest_point_sample": time.perf_counter() - t0}
