"""SUMO's own option table, and a scenario's SUMO options checked and resolved against it.

A scenario's options come from the user's SUMO configuration (``[sumo] config``), from
``[sumo] extra_args`` and from the world's own ``sumo_args``, later ones winning. SUMO itself
says which option exists, what type it has and which section it belongs to
(``sumo --save-template stdout --save-commented``, read once per process). With that:

* input file names in the configuration are made absolute against its folder, as SUMO does;
* every option that names an output file (``summary-output``, ``statistic-output``, ``log`` …,
  see :attr:`SumoOption.writes_file`) is redirected into the run's output folder, or dropped
  when the run keeps no SUMO output, so that nothing lands in the user's folder;
* options rampnet sets per run (:data:`SET_BY_RAMPNET`) are refused in ``extra_args`` (the
  configuration's are dropped when it is read, see :mod:`rampnet.common.sumocfg`); options that
  would stop SUMO from running (``save-configuration`` …) or make it wait for a TraCI client, and
  the output name prefix and suffix, are refused or dropped (:data:`DROPPED`).

Route files whose trips start or end at junctions (``fromJunction``, ``toJunction``) get
``junction-taz`` switched on unless the options set it.
"""

from __future__ import annotations

import functools
import mmap
import os
import re
import subprocess
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from rampnet.common.errors import ScenarioError
from rampnet.common.scenario import SumoFiles

__all__ = [
    "DROPPED",
    "SET_BY_RAMPNET",
    "OptionSetting",
    "SumoOption",
    "command_line",
    "parse_args",
    "scenario_settings",
    "sumo_option_table",
]

#: Options the world sets for every run (files, step, time window, seed).
SET_BY_RAMPNET = frozenset(
    {"net-file", "route-files", "additional-files", "step-length", "begin", "end", "seed",
     "random", "configuration-file"}
)  # fmt: skip
#: Options left out of the command line: the output name prefix and suffix (outputs go to the
#: run's folder under their own names) and the TraCI server port (libsumo is the client).
DROPPED = frozenset({"output-prefix", "output-suffix", "remote-port", "num-clients"})
#: Options that make SUMO write a file and exit instead of running.
_EXITS = frozenset({"save-configuration", "save-template", "save-schema"})
_TRUE = {"true", "on", "yes", "1", "x", "t"}
_BOOLS = _TRUE | {"false", "off", "no", "0", "-", "f"}
_JUNCTION_ATTRS = re.compile(rb"\b(?:fromJunction|toJunction|viaJunctions)\s*=")
_SUMO_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class SumoOption:
    """One option of SUMO's table.

    Attributes
    ----------
    name : str
        Long name (``summary-output``).
    section : str
        Its section in SUMO's template (``output``, ``processing`` …).
    type : str
        SUMO's type: ``BOOL``, ``INT``, ``FLOAT``, ``TIME``, ``STR``, ``STR[]``, ``FILE`` …
    synonyms : tuple of str
    """

    name: str
    section: str
    type: str
    synonyms: tuple[str, ...] = ()

    @property
    def writes_file(self) -> bool:
        """True for an option whose value names a file SUMO writes."""
        if self.type == "STR":  # device outputs named by plain strings (device.ssm.file …)
            return self.name.startswith("device.") and self.name.endswith(".file")
        if self.type != "FILE" or self.name in _EXITS or self.name.endswith("input-file"):
            return False
        return self.section in ("output", "report") or self.name.endswith(("-output", ".output"))

    @property
    def reads_file(self) -> bool:
        """True for an option whose value names input files (a comma-separated list)."""
        return self.type == "FILE" and not self.writes_file and self.name not in _EXITS


@dataclass(frozen=True)
class OptionSetting:
    """A SUMO option with its value and where it was set.

    Attributes
    ----------
    option : SumoOption
    value : str
        As SUMO takes it on the command line (input file names absolute).
    source : str
        Where it was set, for messages (``SUMO configuration '/x/my.sumocfg'``).
    """

    option: SumoOption
    value: str
    source: str


def _sumo_binary() -> str:
    import sumo  # noqa: PLC0415 - importing it sets SUMO_HOME, so only when SUMO is needed

    return os.path.join(sumo.SUMO_HOME, "bin", "sumo")


@functools.cache
def sumo_option_table() -> dict[str, SumoOption]:
    """SUMO's options by long name and by every synonym, from the installed ``sumo``.

    Raises
    ------
    ScenarioError
        If ``sumo`` cannot be run or its template cannot be read.
    """
    binary = _sumo_binary()
    try:
        proc = subprocess.run(
            [binary, "--save-template", "stdout", "--save-commented"],
            capture_output=True, text=True, timeout=_SUMO_TIMEOUT_S, check=True,
        )  # fmt: skip
        # Help texts in the comments may hold "--", which XML forbids there: drop them.
        text = re.sub(r"<!--.*?-->", "", proc.stdout, flags=re.DOTALL)
        root = ET.fromstring(text.encode())
    except (OSError, subprocess.SubprocessError, ET.ParseError) as exc:
        raise ScenarioError(f"cannot read SUMO's option table from {binary!r}: {exc}") from exc
    table: dict[str, SumoOption] = {}
    for section in root:
        for el in section:
            option = SumoOption(
                el.tag, section.tag, el.get("type", "STR"), tuple(el.get("synonymes", "").split())
            )
            for name in (option.name, *option.synonyms):
                table.setdefault(name, option)
    return table


def _lookup(name: str, source: str) -> SumoOption:
    option = sumo_option_table().get(name)
    if option is None:
        raise ScenarioError(f"{source}: {name!r} is not an option of SUMO")
    if option.name in _EXITS:
        raise ScenarioError(
            f"{source}: {option.name} makes SUMO write a file and exit instead of running; "
            f"remove it"
        )
    return option


