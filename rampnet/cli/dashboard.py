"""``rampnet dashboard``: the live, read-only view of a running deployment (see
:mod:`rampnet.dashboard`)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from rampnet.cli.args import HelpWithDefaults
from rampnet.common.errors import ConfigError

__all__ = ["add_dashboard_command", "dashboard_address"]


def dashboard_address(text: str) -> tuple[str, int]:
    """argparse type of ``--bind`` and ``launch --dashboard``: ``[HOST:]PORT``."""
    from rampnet.dashboard.config import parse_bind

    try:
        return parse_bind(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _cmd_dashboard(args: argparse.Namespace) -> int:
    from rampnet.common.wire.bus import BusConfig, Mode
    from rampnet.common.wire.protocol import load_key
    from rampnet.dashboard import DashboardConfig, serve_dashboard

    logging.basicConfig(
        level=logging.INFO,
        stream=sys.stderr,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    connect = tuple(args.connect or ())
    mode: Mode = args.mode or ("client" if connect else "peer")
    bus = BusConfig(
        mode=mode,
        connect=connect,
        listen=tuple(args.listen or ()),
        multicast_scouting=False if args.no_multicast else None,
        prefix=args.prefix,
        config_file=args.zenoh_config,
    )
    host, port = args.bind
    config = DashboardConfig(
        bus=bus,
        host=host,
        port=port,
        window_steps=args.window,
        exit_after_end_s=args.exit_after_end,
    )
    key = load_key(args.key_file) if args.key_file else load_key()
    if key is None:
        logging.getLogger("rampnet.dashboard").warning(
            "no deployment key ($RAMPNET_KEY or --key-file): signatures are not checked"
        )
    serve_dashboard(config, key)
    return 0


def add_dashboard_command(sub: Any) -> None:
    """Register ``dashboard`` on ``sub``."""
    text = "serve a live, read-only web view of a running deployment (joins its bus)"
    p = sub.add_parser("dashboard", help=text, description=text, formatter_class=HelpWithDefaults)
    p.add_argument(
        "--bind",
        type=dashboard_address,
        default=("127.0.0.1", 8765),
        metavar="[HOST:]PORT",
        help="where the page is served (default: 127.0.0.1:8765, this host only)",
    )
    g = p.add_argument_group("bus (as the deployment's processes join it)")
    g.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh router or peer to connect to, e.g. tcp/10.77.0.1:7447 "
        "(repeatable; default: none, find peers by scouting)",
    )
    g.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint to listen on (repeatable; default: none)",
    )
    g.add_argument(
        "--mode",
        choices=["peer", "client"],
        default=None,
        help="Zenoh session mode (default: client with --connect, else peer)",
    )
    g.add_argument("--no-multicast", action="store_true", help="no multicast scouting")
    g.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        help="Zenoh JSON5 config (TLS) under the options above; its access control "
        "is replaced by the dashboard's read-only one (default: none)",
    )
    g.add_argument("--prefix", default="rampnet", help="deployment prefix of every key")
    g.add_argument(
        "--key-file",
        type=Path,
        default=None,
        help="deployment key to check signatures (default: $RAMPNET_KEY)",
    )
    p.add_argument(
        "--window", type=int, default=20, help="steps the plan latency's p50/p99 are taken over"
    )
    p.add_argument(
        "--exit-after-end",
        type=float,
        default=None,
        metavar="S",
        help="stop S seconds after the run ended (default: serve until stopped)",
    )
    p.set_defaults(func=_cmd_dashboard)
