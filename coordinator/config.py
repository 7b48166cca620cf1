"""The coordinator's settings and the config of its process.

:class:`CoordinatorProcessConfig` is everything ``rampnet coordinator`` needs: the launcher writes
it as a file (``--config FILE``) and the command's flags fill in the same object. The MPC is either
given whole (``CoordinatorConfig.mpc``) or built from a preset for every model the coordinator loads
(:func:`rampnet.coordinator.presets.mpc_config`, the one place MPCs are configured, for the
coordinator process and the in-process runner alike). With ``planner`` HERO or METALINE the
coordinator plans with that network law instead, which the application builds from the scenario and
these settings (see :mod:`rampnet.coordinator.planner`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BRIDGE_GRACE_S, BusConfig
from rampnet.common.wire.faults import FaultSpec
from rampnet.coordinator.identification.online import OnlineConfig
from rampnet.coordinator.mpc import MPCConfig
from rampnet.coordinator.mpc.config import DEFAULT_PRESET
from rampnet.networks import ScenarioRef

__all__ = ["PLANNERS", "CoordinatorConfig", "CoordinatorProcessConfig", "ModelKind", "PlannerKind"]

#: The model (and MPC) kinds: SINDYc with the SQP, DMDc with one QP a step.
ModelKind = Literal["sindyc", "dmdc"]
#: What the coordinator plans with: the MPC on its model, or a network law (HERO, METALINE).
PlannerKind = Literal["mpc", "hero", "metaline"]
PLANNERS: tuple[PlannerKind, ...] = ("mpc", "hero", "metaline")


@dataclass(frozen=True)
class CoordinatorConfig:
    """Settings of the coordinator.

    Parameters
    ----------
    kind : {"sindyc", "dmdc"}
        Model and MPC: SINDYc with the SQP, or DMDc with one QP a step.
    model_path : Path, optional
        Start from this model file (straight to CONTROLLING).
    learn_online : bool
        Run the full life cycle (collect, fit, validate, control). An MPC needs this or a
        model file; a network law takes neither.
    min_steps : int
        Steps to record before the first fit.
    refit_every : int
        Refit after this many more steps (0: never).
    chunk_steps : int
        Length of the chunks recorded data is cut into for fitting and hold-out (steps).
    library : {"full", "local"}
        SINDYc library for online fits.
    bridge_grace_s : float
        Exit when the bridge's token has been gone this long (s).
    mpc : MPCConfig, optional
        Every MPC setting; None: those of ``mpc_preset`` for each model it loads (so
        per-station targets follow a refitted model's).
    mpc_preset : {"study", "rampnet"}
        The preset (:mod:`rampnet.coordinator.presets`) when ``mpc`` is None.
    planner : {"mpc", "hero", "metaline"}
        Plan with the MPC, or with HERO or METALINE computed from each network state (it plans
        from the first step: no model, no MPC settings).
    law_settings : Path, optional
        The network law's settings file: HERO's parameters or METALINE's gains or design
        (TOML, as after the colon of ``hero:FILE`` / ``metaline:FILE``); None: its defaults.
    queue_override : bool
        METALINE only: raise its rates to the queue override's (``metaline+q``).
    online : OnlineConfig, optional
        Keep correcting the model in the loop (``+learn``; the mechanism of
        :mod:`rampnet.coordinator.identification.online`, as in-process), from the model file or
        from the first model the life cycle accepted.
    """

    kind: ModelKind = "sindyc"
    model_path: Path | None = None
    learn_online: bool = False
    min_steps: int = 20
    refit_every: int = 0
    chunk_steps: int = 8
    library: Literal["full", "local"] = "full"
    bridge_grace_s: float = BRIDGE_GRACE_S
    mpc: MPCConfig | None = None
    mpc_preset: Literal["study", "rampnet"] = DEFAULT_PRESET
    planner: PlannerKind = "mpc"
    law_settings: Path | None = None
    queue_override: bool = False
    online: OnlineConfig | None = None

    def __post_init__(self) -> None:
        if self.mpc_preset not in ("study", "rampnet"):
            raise ConfigError(f"mpc_preset must be study or rampnet, got {self.mpc_preset!r}")
        if self.kind not in ("sindyc", "dmdc"):
            raise ConfigError(f"coordinator kind must be sindyc or dmdc, got {self.kind!r}")
        if self.library not in ("full", "local"):
            raise ConfigError(f"coordinator library must be full or local, got {self.library!r}")
        self._check_planner()
        if self.min_steps < 2 * self.chunk_steps:
            raise ConfigError(
                f"min_steps ({self.min_steps}) must be at least two chunks "
                f"(2 × chunk_steps = {2 * self.chunk_steps})"
            )
        if self.chunk_steps < 4 or self.refit_every < 0:
            raise ConfigError(
                f"chunk_steps must be >= 4 and refit_every >= 0, got chunk_steps="
                f"{self.chunk_steps!r}, refit_every={self.refit_every!r}"
            )
        if not 0.0 <= self.bridge_grace_s <= 86400.0:
            raise ConfigError(
                f"bridge_grace_s must be in [0, 86400] s, got {self.bridge_grace_s!r}"
            )

    def _check_planner(self) -> None:
        planner = self.planner
        if planner not in PLANNERS:
            raise ConfigError(f"coordinator planner must be one of {PLANNERS}, got {planner!r}")
        if planner == "mpc":
            if self.model_path is None and not self.learn_online:
                raise ConfigError("the coordinator needs a model file or learn_online")
            if self.law_settings is not None or self.queue_override:
                raise ConfigError(
                    "law_settings and queue_override are for a network-law planner (hero, "
                    "metaline), not the mpc"
                )
            return
        uses = [name for name, value in (("model_path", self.model_path),
                                         ("learn_online", self.learn_online),
                                         ("mpc", self.mpc)) if value]  # fmt: skip
        if uses:
            raise ConfigError(
                f"coordinator planner {planner!r} plans without a model or MPC, but "
                f"{', '.join(uses)} is set"
            )
        if self.queue_override and planner != "metaline":
            raise ConfigError(
                f"queue_override is for metaline; {planner!r} has queue control built in"
            )
        if self.law_settings is not None and not Path(self.law_settings).is_file():
            raise ConfigError(
                f"coordinator planner {planner!r}: settings file "
                f"{str(self.law_settings)!r} does not exist"
            )


@dataclass(frozen=True)
class CoordinatorProcessConfig:
    """Everything one ``rampnet coordinator`` process needs (see the module docstring).

    Parameters
    ----------
    scenario : ScenarioRef
    coordinator : CoordinatorConfig
    state_dir : Path
        Its data, model and logs; reused on restart.
    bus : BusConfig
    faults : FaultSpec, optional
        Faults its fault layer injects into what it publishes.
    key_file : Path, optional
        The deployment key (default: ``$RAMPNET_KEY``).
    """

    scenario: ScenarioRef
    coordinator: CoordinatorConfig
    state_dir: Path = Path("coordinator-state")
    bus: BusConfig = field(default_factory=BusConfig)
    faults: FaultSpec | None = None
    key_file: Path | None = None
