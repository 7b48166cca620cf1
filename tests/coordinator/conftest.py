"""Fixtures of the identification tests: small known systems and their data."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from tests.coordinator.helpers import known_dataset


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    """Small regressions and rollouts: multi-threaded BLAS only slows them down."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="session")
def known_data():
    """Six noise-free trajectories of the known 3-station, 2-meter system."""
    return known_dataset(seeds=range(6))


@pytest.fixture(scope="session")
def corridor_data():
    """Synthetic 6-cell corridor: 12 training seeds and 2 held-out seeds."""
    from rampnet.coordinator.identification.synthetic import CorridorConfig, corridor_dataset

    config = CorridorConfig(n=6, steps=30)
    return corridor_dataset(config, range(12)), corridor_dataset(config, range(100, 102))


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
