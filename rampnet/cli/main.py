"""The ``rampnet`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from rampnet.cli.args import (
    CONTROLLERS_HELP,
    GUI_DELAY_HELP,
    GUI_HELP,
    SCENARIO_HELP,
    START_CHOICES,
    START_HELP,
    HelpWithDefaults,
    controller_list,
    gui_delay_ms,
    positive_seconds,
    scenario_from_args,
    warn_demand_window,
)
from rampnet.cli.dashboard import add_dashboard_command
from rampnet.cli.launch import add_distributed_commands
from rampnet.common.argtypes import nonnegative_veh_h, seed_list
from rampnet.common.errors import ConfigError, RampnetError
from rampnet.coordinator.identification.dataset import INPUT_KINDS
from rampnet.coordinator.presets import DEFAULT_PRESET
from rampnet.train.learn import LEARN_HELP, add_learn_arguments
from rampnet.train.marl import TRAIN_HELP, add_train_arguments
from rampnet.train.recipe import RECIPE_HELP, add_recipe_arguments

__all__ = ["main"]


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from rampnet import networks
    from rampnet.networks import load_scenario

    for bundled in networks.bundled():
        scenario = load_scenario(bundled.example_spec)
        c = scenario.control
        print(f"{bundled.example_spec}: {bundled.description}")
        print(f"  control interval {c.interval_s:g} s, burn-in {c.burn_in_s:g} s ({c.burn_in}), "
              f"analysis {c.duration_s:g} s, rates [{c.r_min_veh_h:g}, {c.r_max_veh_h:g}] veh/h, "
              f"target {c.target_occupancy_pct:g} %")  # fmt: skip
        print(f"  stations ({len(scenario.stations)}): {', '.join(scenario.station_ids)}")
        print(f"  meters ({len(scenario.meters)}):")
        for meter in scenario.meters:
            print(f"    {meter.id} (light {meter.tls}, reads {meter.station})")
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    from rampnet.networks import load_scenario
    from rampnet.networks.draft import draft_scenario, format_inspection
    from rampnet.networks.inspect import inspect_files

    target = Path(args.target)
    extra = tuple(Path(p) for p in args.additional)
    if target.suffix in ("", ".toml"):  # a bundled spec or a scenario file
        scenario = load_scenario(args.target)
        found, source = inspect_files(scenario.path, extra, scenario=scenario)
        name = scenario.name
    else:  # a SUMO configuration or network, told from its root element
        found, source = inspect_files(target, extra)
        name = target.name.split(".")[0]
    print(draft_scenario(found, source, name) if args.toml else format_inspection(found), end="")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from rampnet.networks import load_scenario
    from rampnet.networks.check import check_network
    from rampnet.networks.demand_window import demand_span

    scenario = load_scenario(args.scenario)
    index = check_network(scenario)
    span = demand_span(scenario.sumo.routes)
    c = scenario.control
    print(f"scenario {scenario.name!r} ({scenario.path}): OK")
    print(
        f"  network {scenario.sumo.net}"
        + (f" (from {scenario.sumo.config})" if scenario.sumo.config else "")
    )
    print(
        f"  {len(scenario.stations)} stations, "
        f"{sum(len(s.loops) for s in scenario.stations)} loops; {len(scenario.meters)} meters"
    )
    for meter, links in zip(scenario.meters, index.meters, strict=True):
        print(
            f"    {meter.id}: light {links.tls}, links {list(links.ramp_links)}, "
            f"reads {meter.station}"
        )
    for setting in index.sumo_options:
        print(f"  SUMO option --{setting.option.name}={setting.value} ({setting.source})")
    print(f"  window: burn-in {c.burn_in_s:g} s ({c.burn_in}), analysis {c.duration_s:g} s "
          f"in {c.steps} steps of {c.interval_s:g} s")  # fmt: skip
    if span.first_s is not None and span.last_s is not None:
        print(f"  demand: {span.entries} route file entries (vehicles, trips and flows; a flow "
              f"is one entry) departing {span.first_s:g}-{span.last_s:g} s")  # fmt: skip
    warn_demand_window(scenario)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from rampnet.cli.console import summary_lines, sumo_warnings_line
    from rampnet.compare.executors import ExecutorSpec
    from rampnet.compare.run import failure_lines, interrupted_line, run_comparison
    from rampnet.control.specs import parse_controllers
    from rampnet.sim.gui import gui_settings

    gui = gui_settings(args.gui, args.gui_delay)
    scenario = scenario_from_args(args)
    warn_demand_window(scenario)
    controllers = [c.with_preset(args.mpc_preset) for c in parse_controllers(args.controllers)]
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    if args.resume and args.force:
        raise ConfigError(
            "give --resume (continue the batch in --out) or --force (clear it), not both"
        )
    out = Path(args.out)
    try:
        output = run_comparison(
            scenario, controllers, args.seeds, out, jobs=args.jobs,
            executor=ExecutorSpec.parse(args.executor), dither_veh_h=args.dither,
            train_seeds=args.train_seeds, train_dither_veh_h=args.train_dither,
            train_input=args.train_input, progress=not args.no_progress, resume=args.resume,
            allow_rejected=args.allow_rejected, allow_seed_overlap=args.allow_seed_overlap,
            earlier="clear" if args.force else "refuse",
            notify=lambda line: print(f"identification: {line}"), gui=gui,
        )  # fmt: skip
    except KeyboardInterrupt:
        line = interrupted_line(out, controllers, args.seeds, args.train_seeds)
        print(f"\nrampnet: {line}", file=sys.stderr)
        return 130
    print("\n".join(summary_lines(output.summary)))
    print(sumo_warnings_line(output.sumo_warnings))
    print(f"\nresults written to {output.out} (wall time {output.wall_s:.1f} s)")
    for line in failure_lines(output.failures):
        print(f"rampnet: run failed: {line}", file=sys.stderr)
    return 1 if output.failures else 0


def _cv_or_number(text: str) -> str | float:
    if text in ("cv", "full"):
        return text
    try:
        return int(text) if text.isdigit() else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected cv or a number, got {text!r}") from None


def _cmd_identify(args: argparse.Namespace) -> int:
    from rampnet.coordinator.identification.identify import identify
    from rampnet.report.lineage import lineage_text, read_lineage

    if args.lineage is not None:
        lineage = read_lineage(args.lineage)
        print(lineage_text(lineage) if lineage else f"{args.lineage}: no lineage recorded (a "
              "model identified once, not learned in rounds by rampnet learn)")  # fmt: skip
        if not (args.data or args.out):
            return 0
    if not args.data or not args.out:
        raise ConfigError("identify needs --data and --out (or --lineage MODEL alone)")
    result = identify(
        [Path(p) for p in args.data],
        Path(args.out),
        library=args.library,
        threshold=args.threshold,
        rank=args.rank,
        kind=args.kind,
        holdout_seeds=args.holdout,
        scenario=args.scenario,
    )
    print(result.summary())
    produced = read_lineage(result.model_path)
    if produced:
        print(lineage_text(produced))
    if result.accepted:
        print(f"model written to {result.model_path} (validation: {result.report_path})")
        return 0
    out = Path(args.out)
    print(f"model rejected by its validation: written to {result.model_path} (validation: "
          f"{result.report_path}), not to {out}"
          + (f"; {out} is an earlier file, left as it was" if out.exists() else ""))  # fmt: skip
    return 1


def _cmd_train(args: argparse.Namespace) -> int:
    from rampnet.train.marl import train

    return train(args)


def _cmd_learn(args: argparse.Namespace) -> int:
    from rampnet.train.learn import learn_command

    return learn_command(args, scenario_from_args(args))


def _cmd_recipe(args: argparse.Namespace) -> int:
    from rampnet.train.recipe import recipe

    return recipe(args)


def _cmd_report(args: argparse.Namespace) -> int:
    from rampnet.report.page import write_report

    html, md = write_report([Path(d) for d in args.dirs], Path(args.out) if args.out else None)
    print(f"report written to {html} and {md}")
    return 0


_DESCRIPTION = """\
rampnet: coordinated freeway ramp metering on SUMO. Each metered on-ramp is an agent running a
local law (ALINEA and its family); a coordinator identifies the network's traffic dynamics from
data (SINDYc, DMDc) and runs a centralized MPC (or the field laws HERO and METALINE) over an
Eclipse Zenoh bus. `compare` runs controllers in-process over seeds; `launch` runs the
distributed system; `identify` fits a model; `report` writes an HTML report of a results folder.
"""
_EPILOG = "`rampnet COMMAND --help` shows a command's options and their defaults."


def build_parser() -> argparse.ArgumentParser:
    from rampnet import __version__

    parser = argparse.ArgumentParser(
        prog="rampnet",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"rampnet {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, formatter_class=HelpWithDefaults)

    p = command("scenarios", "list the bundled scenarios with their meters and stations")
    p.set_defaults(func=_cmd_scenarios)

    p = command(
        "inspect", "list a network's traffic lights, ramp candidates, queue edges and loop groups"
    )
    p.add_argument(
        "target",
        help="a SUMO configuration or network (told from its root element, <configuration> or "
        "<net>, whatever the file's name), a scenario .toml or a bundled scenario name",
    )
    p.add_argument(
        "--additional",
        nargs="+",
        default=[],
        metavar="FILE",
        help="more additional files to read induction loops from (default: none)",
    )
    p.add_argument(
        "--toml",
        action="store_true",
        help="print a draft scenario file to edit instead of the listing",
    )
    p.set_defaults(func=_cmd_inspect)

    p = command(
        "check",
        "check a scenario against its network (ids, lanes, links, loops, SUMO options) "
        "without simulating; warn when its demand ends before the analysis window does or "
        "starts after the burn-in",
    )
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.set_defaults(func=_cmd_check)

    p = command("compare", "run controllers over seeds in-process and write result files")
    p.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    p.add_argument(
        "--controllers", type=controller_list, default="none,alinea", help=CONTROLLERS_HELP
    )
    p.add_argument("--seeds", type=seed_list, default=[1], help="SUMO seeds, e.g. 1,2,3")
    p.add_argument("--out", required=True, help="results folder")
    p.add_argument(
        "--duration", type=positive_seconds, help="analysis window (s; default: the scenario's)"
    )
    p.add_argument(
        "--burn-in",
        type=positive_seconds,
        help="burn-in before the analysis window (s; default: the scenario's)",
    )
    p.add_argument("--start", choices=START_CHOICES, help=START_HELP)
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="runs in parallel: worker processes with --executor local (default 1); with ray the "
        "CPUs of the local Ray started for the comparison (default: the machine's), or on a "
        "cluster at most this many tasks at once (default: as many as its CPUs allow)",
    )
    p.add_argument(
        "--executor",
        default="local",
        metavar="local|ray|ray://HOST:PORT",
        help="where runs execute: local (a process pool), ray (Ray tasks, one fresh worker "
        "process per run, on the cluster RAY_ADDRESS names, else on a local Ray started and "
        "stopped for the comparison) or ray://HOST:PORT (a Ray cluster through Ray Client); "
        "ray needs the scale extra (pip install 'rampnet[scale]')",
    )
    p.add_argument(
        "--dither",
        type=nonnegative_veh_h,
        default=0.0,
        help="excitation: uniform random offset in [-D, D] veh/h added to every rate",
    )
    p.add_argument(
        "--train-seeds",
        type=seed_list,
        default=[101, 102, 103, 104, 105],
        help="seeds of the ALINEA runs an MPC's model is identified from when no "
        "model file is given",
    )
    p.add_argument(
        "--train-dither",
        type=nonnegative_veh_h,
        default=100.0,
        help="dither of those training runs (veh/h)",
    )
    p.add_argument(
        "--train-input",
        choices=list(INPUT_KINDS),
        default="rate",
        help="what those models are identified on: rate (the commanded metering rates) or "
        "served (the flows the meters served, discharged vehicles * 3600 / T; what the rampnet "
        "preset's ramp-queue model feeds the model, while the study preset feeds it the rates)",
    )
    p.add_argument(
        "--mpc-preset",
        choices=["rampnet", "study"],
        default=None,
        help="MPC formulation of sindyc-mpc / dmd-mpc without a preset in their spec "
        "('sindyc-mpc@study'): the ramp-aware 'rampnet' or the study's (default: "
        f"{DEFAULT_PRESET})",
    )
    p.add_argument(
        "--allow-rejected",
        action="store_true",
        help="run an MPC on a model its validation rejected (recorded in runs.json); without "
        "it such a model is refused before any run",
    )
    p.add_argument(
        "--allow-seed-overlap",
        action="store_true",
        help="run an MPC on evaluation seeds its model file was fitted or validated on (the "
        "fit, held-out and lineage seeds of its provenance; recorded in runs.json); without it "
        "such seeds are refused before any run",
    )
    p.add_argument(
        "--gui",
        action="store_true",
        help=f"{GUI_HELP}; exactly one run (one controller, one seed, no training runs), in "
        "this process",
    )
    p.add_argument("--gui-delay", type=gui_delay_ms, default=0.0, metavar="MS", help=GUI_DELAY_HELP)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs already in OUT/runs/ (same scenario and options) and run only the "
        "missing ones; with none missing, rewrite the tables from them",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="clear what an earlier batch left in OUT (runs/, sumo/, trajectories/, training/, "
        "runs.json) before running; without it (or --resume) such a folder is refused",
    )
    p.set_defaults(func=_cmd_compare)  # fmt: skip

    p = command("identify", "fit, validate and save a SINDYc or DMDc model")
    p.add_argument(
        "--data",
        nargs="+",
        help="rampnet compare results folders or trajectory .npz files (required unless "
        "--lineage is given alone)",
    )
    p.add_argument(
        "--out",
        help="model JSON to write if validation accepts the model; a rejected one goes beside "
        "it as NAME.rejected.json (required with --data)",
    )
    p.add_argument(
        "--lineage",
        metavar="MODEL",
        help="print the lineage a model file records (the rampnet learn rounds its data came "
        "from) and, without --data, stop there (default: print only the lineage of the model "
        "identified, if it has one)",
    )
    p.add_argument(
        "--kind",
        choices=["sindyc", "dmdc"],
        default="sindyc",
        help="sindyc: sparse polynomial dynamics (SINDYc, for sindyc-mpc); dmdc: a linear "
        "model x(k+1) = A x(k) + B u(k) (DMDc, for dmd-mpc)",
    )
    p.add_argument(
        "--library",
        choices=["full", "local"],
        default="full",
        help="SINDYc's candidate terms: full (degree-2 polynomials over every station and "
        "meter) or local (each station's terms over its network neighbours only); ignored "
        "for dmdc",
    )
    p.add_argument(
        "--threshold",
        type=_cv_or_number,
        default="cv",
        help="SINDYc's STLSQ threshold on normalised library columns, or cv: chosen by "
        "leave-one-seed-out cross-validation over the fitting seeds",
    )
    p.add_argument(
        "--rank",
        type=_cv_or_number,
        default="cv",
        help="DMDc's truncation rank, full, or cv (cross-validated)",
    )
    p.add_argument(
        "--holdout",
        type=seed_list,
        default=None,
        metavar="SEEDS",
        help="seeds held out for the validation, e.g. 102 or 109,110 (default: the two largest, "
        "which needs three seeds or more); the rest are fitted",
    )
    p.add_argument(
        "--scenario",
        help="scenario for the network topology and the fallback target (default: the data's)",
    )
    p.set_defaults(func=_cmd_identify)  # fmt: skip

    p = command("train", TRAIN_HELP)
    add_train_arguments(p)
    p.set_defaults(func=_cmd_train)

    p = command("learn", LEARN_HELP)
    p.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    p.add_argument(
        "--duration",
        type=positive_seconds,
        help="analysis window of every run (s; default: the scenario's)",
    )
    p.add_argument(
        "--burn-in",
        type=positive_seconds,
        help="burn-in before the analysis window (s; default: the scenario's)",
    )
    add_learn_arguments(p)
    p.set_defaults(func=_cmd_learn)

    p = command("recipe", RECIPE_HELP)
    add_recipe_arguments(p)
    p.set_defaults(func=_cmd_recipe)

    p = command(
        "report",
        "write report.html and report.md (figures in figures/) for a results folder of "
        "'rampnet compare' or 'rampnet launch', or one comparison of several",
    )
    p.add_argument(
        "dirs",
        nargs="+",
        metavar="DIR",
        help="results folders of rampnet compare or rampnet launch; several (same scenario and "
        "control settings, each (controller, seed) run in one of them) make one comparison of "
        "all their controllers",
    )
    p.add_argument(
        "--out", help="folder for the report files (default: DIR; required with several DIRs)"
    )
    p.set_defaults(func=_cmd_report)

    add_distributed_commands(sub)
    add_dashboard_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rampnet`` command."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except RampnetError as exc:
        print(f"rampnet: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # a command that says more on Ctrl-C catches it itself
        print(f"\nrampnet: {args.command} interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
