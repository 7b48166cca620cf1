"""Every seed, dither and controller flag of ``compare``, ``launch`` and ``learn`` is checked when
it is parsed, before anything runs: exit code 2 and an argparse message naming the flag;
controller names in any case, a misspelled one with a "did you mean" (no SUMO)."""

from __future__ import annotations

import re

import pytest

from rampnet.cli.main import build_parser

COMPARE = ["compare", "--scenario", "single", "--out", "unused"]
LAUNCH = ["launch", "--scenario", "single", "--out", "unused"]
LEARN = ["learn", "--scenario", "single"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([*COMPARE, "--seeds", "-1"], "argument --seeds: a seed must be an integer in"),
        ([*COMPARE, "--seeds", "1,,2"], "argument --seeds: seeds must be integers separated by "
                                        "single commas like 1,2,3, got '1,,2' (an empty seed)"),
        ([*COMPARE, "--seeds", "1,2,"], "argument --seeds: .* got '1,2,' (an empty seed)"),
        ([*COMPARE, "--seeds", "3,3"], r"argument --seeds: seeds must be distinct, got '3,3'"),
        ([*COMPARE, "--train-seeds", "-5"], "argument --train-seeds: a seed must be"),
        ([*COMPARE, "--dither", "-5"], "argument --dither: expected a rate >= 0 (veh/h), got '-5'"),
        ([*COMPARE, "--train-dither", "nan"], "argument --train-dither: expected a rate >= 0"),
        ([*COMPARE, "--controllers", "none,alinae"],
         "argument --controllers: unknown controller 'alinae'; did you mean 'alinea'?"),
        ([*COMPARE, "--controllers", "none,,alinea"],
         "argument --controllers: expected controllers separated by single commas"),
        ([*COMPARE, "--controllers", "sindyc_mpc"], "did you mean 'sindyc-mpc'?"),
        ([*LAUNCH, "--controller", "hreo"],
         "argument --controller: unknown controller 'hreo'; did you mean 'hero'?"),
        ([*LAUNCH, "--seed", "-1"], "argument --seed: a seed must be an integer in"),
        ([*LEARN, "--dither", "-5"], "argument --dither: expected a rate >= 0 (veh/h)"),
        ([*LEARN, "--round0-dither", "-1"], "argument --round0-dither: expected a rate >= 0"),
        ([*LEARN, "--round0-seeds", "1,,2"], "argument --round0-seeds: .* (an empty seed)"),
        ([*LEARN, "--round0-holdout", "-7"], "argument --round0-holdout: a seed must be"),
        ([*LEARN, "--seed-base", "-10"], "argument --seed-base: a seed must be"),
    ],
)  # fmt: skip
def test_a_bad_flag_exits_2_naming_it(argv: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert f"rampnet {argv[0]}: error: " in err, err
    assert re.search(re.escape(message).replace(r"\.\*", ".*"), err), err


def test_controller_names_are_taken_in_any_case_paths_as_written() -> None:
    args = build_parser().parse_args([*COMPARE, "--controllers",
                                      "NONE,ALINEA+Q,Fixed:600,Sindyc-MPC:Models/My.JSON,"
                                      "policy:Runs/A.zip"])  # fmt: skip
    assert args.controllers == "none,alinea+q,fixed:600,sindyc-mpc:Models/My.JSON,policy:Runs/A.zip"
    assert build_parser().parse_args([*LAUNCH, "--controller", "HERO"]).controller == "hero"
    assert build_parser().parse_args(COMPARE).controllers == "none,alinea"
    assert build_parser().parse_args([*COMPARE, "--seeds", " 1, 2"]).seeds == [1, 2]
