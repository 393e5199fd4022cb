"""Fixtures of the policy tests: synthetic episodes on disk (see _policy_helpers.py).

Torch runs with 2 threads (the machine is shared); OMP_WAIT_POLICY=PASSIVE keeps idle
OpenMP threads from spinning when other processes load the cores (set before torch loads).
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import pytest

from policy.data import read_episode_arrays
from policy.synthetic import write_synthetic


@pytest.fixture(scope="session")
def syn_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("episodes")
    write_synthetic(d, n=8, T=60, n_points=512, seed=0)
    return d


@pytest.fixture(scope="session")
def syn_episodes(syn_dir):
    return [read_episode_arrays(p, 200) for p in sorted(syn_dir.glob("*.h5"))]


@pytest.fixture(scope="session")
def drawer_demo(tmp_path_factory):
    """The folder of one real put_item_in_drawer expert demonstration (seed 0)."""
    from _policy_helpers import expert_demo

    d = tmp_path_factory.mktemp("drawer_raw")
    expert_demo(d, "put_item_in_drawer", 0)
    return d


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
