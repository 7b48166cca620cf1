"""A district's model: the network model's equations of its stations, its boundary as inputs.

The identified model (SINDYc with the network-local library) gives each station's equation over
the stations and meters near it. A district keeps its own stations' equations; the variables
they read beyond its own (its boundary: neighbours' stations and meters) are exogenous over the
horizon, known trajectories b_0 … b_{N-1} its neighbours predicted. With ``cooperative`` it
also keeps the equations of the neighbours' stations its own stations and meters act on (the
stations whose equations read them), so that its MPC weighs what its meters do to them as the
central MPC would (the cooperative district cost); their equations' variables beyond the
district join the exogenous ones, so a cooperative district reads twice as far.

So that the MPC's solver (:class:`~rampnet.coordinator.mpc.SQPMPC`) solves the district's
problem unchanged, the trajectories ride in the state as a shift register (an exosystem): per
boundary variable N states holding b_l … b_{N-1}, shifted by one each step (the last held),

    x_D⁺ = F_D(x_D, b_0, u_D),    (b_0, …, b_{N-1})⁺ = (b_1, …, b_{N-1}, b_{N-1}),

so stage l of a plan reads b_l exactly, the register is linear and time-invariant, and the QP
cannot move it (its values are fixed by x_0). Boundary meters' inputs (veh/h) sit in the
register scaled into [0, 100] (``input_scale``, % per veh/h) so that the state checks of the
MPC's problem take them; the register's states carry no cost and no binding bound
(:func:`district_mpc_config`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.coordinator.districts.split import District
from rampnet.coordinator.identification.sindyc import SINDYcModel
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc import MPCConfig

__all__ = ["DistrictModel", "district_mpc_config", "restrict_sindyc"]


def restrict_sindyc(
    model: SINDYcModel, stations: Sequence[str], inputs_s: Sequence[str], meters: Sequence[str]
) -> SINDYcModel:
    """The equations of ``stations`` over ``stations + inputs_s`` and ``meters``.

    The result is a SINDYc model over the stations ``stations`` then ``inputs_s`` and the meters
    ``meters``, with the equations of ``stations`` as ``model`` has them and none (persistence)
    for ``inputs_s``.

    Raises
    ------
    ConfigError
        An equation of ``stations`` uses a station or meter outside those given (the model's
        library reaches beyond the district's boundary), or an id the model does not have.
    """
    own, extra, mids = tuple(stations), tuple(inputs_s), tuple(meters)
    for kind, ids, known in (("station", own + extra, model.station_ids),
                             ("meter", mids, model.meter_ids)):  # fmt: skip
        unknown = [i for i in ids if i not in known]
        if unknown:
            raise ConfigError(f"the model has no {kind}(s) {unknown}")
    n = model.n_stations
    rows = [model.station_ids.index(s) for s in own]
    keep_vars = [model.station_ids.index(s) for s in own + extra]
    keep_vars += [n + model.meter_ids.index(m) for m in mids]
    coef = model.coefficients[rows]
    used = np.flatnonzero(np.any(coef != 0.0, axis=0))
    powers = model.powers[used]
    outside = np.ones(powers.shape[1], dtype=bool)
    outside[keep_vars] = False
    beyond = np.flatnonzero(np.any(powers[:, outside] != 0, axis=0))
    if beyond.size:
        names = model.variable_names
        cols = np.flatnonzero(outside)[beyond]
        raise ConfigError(
            f"the model's equations of stations {list(own)} read {[names[c] for c in cols]}, "
            f"beyond the district and its boundary: a district MPC needs a model whose "
            f"library reaches no further than the boundary's hops (rampnet identify --library "
            f"local, its neighbourhood <= the split's distance)"
        )
    sub_coef = np.zeros((len(own) + len(extra), used.size))
    sub_coef[: len(own)] = coef[:, used]
    if used.size == 0:  # no term at all: one constant term with zero weight keeps the shapes
        powers = np.zeros((1, model.powers.shape[1]), dtype=np.int64)
        sub_coef = np.zeros((len(own) + len(extra), 1))
    return SINDYcModel(
        station_ids=own + extra,
        meter_ids=mids,
        coefficients=sub_coef,
        powers=powers[:, keep_vars],
        u_scale=model.u_scale,
        config=model.config,
        interval_s=model.interval_s,
        scenario=model.scenario,
        fit_info={"restricted_from": list(model.station_ids)},
    )


class DistrictModel:
    """A district's :class:`~rampnet.coordinator.model.DynamicsModel` (module docstring).

    State: [x_P (n_P, %): its own stations, then with ``cooperative`` the neighbours' stations
    its own stations or meters act on; the register of the exogenous stations (n_E · N, %,
    station-major: the N stages of the first, then the second …); the register of the
    exogenous meters (m_E · N, their inputs times ``input_scale``)]. Input: the district's own
    meters (veh/h). The exogenous stations and meters are those the predicted stations'
    equations read beyond the district's own (and predicted) ones.

    Parameters
    ----------
    model : SINDYcModel
        The network's identified model.
    district : District
    horizon : int
        N, the MPC's horizon (register length per boundary variable).
    input_scale : float
        Register units per veh/h of a boundary meter's input (> 0); choose it so that the
        largest input maps inside [0, 100].
    cooperative : bool
        Also predict (and so let the MPC weigh) the neighbours' stations its own act on:
        the cooperative scheme's district cost (module :mod:`.scheme`).

    Raises
    ------
    ConfigError
        The equations it predicts read beyond the district's boundary, a non-SINDYc model, or
        a bad horizon or scale.
    """

    def __init__(
        self,
        model: DynamicsModel,
        district: District,
        horizon: int,
        input_scale: float,
        *,
        cooperative: bool = False,
    ) -> None:
        if not isinstance(model, SINDYcModel):
            raise ConfigError(
                f"a district MPC needs a SINDYc model (its equations restricted per district), "
                f"got {type(model).__name__}"
            )
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ConfigError(f"district model: horizon must be an integer >= 1, got {horizon!r}")
        if not (np.isfinite(input_scale) and input_scale > 0):
            raise ConfigError(f"district model: input_scale must be > 0, got {input_scale!r}")
        self.district = district
        self.horizon = int(horizon)
        self.input_scale = float(input_scale)
        self.cooperative = bool(cooperative)
        stations, meters = model.station_ids, model.meter_ids
        mask_a, mask_b = (np.asarray(mask, dtype=bool) for mask in model.jacobian_sparsity())
        own = [stations.index(s) for s in district.station_ids]
        own_m = [meters.index(m) for m in district.meter_ids]
        acted = np.zeros(len(stations), dtype=bool)
        if self.cooperative:
            acted = np.asarray(mask_a[:, own].any(axis=1) | mask_b[:, own_m].any(axis=1))
            acted[own] = False
        predicted = own + [i for i in range(len(stations)) if acted[i]]
        read_s = np.asarray(mask_a[predicted].any(axis=0), dtype=bool)
        read_s[predicted] = False
        read_m = np.asarray(mask_b[predicted].any(axis=0), dtype=bool)
        read_m[own_m] = False
        self.own_stations = tuple(district.station_ids)
        self.acted_stations = tuple(stations[i] for i in predicted[len(own) :])
        self.boundary_stations = tuple(s for i, s in enumerate(stations) if read_s[i])
        self.boundary_meters = tuple(m for j, m in enumerate(meters) if read_m[j])
        for kind, ids, allowed in (
            ("stations", self.acted_stations + self.boundary_stations,
             district.boundary_station_ids),
            ("meters", self.boundary_meters, district.boundary_meter_ids),
        ):  # fmt: skip
            beyond = [i for i in ids if i not in allowed]
            if beyond:
                raise ConfigError(
                    f"district {district.id!r}: its model reads {kind} {beyond}, beyond its "
                    f"boundary {list(allowed)}: split with more hops (the cooperative scheme "
                    f"needs twice the library's neighbourhood) or identify with a smaller "
                    f"neighbourhood (rampnet identify --library local)"
                )
        self.sub = restrict_sindyc(
            model,
            self.own_stations + self.acted_stations,
            self.boundary_stations,
            tuple(district.meter_ids) + self.boundary_meters,
        )
        n_h = self.horizon
        self.n_own = len(self.own_stations)
        self.n_pred = self.n_own + len(self.acted_stations)
        self.m_own = len(district.meter_ids)
        self.n_bs = len(self.boundary_stations)
        self.n_bm = len(self.boundary_meters)
        self.station_ids: tuple[str, ...] = (
            *self.own_stations,
            *self.acted_stations,
            *(f"boundary:{s}@{t}" for s in self.boundary_stations for t in range(n_h)),
            *(f"boundary-input:{m}@{t}" for m in self.boundary_meters for t in range(n_h)),
        )
        self.meter_ids: tuple[str, ...] = tuple(district.meter_ids)
        n = len(self.station_ids)
        # register shift: state j takes state j+1 of its variable, the last stage holds
        shift = np.zeros((n, n))
        for v in range(self.n_bs + self.n_bm):
            base = self.n_pred + v * n_h
            for stage in range(n_h):
                shift[base + stage, base + min(stage + 1, n_h - 1)] = 1.0
        self._shift = shift
        self._heads_s = self.n_pred + n_h * np.arange(self.n_bs)
        self._heads_m = self.n_pred + n_h * (self.n_bs + np.arange(self.n_bm))

    @property
    def n_register(self) -> int:
        """States of the register (n_E + m_E) · N."""
        return (self.n_bs + self.n_bm) * self.horizon

    def register(self, stations_pct: np.ndarray, inputs_veh_h: np.ndarray) -> np.ndarray:
        """Register values from the exogenous trajectories.

        Parameters
        ----------
        stations_pct : ndarray, shape (N, n_E)
            :attr:`boundary_stations`' occupancies b_0 … b_{N-1} (%), clipped into [0, 100].
        inputs_veh_h : ndarray, shape (N, m_E)
            :attr:`boundary_meters`' inputs over the stages (veh/h, >= 0).

        Returns
        -------
        ndarray, shape ((n_E + m_E) · N,)
        """
        s = np.clip(np.asarray(stations_pct, dtype=float).reshape(self.horizon, self.n_bs), 0, 100)
        u = np.asarray(inputs_veh_h, dtype=float).reshape(self.horizon, self.n_bm)
        v = np.clip(u * self.input_scale, 0.0, 100.0)
        return np.concatenate([s.T.ravel(), v.T.ravel()])

    def _sub_point(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x_sub = np.concatenate([x[: self.n_pred], x[self._heads_s]])
        u_sub = np.concatenate([u, x[self._heads_m] / self.input_scale])
        return x_sub, u_sub

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) (shape (n,)) from the district's state x (n,) and its meters' inputs u (m,)."""
        x = np.asarray(x, dtype=float)
        x_sub, u_sub = self._sub_point(x, np.asarray(u, dtype=float))
        out = self._shift @ x
        out[: self.n_pred] = self.sub.predict(x_sub, u_sub)[: self.n_pred]
        return out

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂x(k+1)/∂x (n, n) and ∂x(k+1)/∂u (n, m)."""
        x = np.asarray(x, dtype=float)
        x_sub, u_sub = self._sub_point(x, np.asarray(u, dtype=float))
        a_sub, b_sub = self.sub.jacobians(x_sub, u_sub)
        return self._assemble(a_sub, b_sub)

    def _assemble(self, a_sub: np.ndarray, b_sub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        npr, mo = self.n_pred, self.m_own
        rows = np.arange(npr)
        a = self._shift.copy()
        a[:npr] = 0.0
        a[:npr, :npr] = a_sub[:npr, :npr]
        a[np.ix_(rows, self._heads_s)] = a_sub[:npr, npr:]
        a[np.ix_(rows, self._heads_m)] = b_sub[:npr, mo:] / self.input_scale
        b = np.zeros((len(self.station_ids), mo))
        b[:npr] = b_sub[:npr, :mo]
        return a, b

    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the Jacobians may be nonzero, from the restricted model's pattern."""
        mask_a, mask_b = self.sub.jacobian_sparsity()
        a, b = self._assemble(mask_a.astype(float), mask_b.astype(float))
        return a != 0, b != 0


def _per(value: Any, ids: Sequence[str], own: Sequence[str], pad: float, n_pad: int) -> Any:
    """A per-id setting (scalar or one entry per id) restricted to ``own``, then ``n_pad``
    entries of ``pad``."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        picked = [float(arr)] * len(own)
    else:
        if arr.shape != (len(ids),):
            raise ConfigError(f"a per-element MPC setting has {arr.size} entries, need {len(ids)}")
        picked = [float(arr[list(ids).index(i)]) for i in own]
    return tuple(picked + [pad] * n_pad)


def district_mpc_config(
    config: MPCConfig, station_ids: Sequence[str], meter_ids: Sequence[str], model: DistrictModel
) -> MPCConfig:
    """The network MPC's configuration for one district's model.

    Per-station settings (weights, targets, bounds, the economic terms' data) are restricted
    to the stations it predicts (its own, and with the cooperative scheme those it acts on)
    and padded for the register (no weight, no target, x_max 100 %, so no bound
    binds); per-meter ones restricted to its meters.

    Raises
    ------
    ConfigError
        ``offset_free`` (its disturbance would drift the register), or a per-element setting of
        another size than the network's.
    """
    if config.offset_free:
        raise ConfigError("the district MPC does not take offset_free (it would move the register)")
    own_s = model.own_stations + model.acted_stations
    own_m, pad = model.meter_ids, model.n_register
    per_station = {
        "q_weight": 0.0, "p_weight": 0.0, "target": 0.0, "x_max": 100.0,
        "vehicles_per_pct": 0.0, "fd_capacity_veh_h": 0.0, "fd_critical_pct": 15.0,
    }  # fmt: skip
    changes: dict[str, Any] = {
        name: _per(getattr(config, name), station_ids, own_s, value, pad)
        for name, value in per_station.items()
    }
    for name in ("r_weight", "queue_limits", "wait_limits_s"):
        value = getattr(config, name)
        if value is not None:
            changes[name] = _per(value, meter_ids, own_m, 0.0, 0)
    return dataclasses.replace(config, **changes)
