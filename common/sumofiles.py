"""What kind of SUMO file a file is, told from its XML root element, not from its name.

Published SUMO models name their files freely (``X.sumo.cfg``, ``X.net.xml.gz``, ``X.xml``), so
a file's kind is read from its root element: ``<net>`` a network, ``<configuration>`` or
``<sumoConfiguration>`` a configuration, ``<routes>`` a routes file and ``<additional>`` an
additional file. Only the start of the root element is read, so a large network costs nothing;
a gzipped file (told from its first bytes) is read through :mod:`gzip`, as SUMO and sumolib do.
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from rampnet.common.errors import ScenarioError

__all__ = ["KINDS", "SumoFileKind", "require_sumo_file", "sumo_file_kind"]

#: The kind of file each root element makes.
KINDS: dict[str, str] = {
    "net": "network",
    "configuration": "configuration",
    "sumoConfiguration": "configuration",
    "routes": "routes",
    "additional": "additional",
}
#: How a message names each kind, with its article.
_NOUNS = {
    "network": "a network",
    "configuration": "a configuration",
    "routes": "a routes file",
    "additional": "an additional file",
}
_GZIP_MAGIC = b"\x1f\x8b"


@dataclass(frozen=True)
class SumoFileKind:
    """A file and the kind its root element makes it.

    Attributes
    ----------
    path : Path
    root : str
        The root element's tag (without a namespace).
    kind : str or None
        ``network``, ``configuration``, ``routes`` or ``additional``; None for another root.
    """

    path: Path
    root: str
    kind: str | None

    def describe(self) -> str:
        """What the file is, for messages: ``'/x/a.rou.xml' is a SUMO routes file (<routes>)``."""
        if self.kind is None:
            return f"{str(self.path)!r} is an XML file with root element <{self.root}>"
        noun = _NOUNS[self.kind].split(" ", 1)[1]
        return f"{str(self.path)!r} is a SUMO {noun} (<{self.root}>)"


def _open(path: Path) -> BinaryIO | gzip.GzipFile:
    with path.open("rb") as fh:
        magic = fh.read(2)
    return gzip.GzipFile(path, "rb") if magic == _GZIP_MAGIC else path.open("rb")


def _roots(kinds: Collection[str | None]) -> str:
    return " or ".join(f"<{tag}>" for tag, kind in KINDS.items() if kind in kinds)


def sumo_file_kind(path: str | Path) -> SumoFileKind:
    """The kind of SUMO file ``path`` is, from its root element.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    SumoFileKind

    Raises
    ------
    ScenarioError
        If the file does not exist or does not start as XML (the message names it).
    """
    file = Path(path)
    if not file.is_file():
        raise ScenarioError(f"SUMO file {str(file)!r} does not exist")
    try:
        with _open(file) as fh:
            _, root = next(ET.iterparse(fh, events=("start",)))
    except (ET.ParseError, StopIteration, OSError, EOFError) as exc:
        raise ScenarioError(f"{str(file)!r} is not a SUMO file: it is not XML ({exc})") from exc
    tag = root.tag.rpartition("}")[2]
    return SumoFileKind(file, tag, KINDS.get(tag))


def require_sumo_file(
    path: str | Path, kinds: Collection[str | None], *, where: str = ""
) -> SumoFileKind:
    """The kind of ``path``, which must be one of ``kinds``.

    Parameters
    ----------
    path : str or Path
    kinds : collection of str or None
        The kinds accepted (see :data:`KINDS`); None in it accepts other root elements too.
    where : str
        What names the file, put before the message (``"[sumo] net: "``).

    Raises
    ------
    ScenarioError
        If the file is missing, not XML, or of another kind: ``'X.rou.xml' is a SUMO routes
        file (<routes>), not a network or a configuration``.
    """
    found = sumo_file_kind(path)
    if found.kind in kinds:
        return found
    wanted = " or ".join(_NOUNS[k] for k in dict.fromkeys(KINDS.values()) if k in kinds)
    if found.kind is None:
        wanted += f" (whose root element is {_roots(kinds)})"
    raise ScenarioError(f"{where}{found.describe()}, not {wanted}")
