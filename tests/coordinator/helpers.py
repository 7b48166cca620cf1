"""A known sparse polynomial system with control, in the model's units, and its data."""

from __future__ import annotations

import numpy as np

from rampnet.coordinator.identification.dataset import Dataset, Trajectory
from rampnet.coordinator.identification.sindyc import SINDYcModel

STATIONS = ("S1", "S2", "S3")
METERS = ("M1", "M2")
U_SCALE = 0.1

#: (station, {variable index: power}, coefficient); variables z = [x0, x1, x2, 0.1 u0, 0.1 u1]
TERMS = [
    (0, {}, 2.0),
    (0, {0: 1}, -0.2),
    (0, {3: 1}, 0.01),
    (0, {0: 1, 3: 1}, -0.001),
    (0, {0: 1, 1: 1}, 0.0005),
    (1, {0: 1}, 0.1),
    (1, {1: 1}, -0.15),
    (1, {1: 1, 4: 1}, 0.0005),
    (2, {1: 1}, 0.1),
    (2, {2: 1}, -0.12),
    (2, {2: 2}, 0.0003),
]


def true_model(sign_flip: bool = False) -> SINDYcModel:
    """The known system as a SINDYc model (``sign_flip``: decay terms made growth terms)."""
    keys = []
    for _, powers, _ in TERMS:
        key = tuple(powers.get(k, 0) for k in range(5))
        if key not in keys:
            keys.append(key)
    coef = np.zeros((3, len(keys)))
    for station, powers, value in TERMS:
        key = tuple(powers.get(k, 0) for k in range(5))
        if sign_flip and value < 0 and sum(key) == 1 and key[station] == 1:
            value = -value
        coef[station, keys.index(key)] = value
    return SINDYcModel(STATIONS, METERS, coef, np.array(keys), U_SCALE)


def f_true(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Right-hand side f(x, u) (% per step), x in %, u in veh/h."""
    z = np.concatenate([x, U_SCALE * u])
    out = np.zeros(3)
    for station, powers, value in TERMS:
        out[station] += value * np.prod([z[k] ** p for k, p in powers.items()])
    return out


def simulate(seed: int, steps: int = 40, noise_pct: float = 0.0) -> Trajectory:
    """One trajectory of x(k+1) = x(k) + f(x(k), u(k)) under random rates."""
    rng = np.random.default_rng(seed)
    x = np.empty((steps, 3))
    x[0] = rng.uniform(5.0, 30.0, 3)
    u = rng.uniform(200.0, 1800.0, (steps - 1, 2))
    for k in range(steps - 1):
        x[k + 1] = x[k] + f_true(x[k], u[k])
    if noise_pct:
        x = np.clip(x + rng.normal(0.0, noise_pct, x.shape), 0.0, 100.0)
    return Trajectory(
        x=x,
        u=u,
        flow=np.full_like(x, 1500.0),
        station_ids=STATIONS,
        meter_ids=METERS,
        interval_s=120.0,
        scenario="known",
        controller="random",
        seed=seed,
    )


def known_dataset(seeds, steps: int = 40, noise_pct: float = 0.0) -> Dataset:
    return Dataset(tuple(simulate(s, steps, noise_pct) for s in seeds))


def finite_difference_jacobians(
    model, x: np.ndarray, u: np.ndarray, hx: float = 1e-5, hu: float = 1e-3
):
    """Central finite differences of model.predict: (A (n, n), B (n, m))."""
    n, m = x.size, u.size
    a = np.column_stack(
        [
            (model.predict(x + hx * e, u) - model.predict(x - hx * e, u)) / (2 * hx)
            for e in np.eye(n)
        ]
    )
    b = np.column_stack(
        [
            (model.predict(x, u + hu * e) - model.predict(x, u - hu * e)) / (2 * hu)
            for e in np.eye(m)
        ]
    )
    return a, b
