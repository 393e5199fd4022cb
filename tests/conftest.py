"""Shared fixtures: the dual model is loaded once per session; randomness is seeded."""

import numpy as np
import pytest

from rotri_exec.model import DualArmModel


@pytest.fixture(scope="session")
def dual_model() -> DualArmModel:
    return DualArmModel.load()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
