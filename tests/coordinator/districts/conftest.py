"""A network-local SINDYc model of the synthetic 8-cell corridor, fitted once."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def corridor8():
    """(model, topology, chains, meter stations, held-out trajectory) of an 8-cell corridor."""
    from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
    from rampnet.coordinator.identification.synthetic import (
        CorridorConfig,
        corridor_dataset,
        corridor_topology,
        simulate_corridor,
    )

    config = CorridorConfig(n=8, steps=30)
    top = corridor_topology(8)
    model = SINDYcModel.fit(
        corridor_dataset(config, range(8)), SINDYcConfig(library="local", neighbourhood=2), top
    )
    meters = dict(zip(top.meter_ids, top.station_ids, strict=True))
    return model, top, [list(top.station_ids)], meters, simulate_corridor(config, 200)
