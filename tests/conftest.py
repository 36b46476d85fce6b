"""Shared fixtures: a fixed-seed random generator. Package-specific factories live in
``tests/rockrotate/conftest.py`` and ``tests/twin/conftest.py``."""
import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20121226)  # the paper's publication date
