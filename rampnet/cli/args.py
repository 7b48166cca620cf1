"""Argument types, help texts and the help formatter shared by the ``rampnet`` subcommands."""

from __future__ import annotations

import argparse
import difflib
import importlib
import re
import sys

from rampnet.common.configfile import default_of
from rampnet.common.scenario import Scenario
from rampnet.sim.gui import MAX_DELAY_MS

__all__ = [
    "controller",
    "controller_list",
    "GUI_DELAY_HELP",
    "GUI_HELP",
    "gui_delay_ms",
    "START_CHOICES",
    "START_HELP",
    "CONTROLLERS_HELP",
    "SCENARIO_HELP",
    "HelpWithDefaults",
    "positive_seconds",
    "scenario_from_args",
    "warn_demand_window",
]

#: ``--scenario`` of every command; the ranges are :data:`rampnet.networks.corridor.MAX_RAMPS` and
#: :data:`rampnet.networks.metro.MAX_CORRIDORS` / ``MAX_RAMPS_PER_BLOCK`` (a test holds them and the
#: README together; building the parser imports no network module).
SCENARIO_HELP = (
    "a bundled scenario (single, single:merge, single:jam, corridor:N with 1 <= N <= 200, "
    "glendale (the study's start: ALINEA through the burn-in), glendale:dark (meters dark "
    "through it), glendale:day, glendale:storage (ramp demands the meters can serve), "
    "glendale:morning (free flow rising, meters dark until needed), bottleneck, metro "
    "(a metropolitan grid of freeways with 960 metered on-ramps; metro:large), metro:small "
    "(24), metro:GxK with 1 <= G <= 5 corridors each way and 1 <= K <= 15 ramps a block; "
    "`rampnet scenarios` lists them) or a scenario .toml file"
)
#: ``compare --controllers``.
CONTROLLERS_HELP = (
    "comma-separated controllers: none, fixed:RATE (veh/h), alinea, pi-alinea, fl-alinea, "
    "sindyc-mpc[:MODEL], dmd-mpc[:MODEL] (without MODEL identified first from ALINEA runs on "
    "--train-seeds), district-mpc[:MODEL][:K] (the SINDYc-MPC in K districts exchanging "
    "boundary predictions, default 2; a local-library model), hero[:PARAMS.toml], "
    "metaline[:GAINS.toml], policy:PATH (a Stable-Baselines3 policy); append +q for the queue "
    "override (hero has it built in)"
)


class HelpWithDefaults(argparse.HelpFormatter):
    """Shows every option's default, as argparse's ``ArgumentDefaultsHelpFormatter`` does.

    A process flag's default is read from its config class (``config_default``, see
    :func:`rampnet.cli.processes.config_flag`) only when help is shown, so building the parser
    imports no config module. An option whose help already says its default, a flag without
    a value (``store_true``: off unless given) and an option without a default (None, whose help
    says what then happens) are left as written.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = super()._get_help_string(action) or ""
        if "(default" in text or action.nargs == 0 or not action.option_strings:
            return text
        source = getattr(action, "config_default", None)
        if source is not None:
            module, cls_name, name = source
            shown = default_of(getattr(importlib.import_module(module), cls_name), name)
            shown = getattr(shown, "label", shown)
        elif action.default is None or action.default is argparse.SUPPRESS:
            return text
        else:
            shown = action.default
        if isinstance(shown, (list, tuple)):
            shown = ",".join(map(str, shown))
        return f"{text} (default: {str(shown).replace('%', '%%')})"


#: ``--gui`` of ``compare``, ``launch`` and ``bridge`` (each adds what it shows).
GUI_HELP = (
    "run the world in sumo-gui (over TraCI) with the meters' signals drawn at their stop lines: "
    "it starts at once and closes at the run's end; needs a display ($DISPLAY)"
)
#: ``--gui-delay``.
GUI_DELAY_HELP = "with --gui: wall time between two SUMO steps (ms; 0: as fast as it draws)"


def gui_delay_ms(text: str) -> float:
    """An argparse type: the GUI's delay between SUMO steps, in [0, 10000] ms."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected milliseconds, got {text!r}") from None
    if not 0.0 <= value <= MAX_DELAY_MS:  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"expected a delay in [0, {MAX_DELAY_MS:g}] ms, got {text!r}"
        )
    return value


def positive_seconds(text: str) -> float:
    """An argparse type: a positive number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


#: ``--start``: how the meters run through the burn-in (``[control] burn_in``).
START_HELP = (
    "how the meters run through the burn-in: dark, law (the controller from its second "
    "interval) or alinea (ALINEA from its second interval whatever the controller, the study's "
    "start) (default: the scenario's)"
)
START_CHOICES = ("dark", "law", "alinea")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """``--scenario`` loaded, with ``--duration``, ``--burn-in`` (s) and ``--start`` applied when
    given."""
    from rampnet.networks import ScenarioRef

    start = getattr(args, "start", None)
    return ScenarioRef(args.scenario, args.duration, args.burn_in, start).load()


def warn_demand_window(scenario: Scenario) -> None:
    """Warn on stderr where the scenario's analysis window outlasts the demand of its route
    files, or the demand starts after the burn-in (with the times; nothing stops)."""
    from rampnet.networks.demand_window import demand_span, window_warnings

    c = scenario.control
    for warning in window_warnings(demand_span(scenario.sumo.routes), c.burn_in_s, c.duration_s):
        print(f"rampnet: warning: {warning}", file=sys.stderr)


def _controller_families() -> tuple[str, ...]:
    """Every controller name a spec starts with (``alinea``, ``sindyc-mpc``, ``policy`` …)."""
    from rampnet.agents.laws import LAW_NAMES
    from rampnet.control.specs import MPC_KINDS, NETWORK_LAWS

    return (*LAW_NAMES, *MPC_KINDS, *NETWORK_LAWS, "policy")


def _normalized(text: str, families: tuple[str, ...]) -> str:
    """One controller spec with its name part in lower case (``ALINEA+Q`` -> ``alinea+q``),
    what follows its first ``:`` (a rate, a file path) as written; an unknown name gets a
    "did you mean"."""
    spec = text.strip()
    head, colon, rest = spec.partition(":")
    head = head.lower()
    family = re.split(r"[+@]", head, maxsplit=1)[0]
    if family not in families:
        close = difflib.get_close_matches(family, families, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise argparse.ArgumentTypeError(
            f"unknown controller {spec!r}{hint} (controllers: {', '.join(families)}; see --help)"
        )
    return head + colon + rest


def controller_list(text: str) -> str:
    """An argparse type: comma-separated controller specs, each name known (a close one
    suggested, by :mod:`difflib`) and put in lower case (``ALINEA`` is ``alinea``; file
    paths inside a spec stay as written); returned as one string for
    :func:`rampnet.control.specs.parse_controllers`."""
    parts = text.split(",")
    if not any(p.strip() for p in parts) or any(not p.strip() for p in parts):
        raise argparse.ArgumentTypeError(
            f"expected controllers separated by single commas like none,alinea, got {text!r}"
        )
    families = _controller_families()
    return ",".join(_normalized(p, families) for p in parts)


def controller(text: str) -> str:
    """An argparse type: one controller spec, checked and normalized as by
    :func:`controller_list`."""
    if not text.strip() or "," in text:
        raise argparse.ArgumentTypeError(f"expected one controller like alinea, got {text!r}")
    return _normalized(text, _controller_families())
