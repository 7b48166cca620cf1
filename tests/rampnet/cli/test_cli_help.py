"""The command line's help: version, description, every option's default, the names a user can
give; and the README agreeing with it (no SUMO)."""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import pytest

import rampnet
from rampnet.cli.args import CONTROLLERS_HELP, SCENARIO_HELP
from rampnet.cli.main import build_parser, main
from rampnet.networks.corridor import MAX_RAMPS
from rampnet.networks.metro import MAX_CORRIDORS, MAX_RAMPS_PER_BLOCK, NAMED_SIZES

ROOT = Path(__file__).resolve().parents[3]


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"rampnet {rampnet.__version__}"


def test_top_level_help_says_what_rampnet_is() -> None:
    text = build_parser().format_help()
    assert "coordinated freeway ramp metering on SUMO" in text
    for command in ("compare", "launch", "identify", "report", "--version"):
        assert command in text


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_option_shows_its_default(name: str) -> None:
    """Each option that takes a value says its default, or that it is required (flags without a
    value are off unless given)."""
    parser = _commands()[name]
    formatter = parser._get_formatter()
    for action in parser._actions:
        if not action.option_strings or action.nargs == 0:
            continue
        text = formatter._get_help_string(action) or ""
        assert action.required or "required" in text or "(default" in text or "default:" in text, (
            f"{name} {action.option_strings[0]}: {text!r}"
        )
    parser.format_help()  # every help string formats


def test_process_flags_show_their_config_class_default() -> None:
    help_text = " ".join(_commands()["bridge"].format_help().split())
    assert "SUMO's random seed (demand arrivals and driving) (default: 1)" in help_text
    launch = " ".join(_commands()["launch"].format_help().split())
    assert "(default: 1.0)" in launch  # --plan-timeout, from AgentConfig


def test_identify_explains_kind_and_library() -> None:
    text = " ".join(_commands()["identify"].format_help().split())
    assert "dmdc: a linear model x(k+1) = A x(k) + B u(k)" in text
    assert "local (each station's terms over its network neighbours only)" in text
    assert "(default: sindyc)" in text and "(default: full)" in text


def test_scenario_and_controller_help_list_every_name() -> None:
    for name in (
        "single,",
        "single:merge",
        "single:jam",
        "corridor:N",
        "glendale",
        "glendale:day",
        "glendale:storage",
        "glendale:morning",
        "bottleneck",
        "metro ",
        "metro:large",
        "metro:small",
        "metro:GxK",
    ):
        assert name in SCENARIO_HELP
    assert f"1 <= N <= {MAX_RAMPS}" in SCENARIO_HELP
    assert f"1 <= G <= {MAX_CORRIDORS}" in SCENARIO_HELP
    assert f"1 <= K <= {MAX_RAMPS_PER_BLOCK}" in SCENARIO_HELP
    assert f"with {NAMED_SIZES['large'].meters} metered" in SCENARIO_HELP
    assert f"metro:small ({NAMED_SIZES['small'].meters})" in SCENARIO_HELP
    for name in ("none", "fixed:RATE", "alinea", "pi-alinea", "fl-alinea", "sindyc-mpc[:MODEL]",
                 "dmd-mpc[:MODEL]", "hero", "metaline", "policy:PATH", "+q"):  # fmt: skip
        assert name in CONTROLLERS_HELP
    for command in ("compare", "launch", "check", "agent", "coordinator", "bridge"):
        assert "single:merge" in " ".join(_commands()[command].format_help().split())
    compare = " ".join(_commands()["compare"].format_help().split())
    assert "policy:PATH" in compare and "(default: none,alinea)" in compare


def test_readme_agrees_with_the_cli() -> None:
    readme = (ROOT / "README.md").read_text()
    assert f"`corridor:N`: one freeway with N metered on-ramps (1 ≤ N ≤ {MAX_RAMPS})" in readme
    assert f"`metro:GxK` (1 ≤ G ≤ {MAX_CORRIDORS}, 1 ≤ K ≤ {MAX_RAMPS_PER_BLOCK})" in readme
    # pytest's addopts deselect the slow tests, and a later -m replaces it: -m slow runs only those.
    options = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert options["addopts"] == "-m 'not slow'"
    text = " ".join(readme.split())
    assert "`pytest -m slow` runs only those, `pytest -m ''` everything" in text
    assert "adds the long runs" not in text