def _check_value(option: SumoOption, value: str, source: str) -> str:
    if option.type == "BOOL" and value.lower() not in _BOOLS:
        raise ScenarioError(f"{source}: {option.name} must be true or false, got {value!r}")
    if option.type in ("INT", "FLOAT", "TIME"):
        # TIME also takes [[days:]hours:]minutes:seconds
        parts = value.split(":") if option.type == "TIME" else [value]
        try:
            [float(p) for p in parts]
        except ValueError:
            raise ScenarioError(
                f"{source}: {option.name} must be a number, got {value!r}"
            ) from None
    return value


def _config_settings(sumo: SumoFiles) -> list[OptionSetting]:
    if sumo.config is None:
        return []
    source = f"SUMO configuration {str(sumo.config)!r}"
    settings = []
    for name, value in sumo.config_options:
        option = _lookup(name, source)
        if option.reads_file:
            parts = [v.strip() for v in value.split(",") if v.strip()]
            value = ",".join(str((sumo.config.parent / v).resolve()) for v in parts)
        settings.append(OptionSetting(option, _check_value(option, value, source), source))
    return settings


def parse_args(tokens: Sequence[str], source: str) -> list[OptionSetting]:
    """SUMO command-line options (``--time-to-teleport 300``, ``--junction-taz``) as settings.

    Parameters
    ----------
    tokens : sequence of str
        Options as on SUMO's command line: ``--name value``, ``--name=value``, or a boolean
        option alone (true) or followed by true/false.
    source : str
        Where they come from, for messages.

    Raises
    ------
    ScenarioError
        On something that is not an option of SUMO, a missing value, or an option rampnet sets
        per run (:data:`SET_BY_RAMPNET`).
    """
    settings = []
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if not token.startswith("-") or token in ("-", "--"):
            raise ScenarioError(f"{source}: expected a SUMO option, got {token!r}")
        name, eq, value = token.lstrip("-").partition("=")
        option = _lookup(name, source)
        if option.name in SET_BY_RAMPNET:
            raise ScenarioError(
                f"{source}: {option.name} is set by rampnet for every run (from the scenario "
                f"and the run's seed); remove it"
            )
        i += 1
        if not eq:
            if option.type == "BOOL":
                if i < len(tokens) and tokens[i].lower() in _BOOLS:
                    value, i = tokens[i], i + 1
                else:
                    value = "true"
            elif i < len(tokens):
                value, i = tokens[i], i + 1
            else:
                raise ScenarioError(f"{source}: {option.name} needs a value")
        settings.append(OptionSetting(option, _check_value(option, value, source), source))
    return settings


def _uses_junctions(path: Path) -> bool:
    with path.open("rb") as fh:
        if os.fstat(fh.fileno()).st_size == 0:
            return False
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            return _JUNCTION_ATTRS.search(data) is not None


def scenario_settings(sumo: SumoFiles) -> tuple[OptionSetting, ...]:
    """A scenario's SUMO options: its configuration's, then its ``extra_args``.

    Also switches on ``junction-taz`` for route files that start or end trips at junctions,
    unless the options set it.

    Raises
    ------
    ScenarioError
        On an unknown option, a bad value, an option rampnet sets in ``extra_args``, or
        ``junction-taz`` set false while a route file needs it.
    """
    settings = _config_settings(sumo)
    if sumo.extra_args:
        settings += parse_args(sumo.extra_args, "[sumo] extra_args")
    taz = [s for s in settings if s.option.name == "junction-taz"]
    needs = next((p for p in sumo.routes if _uses_junctions(p)), None)
    if needs is not None and not taz:
        option = SumoOption("junction-taz", "input", "BOOL")
        settings.append(OptionSetting(option, "true", f"routes file {str(needs)!r}"))
    elif needs is not None and taz[-1].value.lower() not in _TRUE:
        raise ScenarioError(
            f"{taz[-1].source}: junction-taz is {taz[-1].value!r}, but routes file "
            f"{str(needs)!r} starts or ends trips at junctions (fromJunction / toJunction), "
            f"which needs junction-taz true"
        )
    return tuple(settings)


def _redirect(value: str, output_dir: Path, taken: set[Path], option: SumoOption) -> str:
    paths = []
    for part in value.split(","):
        name = Path(part.strip()).name or f"{option.name}.xml"
        path = output_dir / name
        if path in taken:
            path = output_dir / f"{option.name}-{name}"
        taken.add(path)
        paths.append(str(path))
    return ",".join(paths)


def command_line(
    settings: Iterable[OptionSetting],
    output_dir: Path | None,
    defaults: Sequence[tuple[str, str]] = (),
) -> list[str]:
    """SUMO command-line arguments for the settings, each option once (the last one wins).

    Parameters
    ----------
    settings : iterable of OptionSetting
        In order of precedence, lowest first.
    output_dir : Path or None
        Folder every output file goes to (under its own file name; an option's name is put
        in front when two outputs share a name); None drops the output options.
    defaults : sequence of (str, str)
        Options (long names) with values that any setting may override.

    Returns
    -------
    list of str
        ``--name=value`` arguments.
    """
    merged: dict[str, tuple[SumoOption | None, str]] = {n: (None, v) for n, v in defaults}
    for s in settings:
        merged[s.option.name] = (s.option, s.value)
    taken: set[Path] = set()
    args = []
    for name, (option, value) in merged.items():
        if name in DROPPED:
            continue
        if option is not None and option.writes_file:
            if output_dir is None or not value:
                continue
            value = _redirect(value, output_dir, taken, option)
        args.append(f"--{name}={value}")
    return args
