"""Controller specs of the command line (``none``, ``fixed:600``, ``alinea+q``, ``sindyc-mpc`` …).

A spec names a local law from :mod:`rampnet.agents.laws`, optionally with a parameter after a colon
(``fixed:600`` for a fixed rate of 600 veh/h) and ``+q`` to wrap it in the queue override, whose
limit per meter comes from the scenario's ``queue_limit_veh``; or an MPC: ``sindyc-mpc`` (SQP on a
SINDYc model) or ``dmd-mpc`` (one QP on a DMDc model), with the model file after a colon
(``sindyc-mpc:model.json``) or, without one, a model that ``rampnet compare`` identifies first from
ALINEA runs on training seeds; or ``district-mpc`` (the SINDYc-MPC split into districts that
exchange boundary predictions, :mod:`rampnet.coordinator.districts`; in-process only), with the
number of districts after the model file (``district-mpc:model.json:3``, ``district-mpc:3`` without
one; default 2). MPC controllers fall back to ALINEA (with ``+q``, ALINEA with queue override) for
any step whose solve fails (the district MPC: per district). ``policy:PATH`` runs a policy trained
on the ParallelEnv, a Stable-Baselines3 zip or an RLlib checkpoint folder
(:mod:`rampnet.control.policies.controller`; needs the ``marl`` extra, RLlib also the ``scale``
extra). ``hero`` (HERO: ALINEA with queue control, coordinated along each freeway's chain of ramps)
and ``metaline`` (METALINE: ALINEA with gain matrices over all stations) are network laws; a TOML
file after the colon sets HERO's parameters (``hero:params.toml``, the fields of
:class:`rampnet.agents.hero.HeroParams`) or METALINE's gains (``metaline:gains.toml``: the matrices
``k1`` and ``k2``, see :func:`rampnet.agents.metaline.load_gains`, or the fields of
:class:`rampnet.agents.metaline.MetalineDesign` for the default design). HERO has queue control
built in and takes no ``+q``; ``metaline+q`` raises METALINE's rates to the queue override's.

Distributed (``rampnet launch``), the coordinator process plans an MPC or a network law; every
agent runs its controller's local law (:attr:`ControllerSpec.local_law`) as the fallback for a
missing or late plan.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rampnet.agents.hero import Hero, HeroConfig, HeroParams
from rampnet.agents.law_spec import LawSpec, meter_target
from rampnet.agents.laws import LAW_NAMES
from rampnet.agents.metaline import (
    Metaline,
    MetalineConfig,
    MetalineDesign,
    MetalineGains,
    default_gains,
    load_gains,
)
from rampnet.agents.queue_override import QueueControl
from rampnet.common.errors import ConfigError
from rampnet.common.rates import RateBounds
from rampnet.common.scenario import Scenario
from rampnet.control.network_laws import HeroPlanner, MetalinePlanner
from rampnet.control.step_controllers import (
    DistrictMPCController,
    HeroController,
    LocalLawsController,
    MetalineController,
    MPCController,
    StepController,
)
from rampnet.coordinator.config import CoordinatorConfig, ModelKind
from rampnet.coordinator.districts.scheme import DistrictSettings
from rampnet.coordinator.identification.online import OnlineConfig
from rampnet.coordinator.mpc import MPCConfig

if TYPE_CHECKING:
    from rampnet.coordinator.identification.model_io import SavedModel

__all__ = [
    "DEFAULT_DISTRICTS",
    "DISTRICT_MPC",
    "MPC_KINDS",
    "NETWORK_LAWS",
    "ControllerSpec",
    "coordinator_planner",
    "parse_controllers",
]

#: MPC controller names and the model kind each one needs.
MPC_KINDS: dict[str, ModelKind] = {
    "sindyc-mpc": "sindyc",
    "dmd-mpc": "dmdc",
    "district-mpc": "sindyc",
}
#: The district MPC's name, and its number of districts when the spec gives none.
DISTRICT_MPC, DEFAULT_DISTRICTS = "district-mpc", 2
#: Laws computed over the whole network in one place (they read neighbouring ramps).
NETWORK_LAWS: tuple[str, ...] = ("hero", "metaline")
_POLICY = "policy"


@dataclass(frozen=True)
class ControllerSpec:
    """A parsed controller spec.

    Attributes
    ----------
    label : str
        The spec as written, used as the ``controller`` column of every result file.
    law : str
        A name from :data:`rampnet.agents.laws.LAW_NAMES`, :data:`MPC_KINDS` or
        :data:`NETWORK_LAWS`, or ``policy``.
    fixed_rate_veh_h : float or None
        Rate of a ``fixed`` controller (veh/h).
    queue_override : bool
        Wrap the local law (for an MPC: its ALINEA fallback) in the queue override.
    model_path : Path or None
        Model file of an MPC controller (None: to be identified first), or the policy file of a
        ``policy`` controller.
    mpc_config : MPCConfig or None
        MPC settings (None: those of ``mpc_preset`` for the scenario and model file).
    mpc_preset : str or None
        The MPC preset (:mod:`rampnet.coordinator.presets`) when ``mpc_config`` is None, as named in
        the spec (``sindyc-mpc@study``); None: the default
        (:data:`rampnet.coordinator.presets.DEFAULT_PRESET`).
    settings_path : Path or None
        TOML file of a network law: HERO's parameters or METALINE's gains (None: defaults).
    online : OnlineConfig or None
        An MPC that keeps learning in the loop (``+learn``, or ``+learn:SETTINGS.toml`` with the
        fields of :class:`rampnet.coordinator.identification.online.OnlineConfig`); None: its
        model stays as loaded.
    districts : int or None
        The district MPC's number of districts (``district-mpc:model.json:3``, or
        ``district-mpc:3`` for a model identified first; default
        :data:`DEFAULT_DISTRICTS`); None for every other controller.
    """

    label: str
    law: str
    fixed_rate_veh_h: float | None = None
    queue_override: bool = False
    model_path: Path | None = None
    mpc_config: MPCConfig | None = None
    mpc_preset: str | None = None
    settings_path: Path | None = None
    online: OnlineConfig | None = None
    districts: int | None = None

    @property
    def preset(self) -> str:
        """The MPC preset this controller plans with (the named one or the default)."""
        from rampnet.coordinator.presets import DEFAULT_PRESET

        return self.mpc_preset or DEFAULT_PRESET

    def with_preset(self, preset: str | None) -> ControllerSpec:
        """This spec with MPC preset ``preset`` if it is an MPC that names none (``--mpc-preset``);
        else unchanged."""
        if preset is None or not self.is_mpc or self.mpc_preset is not None:
            return self
        return dataclasses.replace(self, mpc_preset=preset)

    @property
    def is_mpc(self) -> bool:
        return self.law in MPC_KINDS

    @property
    def is_network_law(self) -> bool:
        return self.law in NETWORK_LAWS

    @property
    def uses_coordinator(self) -> bool:
        """Distributed, a coordinator process plans it (an MPC or a network law)."""
        return self.is_mpc or self.is_network_law

    @property
    def local_law(self) -> LawSpec:
        """The law every agent runs: the controller's own, or the ALINEA fallback of an MPC, a
        network law or a policy (a residual policy's baseline). HERO's is ``alinea+q``: its own
        per-ramp layer is ALINEA with queue control."""
        if self.law == _POLICY:
            return LawSpec("alinea")
        if self.uses_coordinator:
            return LawSpec("alinea", queue_override=self.queue_override or self.law == "hero")
        return LawSpec(self.law, self.fixed_rate_veh_h, self.queue_override)

    @classmethod
    def parse(cls, text: str) -> ControllerSpec:
        label = text.strip()
        body, online = _learn_suffix(label)
        body, override = (body[:-2], True) if body.endswith("+q") else (body, False)
        name, _, arg = body.partition(":")
        if online is not None and name.partition("@")[0] not in MPC_KINDS:
            raise ConfigError(f"controller {label!r}: only an MPC takes '+learn'")
        if name.partition("@")[0] in MPC_KINDS:
            from rampnet.coordinator.presets import PRESETS

            head, at, preset = body.rpartition("@")
            if at and preset not in PRESETS:
                raise ConfigError(
                    f"controller {label!r}: unknown MPC preset {preset!r}; choose from "
                    f"{list(PRESETS)}"
                )
            name, _, arg = (head if at else body).partition(":")
            districts = None
            if name == DISTRICT_MPC:
                rest, sep, tail = arg.rpartition(":")
                districts = DEFAULT_DISTRICTS
                if tail.isdigit():
                    districts, arg = int(tail), rest
                elif tail and not sep and tail.lstrip("+-").isdigit():
                    raise ConfigError(f"controller {label!r}: the districts must be >= 1")
                if districts < 1:
                    raise ConfigError(f"controller {label!r}: the districts must be >= 1")
                if online is not None:
                    raise ConfigError(f"controller {label!r}: the district MPC takes no '+learn'")
            model = Path(arg) if arg else None
            if model is not None and not model.is_file():
                raise ConfigError(f"controller {label!r}: model file {arg!r} does not exist")
            if online is not None and model is None:
                raise ConfigError(
                    f"controller {label!r}: '+learn' starts from a model file "
                    f"('{name}:model.json+learn'); without one, `rampnet learn` makes one"
                )
            return cls(label=label, law=name, queue_override=override, model_path=model,
                       mpc_preset=preset if at else None, online=online,
                       districts=districts)  # fmt: skip
        if name == _POLICY:
            if override or not (arg and (Path(arg).is_file() or Path(arg).is_dir())):
                raise ConfigError(f"controller {label!r}: needs an existing policy, "
                                  f"'policy:PATH' (a Stable-Baselines3 zip or an RLlib "
                                  f"checkpoint folder; and takes no '+q')")  # fmt: skip
            return cls(label=label, law=name, model_path=Path(arg))
        if name in NETWORK_LAWS:
            if override and name == "hero":
                raise ConfigError(
                    f"controller {label!r}: HERO takes no '+q', it has queue control built in"
                )
            if arg and not Path(arg).is_file():
                raise ConfigError(f"controller {label!r}: settings file {arg!r} does not exist")
            return cls(
                label=label,
                law=name,
                queue_override=override,
                settings_path=Path(arg) if arg else None,
            )
        if name not in LAW_NAMES:
            raise ConfigError(
                f"unknown controller {label!r}; choose from "
                f"{[*LAW_NAMES, *MPC_KINDS, *NETWORK_LAWS, _POLICY]} (e.g. 'fixed:600', "
                f"'alinea+q' for queue override, 'sindyc-mpc:model.json', 'hero', "
                f"'policy:policy.zip')"
            )
        law = LawSpec.parse(label)
        return cls(label=label, law=name, fixed_rate_veh_h=law.fixed_rate_veh_h,
                   queue_override=override)  # fmt: skip

    def station_targets(
        self, scenario: Scenario, saved: SavedModel | None = None
    ) -> np.ndarray | None:
        """Resolve the per-station targets for ``target = "auto"``; None for one ô.

        Reads the scenario's ``targets_file`` or, for an MPC without one, the MPC's model file
        (unless ``saved``, that file already read, is given). A run resolves them once:
        :meth:`build` does, and the controller it returns carries them
        (:attr:`~rampnet.control.step_controllers.StepController.station_targets_pct`).

        Parameters
        ----------
        scenario : Scenario
        saved : SavedModel, optional
            An MPC's model file as read by
            :func:`~rampnet.coordinator.identification.model_io.read_model_file`.

        Returns
        -------
        ndarray of shape (n,) or None
            The target occupancy of each station (%); None under ``target = "fixed"``.

        Raises
        ------
        ModelError
            If ``auto`` has no file to read, or the file has no targets or other stations.
        """
        if scenario.control.target != "auto":
            return None
        from rampnet.coordinator.identification.model_io import station_targets

        return station_targets(scenario, self.model_path if self.is_mpc else None, saved=saved)

    def default_mpc_config(
        self,
        scenario: Scenario,
        *,
        station_targets_pct: np.ndarray | None = None,
        saved: SavedModel | None = None,
    ) -> MPCConfig:
        """The MPC configuration of ``mpc_preset`` for the scenario and the model file
        (:func:`rampnet.coordinator.presets.mpc_config`).

        Parameters
        ----------
        scenario : Scenario
        station_targets_pct : ndarray of shape (n,), optional
            The run's resolved targets (%) under ``target = "auto"`` (default: read).
        saved : SavedModel, optional
            The model file already read (default: read it again for its targets and fits).
        """
        from rampnet.coordinator.presets import mpc_config

        return mpc_config(
            self.preset,
            scenario,
            self.model_path if self.is_mpc else None,
            targets_pct=station_targets_pct,
            saved=saved,
        )

    def check(self, scenario: Scenario) -> None:
        """Build the controller once for ``scenario`` and drop it, so that a bad rate, settings
        file, model or policy file fails before any run starts. An MPC without a model file yet
        checks its fallback law only.

        Raises
        ------
        ConfigError
            Whatever :meth:`build` raises (ModelError for a model file that does not fit).
        """
        if self.is_mpc and self.model_path is None:
            self.local_law.build_all(scenario)
        else:
            self.build(scenario)

    def build(
        self, scenario: Scenario, *, station_targets_pct: np.ndarray | None = None
    ) -> StepController:
        """A fresh controller for ``scenario`` (laws in scenario order), carrying the targets it
        tracks (:attr:`~rampnet.control.step_controllers.StepController.station_targets_pct`).

        The targets are resolved here, once (:meth:`station_targets`), and an MPC's model file
        is read once, for the model, its saved targets and the preset's fits; a run takes its
        targets from the controller built.

        Parameters
        ----------
        scenario : Scenario
        station_targets_pct : ndarray of shape (n,), optional
            Under ``target = "auto"``: per-station targets (%) already resolved for the run, to
            track instead of reading them (e.g. another controller's of the same run); unused
            under ``target = "fixed"``.

        Returns
        -------
        StepController

        Raises
        ------
        ConfigError
            A policy or MPC without its file, targets of another shape than (n,), or what the
            laws, the model file (ModelError) or the policy raise.
        """
        saved = self._read_model(scenario) if self.is_mpc else None
        targets: np.ndarray | None = None
        if scenario.control.target == "auto":
            if station_targets_pct is None:
                targets = self.station_targets(scenario, saved)
            else:
                targets = np.array(station_targets_pct, dtype=float)
                if targets.shape != (len(scenario.station_ids),):
                    raise ConfigError(
                        f"controller {self.label!r}: station_targets_pct has shape "
                        f"{targets.shape}, expected ({len(scenario.station_ids)},) (stations)"
                    )
        controller = self._build(scenario, targets, saved)
        controller.station_targets_pct = targets
        return controller

    def _read_model(self, scenario: Scenario) -> SavedModel:
        """An MPC's model file, read once and checked against the scenario."""
        if self.model_path is None:
            raise ConfigError(f"controller {self.label!r} has no model file yet")
        from rampnet.coordinator.identification.model_io import read_model_file

        return read_model_file(
            self.model_path,
            expect_stations=scenario.station_ids,
            expect_meters=scenario.meter_ids,
            expect_kind=MPC_KINDS[self.law],
            expect_interval_s=scenario.control.interval_s,
        )

    def _build(
        self, scenario: Scenario, targets: np.ndarray | None, saved: SavedModel | None
    ) -> StepController:
        """:meth:`build` with the targets resolved and an MPC's model file read."""
        if self.law == _POLICY:
            from rampnet.control.policies.controller import PolicyController

            if self.model_path is None:
                raise ConfigError(f"controller {self.label!r} has no policy file")
            return PolicyController(scenario, self.model_path, station_targets_pct=targets)
        if self.is_network_law:
            return self._network_controller(scenario, targets)
        if not self.is_mpc:
            return LocalLawsController(scenario, self.local_law.build_all(scenario, targets))
        assert saved is not None  # build reads an MPC's model file first
        fallback = LocalLawsController(scenario, self.local_law.build_all(scenario, targets))
        config = self.mpc_config or self.default_mpc_config(
            scenario, station_targets_pct=targets, saved=saved
        )
        if self.law == DISTRICT_MPC:
            return self._district_controller(scenario, saved, fallback, config)
        return MPCController(scenario, saved.model, fallback, config, linear=self.law == "dmd-mpc",
                             online=self.online)  # fmt: skip

    def _district_controller(
        self,
        scenario: Scenario,
        saved: SavedModel,
        fallback: LocalLawsController,
        config: MPCConfig,
    ) -> DistrictMPCController:
        """The district MPC on the model file: the scenario split into :attr:`districts`,
        boundaries as far as the cooperative districts' models read (twice the local library's
        neighbourhood)."""
        from rampnet.control.districts import model_districts
        from rampnet.coordinator.identification.sindyc import SINDYcModel

        model = saved.model
        if not isinstance(model, SINDYcModel) or model.config.library != "local":
            raise ConfigError(
                f"controller {self.label!r}: the district MPC needs a SINDYc model of the local "
                f"library (rampnet identify --library local)"
            )
        settings = DistrictSettings()
        split = model_districts(scenario, model, self.districts or DEFAULT_DISTRICTS,
                                cooperative=settings.cooperative)  # fmt: skip
        return DistrictMPCController(scenario, model, fallback, config, split, settings)

    def network_planner(self, scenario: Scenario) -> HeroPlanner | MetalinePlanner:
        """A fresh planner of this network law for ``scenario``, as the coordinator runs it.

        Raises
        ------
        ConfigError
            If the controller is not a network law, or its settings do not fit the scenario.
        """
        return self._network_controller(scenario, self.station_targets(scenario)).planner

    def _network_controller(
        self, scenario: Scenario, targets: np.ndarray | None
    ) -> HeroController | MetalineController:
        if self.law == "hero":
            return HeroController(scenario, Hero(self._hero_config(scenario, targets)))
        if self.law == "metaline":
            metaline = Metaline(self._metaline_config(scenario, targets))
            return MetalineController(scenario, metaline, self._queue_controls(scenario))
        raise ConfigError(f"controller {self.label!r} is not a network law ({NETWORK_LAWS})")

    def _settings(self) -> dict[str, object]:
        """The network law's settings file as a table ({} without one)."""
        if self.settings_path is None:
            return {}
        try:
            return tomllib.loads(self.settings_path.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(
                f"controller {self.label!r}: settings file "
                f"{str(self.settings_path)!r} cannot be read: {exc}"
            ) from exc

    def _queue_limits(self, scenario: Scenario) -> tuple[float, ...]:
        """Every meter's ``queue_limit_veh`` (its storage, veh), or a ConfigError naming one."""
        for meter in scenario.meters:
            if meter.queue_limit_veh is None:
                raise ConfigError(
                    f"controller {self.label!r}: meter {meter.id!r} has no queue_limit_veh (its "
                    f"storage) in scenario {scenario.name!r}"
                )
        return tuple(float(m.queue_limit_veh or 0.0) for m in scenario.meters)

    def _queue_controls(self, scenario: Scenario) -> list[QueueControl] | None:
        """One queue control per meter for ``+q``, else None."""
        if not self.queue_override:
            return None
        control = scenario.control
        bounds = RateBounds(control.r_min_veh_h, control.r_max_veh_h)
        return [
            QueueControl(limit, control.interval_s, bounds, wait)
            for limit, wait in zip(
                self._queue_limits(scenario), scenario.wait_limits_s, strict=True
            )
        ]

    def _hero_config(self, scenario: Scenario, targets: np.ndarray | None) -> HeroConfig:
        from rampnet.control.ramp_chains import ramp_chains

        control = scenario.control
        own = [meter_target(scenario, i, targets) for i in range(len(scenario.meters))]
        return HeroConfig(
            meter_ids=scenario.meter_ids,
            target_occupancy_pct=tuple(
                control.target_occupancy_pct if t is None else t for t in own
            ),
            queue_limit_veh=self._queue_limits(scenario),
            chains=ramp_chains(scenario),
            interval_s=control.interval_s,
            bounds=RateBounds(control.r_min_veh_h, control.r_max_veh_h),
            params=_from_table(HeroParams, self._settings(), self.label),
            max_wait_s=scenario.wait_limits_s,
        )

    def _metaline_config(self, scenario: Scenario, targets: np.ndarray | None) -> MetalineConfig:
        settings = self._settings()
        stations = tuple(scenario.station_index(m.station) for m in scenario.meters)
        if {"k1", "k2"} & set(settings):
            assert self.settings_path is not None  # settings came from this file
            gains: MetalineGains = load_gains(
                self.settings_path, scenario.station_ids, scenario.meter_ids
            )
        else:
            from rampnet.coordinator.identification.topology import topology_from_scenario

            design = _from_table(MetalineDesign, settings, self.label)
            gains = default_gains(stations, topology_from_scenario(scenario).hops(), design)
        control = scenario.control
        n = len(scenario.stations)
        return MetalineConfig(
            meter_ids=scenario.meter_ids,
            station_ids=scenario.station_ids,
            meter_stations=stations,
            target_occupancy_pct=tuple(
                [control.target_occupancy_pct] * n if targets is None else map(float, targets)
            ),
            gains=gains,
            bounds=RateBounds(control.r_min_veh_h, control.r_max_veh_h),
        )


def _from_table(cls: type, table: dict[str, object], label: str) -> Any:
    """``cls(**table)``, naming unknown keys and the valid ones."""
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(table) - set(valid))
    if unknown:
        raise ConfigError(f"controller {label!r}: unknown setting(s) {unknown}; valid: {valid}")
    return cls(**table)


def coordinator_planner(
    scenario: Scenario, config: CoordinatorConfig
) -> HeroPlanner | MetalinePlanner | None:
    """The network law a coordinator with ``config`` plans with; None for the MPC (the
    coordinator builds that from its model).

    Raises
    ------
    ConfigError
        If the law's settings file or the scenario does not fit it (e.g. a meter without
        ``queue_limit_veh`` for HERO).
    """
    if config.planner == "mpc":
        return None
    label = config.planner + ("" if config.law_settings is None else f":{config.law_settings}")
    spec = ControllerSpec(
        label=label + ("+q" if config.queue_override else ""),
        law=config.planner,
        queue_override=config.queue_override,
        settings_path=config.law_settings,
    )
    return spec.network_planner(scenario)


def _learn_suffix(label: str) -> tuple[str, OnlineConfig | None]:
    """Split ``+learn`` or ``+learn:SETTINGS.toml`` off the end of a spec."""
    head, sep, tail = label.rpartition("+learn")
    if not sep or (tail and not tail.startswith(":")):
        return label, None
    if not tail:
        return head, OnlineConfig()
    path = Path(tail[1:])
    if not path.is_file():
        raise ConfigError(
            f"controller {label!r}: online learning settings {str(path)!r} do not exist"
        )
    try:
        fields = tomllib.loads(path.read_text())
        return head, OnlineConfig(**fields)
    except (tomllib.TOMLDecodeError, TypeError) as exc:
        raise ConfigError(f"controller {label!r}: {path}: {exc}") from None


def parse_controllers(text: str) -> list[ControllerSpec]:
    """Parse a comma-separated list of controller specs; duplicates are rejected."""
    specs = [ControllerSpec.parse(part) for part in text.split(",") if part.strip()]
    if not specs:
        raise ConfigError("no controller given")
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"a controller is listed twice: {labels}")
    return specs
