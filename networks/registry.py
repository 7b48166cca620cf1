"""Bundled scenario names, spec parsing and :func:`resolve`."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rampnet.common.errors import ConfigError

from . import (
    bottleneck,
    cache,
    corridor,
    glendale,
    glendale_day,
    glendale_morning,
    glendale_storage,
    metro,
    single,
)
from .model import Design


@dataclass(frozen=True)
class BundledScenario:
    """A bundled scenario family.

    Attributes
    ----------
    name : str
        Its name (``"corridor"``).
    description : str
        One line on what it is.
    example_spec : str
        A spec that :func:`resolve` accepts (``"corridor:25"``).
    """

    name: str
    description: str
    example_spec: str


_BUNDLED = (
    BundledScenario(
        "single",
        "One 3-lane freeway, one metered on-ramp, one station (small, for tests)",
        "single",
    ),
    BundledScenario(
        "single:merge", "As single, with the meter's signal at the merge node", "single:merge"
    ),
    BundledScenario(
        "single:jam",
        "As single, with a lane drop that backs a stop-and-go queue over the station",
        "single:jam",
    ),
    BundledScenario(
        "corridor",
        f"corridor:N - a 3-lane freeway with N metered on-ramps and N off-ramps "
        f"(1 <= N <= {corridor.MAX_RAMPS})",
        "corridor:25",
    ),
    BundledScenario(
        "glendale",
        "The study's Glendale network: 3 freeways, 8 on-ramps and stations, 6 meters",
        "glendale",
    ),
    BundledScenario(
        "glendale:dark",
        "As glendale with the meters dark through the burn-in: the stress case, an hour that "
        "starts in a network that broke down unmetered",
        "glendale:dark",
    ),
    BundledScenario(
        "glendale:day",
        "As glendale over 4.5 h: 30 min burn-in, then 4 h of demand rising into a peak "
        "(1.1x mainline, 1.2x ramps for an hour) and falling back below today's",
        "glendale:day",
    ),
    BundledScenario(
        "glendale:storage",
        "As glendale with on-ramp demands inside the meters' range: ramp queues outgrow their "
        "storage under ALINEA, yet r_max clears them",
        "glendale:storage",
    ),
    BundledScenario(
        "glendale:morning",
        "As glendale over 2.5 h of its morning shoulder: an hour of free flow rising into "
        "today's demand, the meters dark until their station calls for them",
        "glendale:morning",
    ),
    BundledScenario(
        "bottleneck",
        "4 closely spaced metered on-ramps with short storage upstream of a lane drop "
        "(capacity drop; a peak the nearest ramp cannot hold alone)",
        "bottleneck",
    ),
    BundledScenario(
        "metro",
        f"metro:GxK - a metropolitan grid: G x G corridors of one-way 3-lane freeway pairs "
        f"meeting at G**2 interchanges, K metered on-ramps a block, 4 G (G+1) K in all "
        f"(1 <= G <= {metro.MAX_CORRIDORS}, 1 <= K <= {metro.MAX_RAMPS_PER_BLOCK}); metro is "
        f"metro:large = metro:4x12 (960 meters), metro:small = metro:2x1 (24)",
        "metro:small",
    ),
)

_VALID = (
    "valid: single, single:merge, single:jam, "
    f"corridor:N (1 <= N <= {corridor.MAX_RAMPS}), glendale, glendale:dark, glendale:day, "
    "glendale:storage, glendale:morning, bottleneck, metro, metro:small, metro:large, "
    f"metro:GxK (1 <= G <= {metro.MAX_CORRIDORS}, 1 <= K <= {metro.MAX_RAMPS_PER_BLOCK}), "
    "or the path of an existing .toml scenario file"
)


def bundled() -> list[BundledScenario]:
    """The bundled scenarios, in a stable order."""
    return list(_BUNDLED)


@dataclass(frozen=True)
class _Plan:
    spec: str  # normalised
    params: dict[str, object]
    design: Callable[[], Design]


def _plan(spec: str) -> _Plan:
    name, colon, arg = spec.partition(":")
    if name == "single" and (not colon or arg in single.VARIANTS[1:]):
        variant = arg if colon else ""
        return _Plan(spec, {"variant": variant}, lambda: single.design(variant))
    if name == "glendale" and not colon:
        return _Plan(spec, {}, glendale.design)
    if name == "glendale" and arg == "dark":
        return _Plan(spec, {"start": "dark"}, lambda: glendale.design(start="dark"))
    if name == "glendale" and arg == "day":
        return _Plan(spec, {}, glendale_day.design)
    if name == "glendale" and arg == "storage":
        return _Plan(spec, {}, glendale_storage.design)
    if name == "glendale" and arg == "morning":
        return _Plan(spec, {}, glendale_morning.design)
    if name == "bottleneck" and not colon:
        return _Plan(spec, {}, bottleneck.design)
    if name == "corridor" and colon:
        if not re.fullmatch(r"[0-9]{1,6}", arg) or not 1 <= int(arg) <= corridor.MAX_RAMPS:
            raise ConfigError(
                f"bad scenario spec {spec!r}: corridor:N needs an integer "
                f"1 <= N <= {corridor.MAX_RAMPS}; {_VALID}"
            )
        n = int(arg)
        return _Plan(f"corridor:{n}", {"n": n}, lambda: corridor.design(n))
    if name == "metro":
        try:
            if colon and not arg:
                raise ConfigError("an empty size after metro: (small, large or GxK)")
            size = metro.parse_size(arg)
        except ConfigError as exc:
            raise ConfigError(f"bad scenario spec {spec!r}: {exc}; {_VALID}") from None
        return _Plan(
            size.spec,
            {"corridors": size.corridors, "ramps_per_block": size.ramps_per_block},
            lambda: metro.design(size),
        )
    raise ConfigError(f"unknown scenario spec {spec!r}; {_VALID}")


def _is_path(spec: str) -> bool:
    return spec.endswith(".toml") or "/" in spec or "\\" in spec


def resolve(spec: str) -> Path:
    """Path to a scenario TOML file.

    Parameters
    ----------
    spec : str
        A bundled scenario (``"single"``, ``"single:merge"``, ``"corridor:25"``,
        ``"glendale"``, ``"glendale:day"``, ``"glendale:storage"``, ``"glendale:morning"``,
        ``"bottleneck"``, ``"metro"``, ``"metro:small"``, ``"metro:4x12"``) or the path of an
        existing ``.toml`` file.

    Returns
    -------
    Path
        A path given is returned as is; a bundled scenario is built into the cache on first use
        (see :mod:`rampnet.networks.cache`) and its ``scenario.toml`` returned.

    Raises
    ------
    ConfigError
        If ``spec`` names no bundled scenario and no existing file.
    NetworkBuildError
        If building a bundled scenario fails.
    """
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"bad scenario spec {spec!r}; {_VALID}")
    if _is_path(spec):
        path = Path(spec)
        if not path.is_file():
            raise ConfigError(f"scenario file {spec!r} does not exist; {_VALID}")
        return path
    plan = _plan(spec)
    return cache.ensure_built(plan.spec, plan.params, plan.design)


#: Folder of the models the project ships for its bundled scenarios (made by
#: ``examples/make_glendale_model.py``).
MODELS_DIR = Path(__file__).resolve().parent / "models"


def bundled_model(scenario_name: str, kind: str) -> Path | None:
    """The shipped ``kind`` (``sindyc`` or ``dmdc``) model of a bundled scenario, or None."""
    path = MODELS_DIR / f"{scenario_name}_{kind}.json"
    return path if path.is_file() else None
