"""Argument types of the command lines: seeds and rates, checked when the flags are parsed.

Each is an argparse ``type``: it returns the value or raises ``argparse.ArgumentTypeError``,
which argparse turns into ``rampnet CMD: error: argument --FLAG: MESSAGE`` with exit code 2,
before anything runs. Shared by the commands of :mod:`rampnet.cli` and of
:mod:`rampnet.train`, which cannot import each other's modules.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["MAX_SEED", "nonnegative_veh_h", "seed", "seed_list"]

#: The largest SUMO seed (SUMO reads ``--seed`` as a C ``int``).
MAX_SEED = 2**31 - 1


def seed(text: str) -> int:
    """An argparse type: one SUMO seed, an integer in [0, :data:`MAX_SEED`]."""
    try:
        value = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed must be an integer >= 0, got {text!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(
            f"a seed must be an integer in [0, {MAX_SEED}], got {text!r}"
        )
    return value


def seed_list(text: str) -> list[int]:
    """An argparse type: distinct SUMO seeds separated by commas (``101,102``).

    Every part must be a seed (:func:`seed`): no empty part (``1,,2``, ``1,2,``), no negative
    one, none twice.

    Raises
    ------
    argparse.ArgumentTypeError
        For anything else, naming the text and the part.
    """
    parts = [part.strip() for part in text.split(",")]
    if "" in parts:
        raise argparse.ArgumentTypeError(
            f"seeds must be integers separated by single commas like 1,2,3, got {text!r} "
            f"(an empty seed)"
        )
    seeds = []
    for part in parts:
        try:
            seeds.append(seed(part))
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{exc} (in {text!r})") from None
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise argparse.ArgumentTypeError(f"seeds must be distinct, got {text!r} ({twice} twice)")
    return seeds


def nonnegative_veh_h(text: str) -> float:
    """An argparse type: a finite rate >= 0 (veh/h), such as a dither amplitude."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a rate in veh/h, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a rate >= 0 (veh/h), got {text!r}")
    return value
