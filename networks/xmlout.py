"""Write a :class:`~rampnet.networks.model.Design` as SUMO XML files.

Plain-XML network sources (``.nod.xml``, ``.edg.xml``, ``.con.xml``), routes (``.rou.xml``)
and detectors (``.det.add.xml``). Output depends only on the design, so it is byte-stable.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .model import Design, Flow, Loop, PlainNet

_XSD = "http://sumo.dlr.de/xsd"
_XSI = "http://www.w3.org/2001/XMLSchema-instance"

#: Vehicle type of every flow: SUMO's default passenger car (Krauss car following, LC2013
#: lane changing) except that it accepts smaller gaps when it must change lanes
#: (``lcAssertive`` 2 instead of 1). With the default, a single-lane ramp carrying more than
#: about 1500 veh/h cannot merge its traffic in, so dark ramps meter themselves and the
#: mainline never congests; with 2, a ramp delivers about 2000 veh/h into a busy mainline.
VTYPE_ID = "car"
VTYPE_ATTRS: tuple[tuple[str, str], ...] = (("vClass", "passenger"), ("lcAssertive", "2"))


def _num(value: float) -> str:
    """Format a length, speed or coordinate with two decimals."""
    return f"{value:.2f}"


def _element(tag: str, attrs: Iterable[tuple[str, object]]) -> str:
    body = " ".join(f"{key}={quoteattr(str(val))}" for key, val in attrs if val is not None)
    return f"    <{tag} {body}/>"


def _document(root: str, schema: str, lines: Iterable[str]) -> str:
    head = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<{root} xmlns:xsi="{_XSI}" xsi:noNamespaceSchemaLocation="{_XSD}/{schema}">\n'
    )
    return head + "".join(line + "\n" for line in lines) + f"</{root}>\n"


def nodes_xml(net: PlainNet) -> str:
    """The ``<nodes>`` document."""
    lines = (
        _element(
            "node",
            [("id", n.id), ("x", _num(n.x)), ("y", _num(n.y)), ("type", n.type), ("tl", n.tl)],
        )
        for n in net.nodes
    )
    return _document("nodes", "nodes_file.xsd", lines)


def edges_xml(net: PlainNet) -> str:
    """The ``<edges>`` document (lengths explicit)."""
    lines = (
        _element(
            "edge",
            [
                ("id", e.id),
                ("from", e.from_node),
                ("to", e.to_node),
                ("priority", e.priority),
                ("numLanes", e.lanes),
                ("speed", _num(e.speed)),
                ("length", _num(e.length)),
                ("shape", " ".join(f"{_num(x)},{_num(y)}" for x, y in e.shape) or None),
            ],
        )
        for e in net.edges
    )
    return _document("edges", "edges_file.xsd", lines)


def connections_xml(net: PlainNet) -> str:
    """The ``<connections>`` document (every lane connection explicit)."""
    lines = (
        _element(
            "connection",
            [
                ("from", c.from_edge),
                ("to", c.to_edge),
                ("fromLane", c.from_lane),
                ("toLane", c.to_lane),
            ],
        )
        for c in net.connections
    )
    return _document("connections", "connections_file.xsd", lines)


def _flow(flow: Flow, end_s: int) -> str:
    rate = flow.veh_per_h / 3600.0
    return _element(
        "flow",
        [
            ("id", flow.id),
            ("type", VTYPE_ID),
            ("begin", f"{flow.begin_s:g}"),
            ("end", f"{end_s if flow.end_s is None else flow.end_s:g}"),
            ("period", f"exp({rate:.6f})"),
            ("from", flow.from_edge),
            ("to", flow.to_edge),
            ("departLane", "best"),
            ("departSpeed", flow.depart_speed),
        ],
    )


def routes_xml(design: Design) -> str:
    """The ``<routes>`` document: one vehicle type and Poisson flows (by default over the run)."""
    end_s = design.control.burn_in_s + design.control.duration_s
    vtype = VTYPE_ATTRS if design.vtype_attrs is None else design.vtype_attrs
    lines = [_element("vType", [("id", VTYPE_ID), *vtype])]
    # SUMO reads route files incrementally and needs them sorted by departure time.
    lines += [_flow(flow, end_s) for flow in sorted(design.flows, key=lambda f: f.begin_s)]
    return _document("routes", "routes_file.xsd", lines)


def _loop(loop: Loop, period_s: int) -> str:
    return _element(
        "inductionLoop",
        [
            ("id", loop.id),
            ("lane", loop.lane),
            ("pos", _num(loop.pos)),
            ("period", period_s),
            ("file", "NUL"),
        ],
    )


def detectors_xml(design: Design) -> str:
    """The ``<additional>`` document with every E1 loop (period = control interval)."""
    lines = (_loop(loop, design.control.interval_s) for loop in design.loops)
    return _document("additional", "additional_file.xsd", lines)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` as UTF-8 with ``\\n`` line ends."""
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
