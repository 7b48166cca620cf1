"""A :class:`~rampnet.networks.model.Design` made into a scenario folder by netconvert.

The directory gets ``<stem>.nod.xml``, ``<stem>.edg.xml``, ``<stem>.con.xml`` (the sources),
``<stem>.net.xml`` (netconvert's output with its date/options header comment removed, so the
same sources give a byte-identical net), ``<stem>.rou.xml``, ``<stem>.det.add.xml`` and
``scenario.toml``.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

from rampnet.common.errors import NetworkBuildError

from . import tomlout, xmlout
from .model import Design

#: netconvert options besides the file names. Every lane connection is explicit in the
#: sources; turnarounds are never wanted on a freeway.
NETCONVERT_OPTIONS: tuple[str, ...] = ("--no-turnarounds", "true")

#: Seconds netconvert may take before the build is abandoned.
NETCONVERT_TIMEOUT_S = 600.0

_HEADER = re.compile(r"<!-- generated on .*?-->\n\n?", re.DOTALL)


def netconvert_binary() -> tuple[str, dict[str, str]]:
    """Path of the netconvert binary from the eclipse-sumo wheel and the environment to run it in.

    Returns
    -------
    tuple
        The executable's path and a copy of ``os.environ`` with ``SUMO_HOME`` set (the
        current process's environment is left alone).
    """
    import sumo  # importing sumo edits os.environ: only do it when building

    env = dict(os.environ)
    env["SUMO_HOME"] = sumo.SUMO_HOME
    return os.path.join(sumo.SUMO_HOME, "bin", "netconvert"), env


def run_netconvert(args: list[str], cwd: Path) -> None:
    """Run netconvert with ``args`` in directory ``cwd``.

    Raises
    ------
    NetworkBuildError
        If netconvert cannot be started, times out or exits non-zero (message carries its
        stderr).
    """
    binary, env = netconvert_binary()
    try:
        proc = subprocess.run(
            [binary, *args],
            cwd=cwd,
            env=env,
            capture_output=True,
            text=True,
            timeout=NETCONVERT_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NetworkBuildError(f"netconvert could not run: {exc}") from exc
    if proc.returncode != 0:
        raise NetworkBuildError(
            f"netconvert failed (exit {proc.returncode}) in {cwd}:\n{proc.stderr.strip()}"
        )


def strip_header(net_file: Path) -> None:
    """Remove netconvert's ``<!-- generated on <date> ... -->`` comment from ``net_file``."""
    text = net_file.read_text(encoding="utf-8")
    xmlout.write_text(net_file, _HEADER.sub("", text, count=1))


def build_net(design: Design, out_dir: Path) -> Path:
    """Write the plain-XML sources of ``design`` into ``out_dir`` and run netconvert.

    Returns
    -------
    Path
        The written ``<stem>.net.xml``.
    """
    stem = design.stem
    sources = {
        f"{stem}.nod.xml": xmlout.nodes_xml(design.net),
        f"{stem}.edg.xml": xmlout.edges_xml(design.net),
        f"{stem}.con.xml": xmlout.connections_xml(design.net),
    }
    for name, text in sources.items():
        xmlout.write_text(out_dir / name, text)
    net_name = f"{stem}.net.xml"
    run_netconvert(
        [
            "--node-files",
            f"{stem}.nod.xml",
            "--edge-files",
            f"{stem}.edg.xml",
            "--connection-files",
            f"{stem}.con.xml",
            "--output-file",
            net_name,
            *NETCONVERT_OPTIONS,
        ],
        out_dir,
    )
    net_file = out_dir / net_name
    if not net_file.is_file():
        raise NetworkBuildError(f"netconvert wrote no {net_name} in {out_dir}")
    strip_header(net_file)
    return net_file


def materialize(design: Design, out_dir: Path) -> Path:
    """Write every file of ``design`` into the existing directory ``out_dir``.

    Returns
    -------
    Path
        The scenario file ``out_dir / "scenario.toml"``.
    """
    build_net(design, out_dir)
    xmlout.write_text(out_dir / f"{design.stem}.rou.xml", xmlout.routes_xml(design))
    xmlout.write_text(out_dir / f"{design.stem}.det.add.xml", xmlout.detectors_xml(design))
    scenario = out_dir / tomlout.SCENARIO_FILE
    xmlout.write_text(scenario, tomlout.scenario_toml(design))
    return scenario
