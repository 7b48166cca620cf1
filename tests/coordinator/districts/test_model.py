"""A district's model: the network model's equations, the boundary as a shift register."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.districts.model import (
    DistrictModel,
    district_mpc_config,
    restrict_sindyc,
)
from rampnet.coordinator.districts.split import split_districts
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.mpc import MPCConfig
from rampnet.coordinator.mpc.synthetic import corridor_model

N = 4


def _point(model, district, dm, rng):
    x = rng.uniform(5.0, 40.0, model.n_stations)
    u = rng.uniform(200.0, 1800.0, model.n_meters)
    s_idx = [model.station_ids.index(s) for s in dm.boundary_stations]
    m_idx = [model.meter_ids.index(m) for m in dm.boundary_meters]
    # stage 0 the point itself, later stages something else (the register must shift them in)
    stations = np.vstack([x[s_idx], rng.uniform(5.0, 40.0, (N - 1, len(s_idx)))])
    inputs = np.vstack([u[m_idx], rng.uniform(200.0, 1800.0, (N - 1, len(m_idx)))])
    pred = [model.station_ids.index(s) for s in dm.own_stations + dm.acted_stations]
    state = np.concatenate([x[pred], dm.register(stations, inputs)])
    own_u = u[[model.meter_ids.index(m) for m in district.meter_ids]]
    return x, u, pred, state, own_u, stations, inputs


@pytest.mark.parametrize("cooperative", [False, True])
def test_the_district_model_is_the_network_model_on_its_stations(corridor8, cooperative) -> None:
    model, top, chains, meters, _ = corridor8
    split = split_districts(chains, meters, top, 3, distance=4)
    rng = np.random.default_rng(3)
    for district in split.districts:
        dm = DistrictModel(model, district, N, 50.0 / 1800.0, cooperative=cooperative)
        x, u, pred, state, own_u, stations, inputs = _point(model, district, dm, rng)
        full = model.predict(x, u)
        nxt = dm.predict(state, own_u)
        assert np.allclose(nxt[: dm.n_pred], full[pred], atol=1e-12)
        # the register moved one stage on, its last stage held
        reg = nxt[dm.n_pred :].reshape(-1, N)
        expect = np.vstack([stations.T, np.clip(inputs.T * dm.input_scale, 0, 100)])
        assert np.allclose(reg[:, :-1], expect[:, 1:]) and np.allclose(reg[:, -1], expect[:, -1])
        if cooperative and district.id == "D2":  # the middle one acts on both neighbours
            assert dm.acted_stations
            assert set(dm.acted_stations) <= set(district.boundary_station_ids)
        if not cooperative:
            assert dm.acted_stations == ()


def test_its_jacobians_match_finite_differences(corridor8) -> None:
    model, top, chains, meters, _ = corridor8
    split = split_districts(chains, meters, top, 2, distance=4)
    rng = np.random.default_rng(5)
    for district in split.districts:
        dm = DistrictModel(model, district, N, 50.0 / 1800.0, cooperative=True)
        _, _, _, state, own_u, _, _ = _point(model, district, dm, rng)
        a, b = dm.jacobians(state, own_u)
        mask_a, mask_b = dm.jacobian_sparsity()
        assert not np.any(a[~mask_a]) and not np.any(b[~mask_b])
        h = 1e-5
        for j in range(state.size):
            e = np.zeros(state.size)
            e[j] = h
            fd = (dm.predict(state + e, own_u) - dm.predict(state - e, own_u)) / (2 * h)
            assert np.allclose(a[:, j], fd, atol=1e-6)
        for j in range(own_u.size):
            e = np.zeros(own_u.size)
            e[j] = h * 100
            fd = (dm.predict(state, own_u + e) - dm.predict(state, own_u - e)) / (2 * h * 100)
            assert np.allclose(b[:, j], fd, atol=1e-8)


def test_a_library_reaching_beyond_the_boundary_is_refused(corridor8) -> None:
    model, top, chains, meters, _ = corridor8
    narrow = split_districts(chains, meters, top, 2, distance=1)
    with pytest.raises(ConfigError, match="beyond its boundary"):
        DistrictModel(model, narrow.districts[0], N, 0.03)
    with pytest.raises(ConfigError, match="beyond the district and its boundary"):
        restrict_sindyc(model, ("S1", "S2"), (), ("M1",))
    with pytest.raises(ConfigError, match="needs a SINDYc model"):
        DistrictModel(corridor_model(8), narrow.districts[0], N, 0.03)
    with pytest.raises(ConfigError, match="horizon"):
        DistrictModel(model, narrow.districts[0], 0, 0.03)


def test_the_full_library_reads_everything(corridor8) -> None:
    from rampnet.coordinator.identification.synthetic import CorridorConfig, corridor_dataset

    model, top, chains, meters, _ = corridor8
    full = SINDYcModel.fit(corridor_dataset(CorridorConfig(n=8, steps=30), range(4)),
                           SINDYcConfig(library="full"))  # fmt: skip
    split = split_districts(chains, meters, top, 2, distance=2)
    with pytest.raises(ConfigError, match="beyond its boundary"):
        DistrictModel(full, split.districts[0], N, 0.03)


def test_the_district_config_pads_the_register_and_restricts_the_rest(corridor8) -> None:
    model, top, chains, meters, _ = corridor8
    split = split_districts(chains, meters, top, 2, distance=4)
    dm = DistrictModel(model, split.districts[1], N, 0.03, cooperative=True)
    targets = tuple(10.0 + i for i in range(8))
    net = MPCConfig(horizon=N, target=targets, ramp_queues=True,
                    queue_limits=tuple(30.0 + i for i in range(8)))  # fmt: skip
    config = district_mpc_config(net, top.station_ids, top.meter_ids, dm)
    n_pred, pad = dm.n_pred, dm.n_register
    assert len(config.target) == n_pred + pad  # type: ignore[arg-type]
    own = [top.station_ids.index(s) for s in dm.own_stations + dm.acted_stations]
    assert config.target[:n_pred] == tuple(targets[i] for i in own)  # type: ignore[index]
    assert config.q_weight[n_pred:] == (0.0,) * pad  # type: ignore[index]
    assert config.x_max[n_pred:] == (100.0,) * pad  # type: ignore[index]
    assert config.queue_limits == (34.0, 35.0, 36.0, 37.0)
    with pytest.raises(ConfigError, match="offset_free"):
        district_mpc_config(MPCConfig(offset_free=True), top.station_ids, top.meter_ids, dm)
