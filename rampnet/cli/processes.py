"""The processes of the distributed runtime as commands: ``rampnet agent``, ``agent-host``,
``coordinator``, ``bridge``. ``rampnet launch`` starts them; each also runs by hand on any host of
the bus.

Each process reads one config object: ``--config FILE`` (as the launcher writes it) or its flags,
which fill in the same object field by field. A flag not given leaves the field to the config
class's default, so every default lives in its dataclass; the help texts read them from there.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from rampnet.cli.args import (
    GUI_DELAY_HELP,
    GUI_HELP,
    SCENARIO_HELP,
    START_CHOICES,
    START_HELP,
    HelpWithDefaults,
    gui_delay_ms,
    positive_seconds,
)
from rampnet.common.argtypes import seed
from rampnet.common.configfile import config_from_dict, config_to_dict, read_config
from rampnet.common.errors import ConfigError

__all__ = [
    "add_mpc_option",
    "given_flags",
    "add_process_commands",
    "config_flag",
    "mpc_overrides",
    "process_config_from_args",
    "with_mpc_changes",
]

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")
_CFG = "cfg."  # argparse dest prefix of the flags that fill in a process's config object
#: Per command, the fields (dotted paths) its flags must give without ``--config``, and the flags.
_REQUIRED = {
    "agent": {"scenario.spec": "--scenario", "agent.meter_id": "--meter"},
    "coordinator": {"scenario.spec": "--scenario"},
    "bridge": {"scenario.spec": "--scenario", "out": "--out"},
    "agent-host": {"agents": "--agent"},
}


def config_flag(p: Any, *flags: str, to: str, defaults: str | None = None, **kwargs: Any) -> None:
    """A flag that sets field ``to`` (dotted path) of the config object when it is given.

    ``defaults`` (``"module:Class"``) names the dataclass whose field (the last part of ``to``)
    holds the default the help shows.
    """
    if kwargs.get("action") in (None, "append") and "choices" not in kwargs:
        kwargs.setdefault("metavar", flags[0].lstrip("-").upper().replace("-", "_"))
    action = p.add_argument(*flags, dest=_CFG + to, default=argparse.SUPPRESS, **kwargs)
    if defaults is not None:
        module, _, cls_name = defaults.partition(":")
        action.config_default = (module, cls_name, to.rsplit(".", 1)[-1])


def given_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The config fields (dotted paths) the flags that were given set, with their values."""
    return {k[len(_CFG) :]: v for k, v in vars(args).items() if k.startswith(_CFG)}


def _add_config_file(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        type=Path,
        help="read every setting from this JSON file (as `rampnet launch` writes it under "
        "OUT/config/); then give no other setting (default: none, the flags give them)",
    )


def _add_scenario(p: argparse.ArgumentParser) -> None:
    config_flag(
        p, "--scenario", to="scenario.spec", help=SCENARIO_HELP + " (required without --config)"
    )
    config_flag(
        p,
        "--duration",
        to="scenario.duration_s",
        type=positive_seconds,
        help="analysis window (s; default: the scenario's)",
    )
    config_flag(
        p,
        "--burn-in",
        to="scenario.burn_in_s",
        type=float,
        help="burn-in before the analysis window (s; default: the scenario's)",
    )
    config_flag(p, "--start", to="scenario.burn_in", choices=START_CHOICES, help=START_HELP)


def _law(text: str) -> Any:
    from rampnet.agents.law_spec import LawSpec

    return LawSpec.parse(text)


def _fault(text: str) -> Any:
    from rampnet.common.wire.faults import FaultSpec

    return FaultSpec.parse(text)


