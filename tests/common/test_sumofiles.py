"""A SUMO file's kind comes from its root element, whatever its name, gzipped or not."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest

from rampnet.common.errors import ScenarioError
from rampnet.common.sumofiles import require_sumo_file, sumo_file_kind


@pytest.mark.parametrize(
    ("root", "kind"),
    [("net", "network"), ("configuration", "configuration"),
     ("sumoConfiguration", "configuration"), ("routes", "routes"),
     ("additional", "additional"), ("data", None)],
)  # fmt: skip
def test_the_root_element_names_the_kind(tmp_path: Path, root: str, kind: str | None) -> None:
    path = tmp_path / "model.sumo.cfg"
    path.write_text(f'<?xml version="1.0"?>\n<!-- a comment -->\n<{root} version="1.20">'
                    f"<x/></{root}>")  # fmt: skip
    found = sumo_file_kind(path)
    assert (found.root, found.kind) == (root, kind)


def test_a_gzipped_network_is_a_network(tmp_path: Path) -> None:
    path = tmp_path / "n.xml"
    path.write_bytes(gzip.compress(b"<net><edge id='e'/></net>"))
    assert require_sumo_file(path, ("network",)).kind == "network"


def test_the_wrong_kind_is_named(tmp_path: Path) -> None:
    path = tmp_path / "d.xml"
    path.write_text("<data/>")
    with pytest.raises(ScenarioError, match=r"d.xml' is an XML file with root element <data>, "
                       r"not a network \(whose root element is <net>\)"):  # fmt: skip
        require_sumo_file(path, ("network",))
    path.write_text("not xml")
    with pytest.raises(ScenarioError, match=r"d.xml' is not a SUMO file: it is not XML"):
        sumo_file_kind(path)
    with pytest.raises(ScenarioError, match=r"gone.xml' does not exist"):
        sumo_file_kind(tmp_path / "gone.xml")
