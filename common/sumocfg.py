"""A user's SUMO configuration file (``.sumocfg``), read the way SUMO reads it.

SUMO takes every element with a ``value`` attribute as an option named by its tag, at any depth
(the section elements ``<input>``, ``<time>`` … only group them), and resolves relative file
names against the configuration file's folder. :func:`read_sumo_config` splits the options into
what a scenario needs (network, routes, additional files, step length) and the rest, which the
world passes on to SUMO (see :mod:`rampnet.networks.sumo_options` for their types).

Options rampnet sets itself are dropped: ``begin`` (it must be 0), ``end`` (the scenario's
burn-in plus analysis window), ``seed`` and ``random`` (the seed of each run).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from rampnet.common.errors import ScenarioError
from rampnet.common.sumofiles import KINDS, SumoFileKind

__all__ = ["SumoConfig", "read_sumo_config"]

# SUMO's long names and synonyms of the options a scenario takes from the configuration.
_NET = {"net-file", "n", "net"}
_ROUTES = {"route-files", "r", "routes"}
_ADDITIONAL = {"additional-files", "a", "additional"}
_STEP = {"step-length"}
_BEGIN = {"begin", "b"}
#: Options the world sets per run, dropped from the configuration.
_SET_PER_RUN = {"end", "e", "seed", "srand", "random", "abs-rand", "configuration-file", "c",
                "configuration"}  # fmt: skip


@dataclass(frozen=True)
class SumoConfig:
    """What a ``.sumocfg`` holds.

    Attributes
    ----------
    path : Path
        The configuration file (absolute).
    net : Path or None
        Network file (absolute), if the configuration names one.
    routes, additional : tuple of Path
        Route and additional files (absolute), in the configuration's order.
    step_length_s : float or None
        ``step-length`` (s), if set.
    options : tuple of (str, str)
        Every other option as written (name, value), in file order; relative file names in
        them are relative to ``path.parent``.
    """

    path: Path
    net: Path | None
    routes: tuple[Path, ...]
    additional: tuple[Path, ...]
    step_length_s: float | None
    options: tuple[tuple[str, str], ...]


def _files(cfg: Path, option: str, value: str) -> tuple[Path, ...]:
    paths = []
    for part in value.split(","):
        name = part.strip()
        if not name:
            continue
        path = (cfg.parent / name).resolve()
        if not path.is_file():
            raise ScenarioError(
                f"SUMO configuration {str(cfg)!r}: {option} names {name!r}, and "
                f"{str(path)!r} does not exist"
            )
        paths.append(path)
    return tuple(paths)


def _seconds(cfg: Path, option: str, value: str) -> float:
    """A SUMO time value (s): seconds, ``hours:minutes:seconds`` or ``days:hours:minutes:seconds``.

    Read by sumolib's ``parseTime``. Kept here, where parseTime is more lenient than SUMO: SUMO
    refuses five or more ``:`` parts (parseTime takes the last four) and the words that
    parseTime maps to None (``triggered``, ``begin`` …), and reads the sign of ``-h:m:s`` on
    the hours only (parseTime on the whole value), so a negative ``h:m:s`` is refused (neither
    ``begin`` nor ``step-length`` may be negative).
    """
    from sumolib.miscutils import parseTime

    text = value.strip()
    seconds = None
    if text.count(":") <= 3 and not (":" in text and text.startswith("-")):
        try:
            seconds = parseTime(text)
        except ValueError:
            seconds = None
    if seconds is None:
        raise ScenarioError(
            f"SUMO configuration {str(cfg)!r}: {option} must be a number of seconds or "
            f"[days:]hours:minutes:seconds, got {value!r}"
        )
    return float(seconds)


def read_sumo_config(path: str | Path) -> SumoConfig:
    """Read a SUMO configuration file.

    Parameters
    ----------
    path : str or Path
        The ``.sumocfg`` file.

    Returns
    -------
    SumoConfig

    Raises
    ------
    ScenarioError
        If the file is missing or not XML, is no configuration (its root element is not
        ``<configuration>`` or ``<sumoConfiguration>``, whatever its name), names a file that
        does not exist, has a ``begin`` other than 0 or a step length that is not a positive
        number, or sets an option twice.
    """
    cfg = Path(path).resolve()
    if not cfg.is_file():
        raise ScenarioError(f"SUMO configuration {str(cfg)!r} does not exist")
    try:
        root = ET.parse(cfg).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"SUMO configuration {str(cfg)!r} is not valid XML: {exc}") from exc
    tag = root.tag.rpartition("}")[2]
    if KINDS.get(tag) != "configuration":
        found = SumoFileKind(cfg, tag, KINDS.get(tag))
        raise ScenarioError(f"{found.describe()}, not a configuration (<configuration>)")
    net: Path | None = None
    routes: tuple[Path, ...] = ()
    additional: tuple[Path, ...] = ()
    step: float | None = None
    options: list[tuple[str, str]] = []
    seen: set[str] = set()
    # Not sumolib.options.readOptions: it takes only ``value`` attributes, and SUMO's options
    # loader also takes the short ``v`` (``<n v="net.xml"/>``); that one loop is all it would do.
    for el in root.iter():
        value = el.get("value", el.get("v"))
        if value is None or el is root:
            continue
        name = el.tag
        if name in seen:
            raise ScenarioError(f"SUMO configuration {str(cfg)!r} sets option {name!r} twice")
        seen.add(name)
        if name in _NET:
            files = _files(cfg, name, value)
            if len(files) != 1:
                raise ScenarioError(
                    f"SUMO configuration {str(cfg)!r}: {name} must name one network file, "
                    f"got {value!r}"
                )
            net = files[0]
        elif name in _ROUTES:
            routes = _files(cfg, name, value)
        elif name in _ADDITIONAL:
            additional = _files(cfg, name, value)
        elif name in _STEP:
            step = _seconds(cfg, name, value)
            if not step > 0:
                raise ScenarioError(
                    f"SUMO configuration {str(cfg)!r}: step-length must be > 0, got {value!r}"
                )
        elif name in _BEGIN:
            if _seconds(cfg, name, value) != 0:
                raise ScenarioError(
                    f"SUMO configuration {str(cfg)!r}: begin = {value}; rampnet runs every "
                    f"scenario from t = 0 (shift the demand, or set begin to 0)"
                )
        elif name not in _SET_PER_RUN:
            options.append((name, value))
    return SumoConfig(cfg, net, routes, additional, step, tuple(options))