def _add_bus(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("bus")
    bus = "rampnet.common.wire.bus:BusConfig"
    config_flag(
        g,
        "--mode",
        to="bus.mode",
        defaults=bus,
        choices=["peer", "client", "router"],
        help="Zenoh session mode",
    )
    config_flag(
        g,
        "--connect",
        to="bus.connect",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.5:7447 (repeatable; default: none)",
    )
    config_flag(
        g,
        "--listen",
        to="bus.listen",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable; default: none)",
    )
    config_flag(g, "--prefix", to="bus.prefix", defaults=bus, help="deployment prefix of every key")
    config_flag(
        g,
        "--no-multicast",
        to="bus.multicast_scouting",
        action="store_const",
        const=False,
        help="no multicast scouting (use explicit endpoints)",
    )
    config_flag(
        g,
        "--zenoh-config",
        to="bus.config_file",
        type=Path,
        help="Zenoh JSON5 config (TLS, access control) under the options above; see "
        "examples/zenoh (default: none)",
    )
    config_flag(
        g,
        "--key-file",
        to="key_file",
        type=Path,
        help="deployment key for signing (default: $RAMPNET_KEY, hex; none: unsigned)",
    )
    config_flag(
        g,
        "--inject",
        to="faults",
        metavar="SPEC",
        type=_fault,
        help="faults on what this process publishes: drop=0.3,delay=2s,seed=1 "
        "(stall=5s,steps=3-6: the process blocks before sending those steps' messages; "
        "default: none)",
    )


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` as ``{"a": {"b": 1}}``."""
    nested: dict[str, Any] = {}
    for path, value in flat.items():
        *parents, leaf = path.split(".")
        node = nested
        for name in parents:
            node = node.setdefault(name, {})
        node[leaf] = value
    return nested


def process_config_from_args(args: argparse.Namespace, cls: type[T]) -> T:
    """The process config ``cls`` from ``--config FILE`` or from the flags given.

    Parameters
    ----------
    args : Namespace
        Parsed by the ``agent``, ``coordinator`` or ``bridge`` parser of
        :func:`add_process_commands`.
    cls : dataclass type
        ``AgentProcessConfig``, ``CoordinatorProcessConfig`` or ``BridgeProcessConfig``.

    Raises
    ------
    ConfigError
        For ``--config`` with other settings, a missing required flag, or an invalid value.
    """
    given = given_flags(args)
    if args.config is not None:
        if given:
            raise ConfigError(
                f"--config {str(args.config)!r} holds every setting; give no "
                f"other (got {sorted(given)})"
            )
        return read_config(args.config, cls)
    required = _REQUIRED[args.command]
    missing = [flag for path, flag in required.items() if path not in given]
    if missing:
        raise ConfigError(
            f"give --config FILE, or {', '.join(required.values())} (missing {', '.join(missing)})"
        )
    nested = _nest(given)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):  # a section no flag touched: all its defaults
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            if dataclasses.is_dataclass(hints[f.name]):
                nested.setdefault(f.name, {})
    return config_from_dict(cls, nested, what=f"{cls.__name__} from the flags")


def mpc_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``--mpc NAME=VALUE`` values as a dict; each VALUE is JSON (``6``, ``[1, 2]``,
    ``"exact"``) or else taken as text (``exact``)."""
    changes: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--mpc {item!r} is not NAME=VALUE (e.g. horizon=6)")
        try:
            changes[name.strip()] = json.loads(text)
        except json.JSONDecodeError:
            changes[name.strip()] = text.strip()
    return changes


def with_mpc_changes(base: Any, items: Sequence[str] | None) -> Any:
    """``base`` (an MPCConfig) with ``--mpc`` changes, type-checked and validated."""
    if not items:
        return base
    return config_from_dict(
        type(base), {**config_to_dict(base), **mpc_overrides(items)}, what="--mpc"
    )


def _key(key_file: Path | None) -> bytes | None:
    from rampnet.common.wire.protocol import load_key

    key = load_key(key_file)
    if key is None:
        logging.getLogger("rampnet").warning(
            "no deployment key ($RAMPNET_KEY or --key-file): messages are not signed, so any "
            "process on the bus could send plans"
        )
    return key


def _logging() -> None:
    logging.basicConfig(
        level=logging.INFO,
        stream=sys.stderr,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )


def _cmd_agent(args: argparse.Namespace) -> int:
    from rampnet.agents.agent_process import AgentProcessConfig, run_agent

    _logging()
    config = process_config_from_args(args, AgentProcessConfig)
    scenario = config.scenario.load()
    state_law = None
    if config.agent.policy_path is not None:
        from rampnet.control.policies.state_law import PolicyStateLaw

        state_law = PolicyStateLaw(scenario, config.agent.policy_path, config.agent.meter_id)
    stats = run_agent(
        scenario,
        config.agent,
        config.bus,
        key=_key(config.key_file),
        faults=config.faults,
        stats_path=config.stats_path,
        state_law=state_law,
    )
    print(
        f"agent {stats.meter_id}: {stats.steps} steps, sources {dict(stats.sources)}, "
        f"rejected {dict(stats.rejected)}, exit: {stats.exit_reason}"
    )
    return 0


def _cmd_agent_host(args: argparse.Namespace) -> int:
    from rampnet.agents.agent_host import AgentHostConfig, run_host

    _logging()
    config = process_config_from_args(args, AgentHostConfig)

    def state_law_for(scenario: Any, agent: Any) -> Any:
        from rampnet.control.policies.state_law import PolicyStateLaw

        return PolicyStateLaw(scenario, agent.policy_path, agent.meter_id)

    code = run_host(config, state_law_for=state_law_for)
    print(f"agent host {config.name}: exit code {code}")
    return code


def _cmd_coordinator(args: argparse.Namespace) -> int:
    from rampnet.control.specs import coordinator_planner
    from rampnet.coordinator.config import CoordinatorProcessConfig
    from rampnet.coordinator.presets import mpc_config
    from rampnet.coordinator.process import run_coordinator

    _logging()
    config = process_config_from_args(args, CoordinatorProcessConfig)
    scenario = config.scenario.load()
    if args.mpc:
        if args.config is not None:
            raise ConfigError("--mpc with --config: put the MPC settings in the file")
        coordinator = config.coordinator
        if coordinator.planner != "mpc":
            raise ConfigError(f"--mpc needs the mpc planner, not {coordinator.planner!r}")
        base = mpc_config(coordinator.mpc_preset, scenario, coordinator.model_path)
        coordinator = dataclasses.replace(coordinator, mpc=with_mpc_changes(base, args.mpc))
        config = dataclasses.replace(config, coordinator=coordinator)
    run = run_coordinator(
        scenario,
        config.coordinator,
        config.bus,
        config.state_dir,
        key=_key(config.key_file),
        faults=config.faults,
        planner=coordinator_planner(scenario, config.coordinator),
    )
    print(f"coordinator {run.incarnation}: ended in phase {run.phase.value} ({run.exit_reason})")
    return 0


def _cmd_bridge(args: argparse.Namespace) -> int:
    from rampnet.sim.bridge import BridgeProcessConfig, run_bridge

    _logging()
    config = process_config_from_args(args, BridgeProcessConfig)
    path = run_bridge(
        config.scenario.load(),
        config.bridge,
        config.bus,
        config.out,
        key=_key(config.key_file),
        faults=config.faults,
        progress=config.progress,
    )
    print(f"bridge: steps written to {path}")
    return 0


def add_mpc_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--mpc",
        action="append",
        metavar="NAME=VALUE",
        help="an MPC setting over the default (repeatable), e.g. horizon=6, hessian=exact, "
        "q_weight=[1,2,1]; names as rampnet.coordinator.mpc.MPCConfig's fields (default: none, the "
        "preset's settings)",
    )


def _add_agent(sub: Any) -> None:
    p = sub.add_parser(
        "agent", help="run one ramp's agent on the bus", formatter_class=HelpWithDefaults
    )
    _add_config_file(p)
    _add_scenario(p)
    _add_bus(p)
    agent = "rampnet.agents.agent_process:AgentConfig"
    config_flag(p, "--meter", to="agent.meter_id", help="the meter id (required without --config)")
    config_flag(
        p,
        "--law",
        to="agent.law",
        defaults=agent,
        type=_law,
        help="local law: alinea, pi-alinea+q, fixed:600 …",
    )
    config_flag(
        p,
        "--no-plans",
        to="agent.expect_plans",
        action="store_false",
        help="never wait for coordinator plans",
    )
    config_flag(
        p,
        "--plan-timeout",
        to="agent.plan_timeout_s",
        defaults=agent,
        type=positive_seconds,
        help="plan wait (s)",
    )
    config_flag(
        p,
        "--bridge-grace",
        to="agent.bridge_grace_s",
        defaults=agent,
        type=float,
        help="exit after the bridge has been gone this long (s)",
    )
    config_flag(
        p,
        "--target",
        to="agent.target_pct",
        type=float,
        help="its station's target occupancy (%%; default: the scenario's)",
    )
    config_flag(
        p,
        "--policy",
        to="agent.policy_path",
        type=Path,
        help="run this trained policy (an SB3 zip or an RLlib checkpoint folder) on the "
        "network state, --law its fallback; with --no-plans (default: none, the local law)",
    )
    config_flag(
        p,
        "--stats",
        to="stats_path",
        type=Path,
        help="write the agent's counters here (JSON) at exit (default: not written)",
    )
    p.set_defaults(func=_cmd_agent)


def _add_agent_host(sub: Any) -> None:
    text = (
        "run several ramps' agents in one process, each with its own Zenoh session, in its own "
        "thread and failure domain (`rampnet launch --agents-per-process N` starts these)"
    )
    p = sub.add_parser("agent-host", help=text, description=text, formatter_class=HelpWithDefaults)
    _add_config_file(p)
    host = "rampnet.agents.agent_host:AgentHostConfig"
    config_flag(
        p,
        "--agent",
        to="agents",
        action="append",
        type=Path,
        metavar="AGENT_CONFIG",
        help="an agent's config file, as `rampnet agent --config` reads it (repeatable; required "
        "without --config)",
    )
    config_flag(p, "--name", to="name", defaults=host, help="the host's name in logs and stats")
    config_flag(
        p,
        "--stats",
        to="stats_path",
        type=Path,
        help="write the host's figures (agents, failures, peak RSS) here (JSON) at exit "
        "(default: not written)",
    )
    config_flag(
        p,
        "--log-dir",
        to="log_dir",
        type=Path,
        help="also write each agent's log lines to DIR/agent_<meter>.log (default: none)",
    )
    config_flag(
        p,
        "--commands",
        to="commands",
        action="store_true",
        help="read 'kill METER' and 'restart METER' lines on standard input",
    )
    p.set_defaults(func=_cmd_agent_host)


def _add_coordinator(sub: Any) -> None:
    p = sub.add_parser(
        "coordinator",
        help="run the coordinator (data, model, MPC, or HERO / METALINE) on the bus",
        formatter_class=HelpWithDefaults,
    )
    _add_config_file(p)
    _add_scenario(p)
    _add_bus(p)
    coordinator = "rampnet.coordinator.config:CoordinatorConfig"
    config_flag(
        p,
        "--planner",
        to="coordinator.planner",
        defaults=coordinator,
        choices=["mpc", "hero", "metaline"],
        help="plan with the MPC, or compute HERO or METALINE from each network state",
    )
    config_flag(
        p,
        "--law-settings",
        to="coordinator.law_settings",
        type=Path,
        help="--planner hero/metaline: HERO's parameters or METALINE's gains (TOML; default: "
        "the law's defaults)",
    )
    config_flag(
        p,
        "--queue-override",
        to="coordinator.queue_override",
        action="store_true",
        help="--planner metaline: raise its rates to the queue override's (metaline+q)",
    )
    config_flag(
        p,
        "--model",
        to="coordinator.model_path",
        type=Path,
        help="start from this model file (default: none; then the model an earlier run left in "
        "--state, or one learnt with --learn-online)",
    )
    config_flag(
        p,
        "--kind",
        to="coordinator.kind",
        defaults=coordinator,
        choices=["sindyc", "dmdc"],
        help="model and MPC",
    )
    config_flag(
        p,
        "--learn-online",
        to="coordinator.learn_online",
        action="store_true",
        help="collect, fit, validate, control",
    )
    config_flag(
        p,
        "--state",
        to="state_dir",
        defaults="rampnet.coordinator.config:CoordinatorProcessConfig",
        type=Path,
        help="folder for its data, model and logs, reused on restart",
    )
    config_flag(
        p,
        "--min-steps",
        to="coordinator.min_steps",
        defaults=coordinator,
        type=int,
        help="steps before the first fit",
    )
    config_flag(
        p,
        "--refit-every",
        to="coordinator.refit_every",
        defaults=coordinator,
        type=int,
        help="refit every N steps, 0: never",
    )
    config_flag(
        p,
        "--chunk-steps",
        to="coordinator.chunk_steps",
        defaults=coordinator,
        type=int,
        help="fit/hold-out chunk length",
    )
    config_flag(
        p,
        "--library",
        to="coordinator.library",
        defaults=coordinator,
        choices=["full", "local"],
        help="SINDYc library of online fits",
    )
    config_flag(
        p,
        "--bridge-grace",
        to="coordinator.bridge_grace_s",
        defaults=coordinator,
        type=float,
        help="exit after the bridge has been gone this long (s)",
    )
    add_mpc_option(p)
    p.set_defaults(func=_cmd_coordinator)


def _add_bridge(sub: Any) -> None:
    p = sub.add_parser(
        "bridge", help="run the SUMO world behind the bus", formatter_class=HelpWithDefaults
    )
    _add_config_file(p)
    _add_scenario(p)
    _add_bus(p)
    bridge = "rampnet.sim.bridge:BridgeConfig"
    config_flag(
        p,
        "--seed",
        to="bridge.seed",
        defaults=bridge,
        type=seed,
        help="SUMO's random seed (demand arrivals and driving)",
    )
    config_flag(
        p, "--out", to="out", type=Path, help="folder for steps.jsonl (required without --config)"
    )
    config_flag(
        p,
        "--deadline",
        to="bridge.deadline_s",
        defaults=bridge,
        type=positive_seconds,
        help="wait for applied rates (s)",
    )
    config_flag(
        p,
        "--start-timeout",
        to="bridge.start_timeout_s",
        defaults=bridge,
        type=positive_seconds,
        help="wait for the agents' tokens (s)",
    )
    config_flag(
        p,
        "--expect-coordinator",
        to="bridge.expect_coordinator",
        action="store_true",
        help="also wait for a coordinator",
    )
    config_flag(
        p,
        "--pace",
        to="bridge.pace_s",
        defaults=bridge,
        type=float,
        help="least wall time per control step (s; 0: as fast as possible)",
    )
    config_flag(p, "--gui", to="bridge.gui", action="store_true", help=GUI_HELP)
    config_flag(
        p,
        "--gui-delay",
        to="bridge.gui_delay_ms",
        defaults=bridge,
        type=gui_delay_ms,
        metavar="MS",
        help=GUI_DELAY_HELP,
    )
    config_flag(p, "--progress", to="progress", action="store_true", help="per-step progress bar")
    p.set_defaults(func=_cmd_bridge)


def add_process_commands(sub: Any) -> None:
    """Register ``agent``, ``agent-host``, ``coordinator`` and ``bridge`` on ``sub``."""
    _add_agent(sub)
    _add_agent_host(sub)
    _add_coordinator(sub)
    _add_bridge(sub)
