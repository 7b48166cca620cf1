"""``rampnet launch``: the distributed system from one command (see :mod:`rampnet.launch.run`); the
processes it starts are the commands of :mod:`rampnet.cli.processes`."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import signal
from pathlib import Path
from typing import Any

from rampnet.cli.args import (
    GUI_DELAY_HELP,
    GUI_HELP,
    SCENARIO_HELP,
    START_CHOICES,
    START_HELP,
    HelpWithDefaults,
    controller,
    gui_delay_ms,
    positive_seconds,
    scenario_from_args,
    warn_demand_window,
)
from rampnet.cli.dashboard import dashboard_address
from rampnet.cli.processes import (
    add_mpc_option,
    add_process_commands,
    config_flag,
    given_flags,
    with_mpc_changes,
)
from rampnet.common.argtypes import seed
from rampnet.common.errors import ConfigError
from rampnet.coordinator.presets import DEFAULT_PRESET

__all__ = ["add_distributed_commands"]


def _cmd_launch(args: argparse.Namespace) -> int:
    from rampnet import networks
    from rampnet.cli.console import distributed_line, summary_lines
    from rampnet.control.specs import MPC_KINDS, ControllerSpec
    from rampnet.launch.config import LaunchConfig
    from rampnet.launch.fault_plan import FaultPlan
    from rampnet.launch.run import launch

    scenario = scenario_from_args(args)
    warn_demand_window(scenario)
    faults = FaultPlan.parse(args.inject or [], scenario.meter_ids)
    spec = ControllerSpec.parse(args.controller)
    given = {k: tuple(v) if isinstance(v, list) else v for k, v in given_flags(args).items()}
    spec = spec.with_preset(args.mpc_preset)
    if spec.is_mpc and spec.model_path is None and not given.get("learn_online"):
        shipped = networks.bundled_model(scenario.name, MPC_KINDS[spec.law])
        if shipped is not None:
            spec = dataclasses.replace(spec, model_path=shipped)
    if args.mpc:
        if not spec.is_mpc:
            raise ConfigError(f"--mpc needs an MPC controller, not {spec.label!r}")
        mpc = with_mpc_changes(spec.default_mpc_config(scenario), args.mpc)
        spec = dataclasses.replace(spec, mpc_config=mpc)
    config = LaunchConfig(controller=spec, faults=faults, **given)  # type: ignore[arg-type]

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    # SIGTERM (a supervisor stopping the run) stops every child as Ctrl-C does.
    signal.signal(signal.SIGTERM, stop)
    output = launch(scenario, config, Path(args.out), progress=not args.no_progress)
    print("\n".join(summary_lines(output.summary)))
    print(distributed_line(output.distributed))
    print(f"\nresults written to {output.out}")
    return 0


def _add_launch(sub: Any) -> None:
    text = "run the distributed system: bridge, agents, coordinator"
    p = sub.add_parser("launch", help=text, description=text, formatter_class=HelpWithDefaults)
    launch = "rampnet.launch.config:LaunchConfig"
    p.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    p.add_argument(
        "--duration", type=positive_seconds, help="analysis window (s; default: the scenario's)"
    )
    p.add_argument(
        "--burn-in",
        type=float,
        help="burn-in before the analysis window (s; default: the scenario's)",
    )
    p.add_argument("--start", choices=START_CHOICES, help=START_HELP)
    p.add_argument(
        "--mpc-preset",
        choices=["rampnet", "study"],
        default=None,
        help="MPC formulation of sindyc-mpc / dmd-mpc without a preset in their spec "
        "('sindyc-mpc@study'): the ramp-aware 'rampnet' or the study's (default: "
        f"{DEFAULT_PRESET})",
    )
    p.add_argument(
        "--controller",
        type=controller,
        default="alinea",
        help="one controller: none, fixed:RATE (veh/h), alinea, pi-alinea, fl-alinea (every "
        "agent runs it); sindyc-mpc[:MODEL] / dmd-mpc[:MODEL] (the coordinator's MPC; without "
        "MODEL the model shipped for the scenario, or --learn-online), hero[:PARAMS.toml] / "
        "metaline[:GAINS.toml] (planned by the coordinator); append +q for the queue override",
    )
    config_flag(
        p,
        "--seed",
        to="seed",
        defaults=launch,
        type=seed,
        help="SUMO's random seed (demand arrivals and driving)",
    )
    p.add_argument("--out", required=True, help="results folder")
    config_flag(
        p,
        "--plan-timeout",
        to="plan_timeout_s",
        defaults=launch,
        type=positive_seconds,
        help="agents' wait for a plan after their measurement (s)",
    )
    config_flag(
        p,
        "--deadline",
        to="deadline_s",
        defaults=launch,
        type=positive_seconds,
        help="bridge's wait for applied rates (s)",
    )
    config_flag(
        p,
        "--listen",
        to="listen",
        action="append",
        metavar="ENDPOINT",
        help="endpoint the launcher's bus listens on (default: a free loopback port)",
    )
    config_flag(
        p,
        "--connect",
        to="connect",
        action="append",
        metavar="ENDPOINT",
        help="also connect the launcher's bus to this router or peer (default: none)",
    )
    config_flag(p, "--prefix", to="prefix", defaults=launch, help="deployment prefix of every key")
    config_flag(
        p, "--key-file", to="key_file", type=Path, help="deployment key (default: fresh per run)"
    )
    config_flag(
        p,
        "--learn-online",
        to="learn_online",
        action="store_true",
        help="coordinator: collect, fit, validate, then control",
    )
    p.add_argument(
        "--inject",
        action="append",
        metavar="FAULT",
        help="a fault (repeatable): drop=0.3,delay=2s (the coordinator's plans), "
        "agent:drop=0.1, kill-coordinator@5, restart-coordinator@8, kill-agent:ID@3, "
        "restart-agent:ID@6, kill-bridge@4, slow-coordinator:5s@3-6 (default: none)",
    )
    config_flag(
        p,
        "--pace",
        to="pace_s",
        defaults=launch,
        type=float,
        help="least wall time per step (s; 0: no pacing)",
    )
    config_flag(
        p,
        "--bridge-grace",
        to="bridge_grace_s",
        defaults=launch,
        type=float,
        help="agents and coordinator exit after the bridge is gone this long (s)",
    )
    config_flag(
        p,
        "--min-steps",
        to="min_steps",
        defaults=launch,
        type=int,
        help="--learn-online: steps before the fit",
    )
    config_flag(
        p,
        "--refit-every",
        to="refit_every",
        defaults=launch,
        type=int,
        help="--learn-online: refit period (0: never)",
    )
    config_flag(
        p,
        "--allow-rejected",
        to="allow_rejected",
        action="store_true",
        help="run the MPC on a model its validation rejected (recorded in runs.json); without "
        "it such a model is refused before anything starts",
    )
    config_flag(
        p, "--gui", to="gui", action="store_true", help=f"{GUI_HELP}; the bridge's world runs in it"
    )
    config_flag(
        p,
        "--gui-delay",
        to="gui_delay_ms",
        defaults=launch,
        type=gui_delay_ms,
        metavar="MS",
        help=GUI_DELAY_HELP,
    )
    config_flag(
        p,
        "--dashboard",
        to="dashboard",
        type=dashboard_address,
        metavar="[HOST:]PORT",
        help="serve the live, read-only dashboard of the run on this address (a port alone: "
        "127.0.0.1:PORT); it stops a second after the run (default: none)",
    )
    config_flag(
        p,
        "--start-timeout",
        to="start_timeout_s",
        defaults=launch,
        type=positive_seconds,
        help="how long to wait for every agent's (and the coordinator's) token before the run (s)",
    )
    config_flag(
        p,
        "--agents-per-process",
        to="agents_per_process",
        defaults=launch,
        type=int,
        metavar="N",
        help="agents per process: 1, one `rampnet agent` process per meter; N > 1, one "
        "`rampnet agent-host` process per N agents, each agent with its own Zenoh session, "
        "thread and failure domain (kill-agent / restart-agent faults stop and start it in its "
        "host)",
    )
    add_mpc_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_launch)


def _cmd_router(args: argparse.Namespace) -> int:
    from rampnet.common.wire.bus import BusConfig
    from rampnet.launch.router import run_router

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    bus = BusConfig(mode="router", listen=tuple(args.listen), connect=tuple(args.connect or ()),
                    multicast_scouting=False if args.no_multicast else None,
                    prefix=args.prefix, config_file=args.zenoh_config)  # fmt: skip
    ran_s = run_router(bus)
    print(f"router: stopped after {ran_s:.1f} s")
    return 0


def _add_router(sub: Any) -> None:
    text = "run a Zenoh router for processes on several hosts (when no zenohd is at hand)"
    p = sub.add_parser("router", help=text, description=text, formatter_class=HelpWithDefaults)
    p.add_argument("--listen", action="append", required=True, metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")  # fmt: skip
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="another router to connect to (repeatable; default: none)")  # fmt: skip
    p.add_argument("--no-multicast", action="store_true",
                   help="no multicast scouting (explicit endpoints only)")  # fmt: skip
    p.add_argument("--prefix", default="rampnet", help="deployment prefix (for its logs only)")
    p.add_argument("--zenoh-config", type=Path, default=None,
                   help="Zenoh JSON5 config (TLS, access control) under the options above "
                   "(default: none)")  # fmt: skip
    p.set_defaults(func=_cmd_router)


def add_distributed_commands(sub: Any) -> None:
    """Register ``launch``, ``router``, ``agent``, ``agent-host``, ``coordinator`` and ``bridge``
    on ``sub``."""
    _add_launch(sub)
    _add_router(sub)
    add_process_commands(sub)
