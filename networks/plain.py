"""A small mutable collector of plain-XML nodes, edges and connections."""

from __future__ import annotations

from rampnet.common.errors import NetworkBuildError

from .model import Connection, Edge, Node, PlainNet


class NetBuilder:
    """Collects nodes, edges and lane connections, rejecting duplicate ids.

    Insertion order is kept, so the written sources (and hence the net) are deterministic.
    """

    def __init__(self) -> None:
        self._nodes: dict[str, Node] = {}
        self._edges: dict[str, Edge] = {}
        self._connections: list[Connection] = []

    def node(self, node: Node) -> str:
        """Add ``node``; return its id."""
        if node.id in self._nodes:
            raise NetworkBuildError(f"duplicate node id {node.id!r}")
        self._nodes[node.id] = node
        return node.id

    def edge(self, edge: Edge) -> str:
        """Add ``edge`` (both end nodes must exist already); return its id."""
        if edge.id in self._edges:
            raise NetworkBuildError(f"duplicate edge id {edge.id!r}")
        for end in (edge.from_node, edge.to_node):
            if end not in self._nodes:
                raise NetworkBuildError(f"edge {edge.id!r} names unknown node {end!r}")
        self._edges[edge.id] = edge
        return edge.id

    def connect(self, from_edge: str, from_lane: int, to_edge: str, to_lane: int) -> None:
        """Add the lane connection ``from_edge_from_lane -> to_edge_to_lane``."""
        self._connections.append(Connection(from_edge, to_edge, from_lane, to_lane))

    def connect_straight(self, from_edge: str, to_edge: str) -> None:
        """Connect two consecutive edges lane by lane, aligned on the left (median) side.

        Lanes added downstream appear on the right and are fed from the rightmost lane; lanes
        dropped downstream are the rightmost ones and get no connection, so vehicles on them
        must change lanes before the end (as on an acceleration lane).
        """
        n_in = self._edges[from_edge].lanes
        n_out = self._edges[to_edge].lanes
        if n_out >= n_in:
            shift = n_out - n_in
            for lane in range(n_in):
                self.connect(from_edge, lane, to_edge, lane + shift)
            for lane in range(shift):
                self.connect(from_edge, 0, to_edge, lane)
        else:
            shift = n_in - n_out
            for lane in range(shift, n_in):
                self.connect(from_edge, lane, to_edge, lane - shift)

    def lanes(self, edge_id: str) -> int:
        """Number of lanes of an edge already added."""
        return self._edges[edge_id].lanes

    def position(self, node_id: str) -> tuple[float, float]:
        """(x, y) (m) of a node already added."""
        node = self._nodes[node_id]
        return node.x, node.y

    def has_node(self, node_id: str) -> bool:
        """Whether a node with this id was added."""
        return node_id in self._nodes

    def freeze(self) -> PlainNet:
        """The collected network as an immutable :class:`PlainNet`."""
        return PlainNet(
            nodes=tuple(self._nodes.values()),
            edges=tuple(self._edges.values()),
            connections=tuple(self._connections),
        )
