"""A district coordinator on the bus: one district's MPC, its boundary messages over Zenoh.

Each step, the node takes the network's state (:class:`~rampnet.common.wire.protocol.
NetworkState` on ``<p>/state``), starts its district's step from its neighbours' predictions of
the step before (shifted), and runs the Jacobi iterations of
:mod:`rampnet.coordinator.districts.scheme`: solve, publish its
:class:`~rampnet.common.wire.protocol.BoundaryPrediction` on ``<p>/boundary/<district>``, wait for
the predictions of iteration p of every district its model reads (at most ``wait_s``; one that
does not come in time leaves that district's last one in place), next iteration. After the last
it publishes its meters' rates as a :class:`~rampnet.common.wire.protocol.Plan` on ``<p>/plan``
(``sender`` ``district:<id>``; its ``detail`` the step's timings as JSON). An
:class:`~rampnet.common.wire.protocol.EndOfRun` on ``<p>/control`` ends it.

On the bus the districts run a fixed number of iterations (``settings.iterations``): stopping
early on the tolerances would need every district to know every other's change, which the
in-process scheme has and a node does not. The in-process scheme with the tolerances at 0 takes
the same decisions on the same states (``benchmarks/district_bus.py`` checks it).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from rampnet.common.errors import ConfigError, ProtocolError
from rampnet.common.wire.bus import BusConfig, Inbox, InboxItem, Outbox
from rampnet.common.wire.protocol import (
    BoundaryPrediction,
    Codec,
    EndOfRun,
    Keys,
    NetworkState,
    Plan,
    Source,
)
from rampnet.coordinator.districts.scheme import (
    DistrictCoordinator,
    DistrictMPC,
    shifted_predictions,
)
from rampnet.coordinator.mpc.planning import RampReadings

__all__ = ["DistrictNode", "NodeStats", "node_process", "run_district_node"]

log = logging.getLogger(__name__)


@dataclass
class NodeStats:
    """What a node did, per step: solve and wait times (s), messages published and received."""

    steps: int = 0
    published: int = 0
    received: int = 0
    late: int = 0
    solve_s: list[float] = field(default_factory=list)
    wait_s: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        return {"steps": self.steps, "published": self.published, "received": self.received,
                "late": self.late, "solve_s": self.solve_s, "wait_s": self.wait_s}  # fmt: skip


class DistrictNode:
    """One district of a :class:`DistrictMPC` as a process of its own on the bus.

    Parameters
    ----------
    mpc : DistrictMPC
        The district MPC the node takes its district from (built alike in every node, so that
        each knows what its neighbours read).
    district_id : str
    wait_s : float
        Longest wait for a neighbour's prediction of an iteration (s, > 0).
    """

    def __init__(self, mpc: DistrictMPC, district_id: str, wait_s: float = 5.0) -> None:
        if not wait_s > 0:
            raise ConfigError(f"a district node's wait must be > 0 s, got {wait_s!r}")
        found = [c for c in mpc.coordinators if c.district.id == district_id]
        if not found:
            raise ConfigError(f"no district {district_id!r} in the split")
        self.mpc = mpc
        self.coordinator: DistrictCoordinator = found[0]
        self.id = district_id
        self.wait_s = float(wait_s)
        self.reads = set(self.coordinator.reads)
        self.stats = NodeStats()
        self._last: dict[str, BoundaryPrediction] = {}
        self._early: dict[tuple[int, int, str], BoundaryPrediction] = {}

    def _collect(
        self, inbox: Inbox, codec: Codec, k: int, iteration: int
    ) -> tuple[dict[str, BoundaryPrediction], EndOfRun | None]:
        """The predictions of iteration ``iteration`` of step ``k`` from the districts it reads,
        as many as arrive within ``wait_s``; an end of run that comes meanwhile."""
        got: dict[str, BoundaryPrediction] = {}
        for did in list(self.reads):
            early = self._early.pop((k, iteration, did), None)
            if early is not None:
                got[did] = early
        deadline = time.monotonic() + self.wait_s
        while set(got) != self.reads:
            item = inbox.get(deadline - time.monotonic())
            if item is None:
                self.stats.late += len(self.reads - set(got))
                break
            message = self._decode(item, codec)
            if isinstance(message, EndOfRun):
                return got, message
            if not isinstance(message, BoundaryPrediction) or message.district not in self.reads:
                continue
            self.stats.received += 1
            if message.k == k and message.iteration == iteration:
                got[message.district] = message
            elif message.k >= k:
                self._early[(message.k, message.iteration, message.district)] = message
        return got, None

    @staticmethod
    def _decode(item: InboxItem, codec: Codec) -> object | None:
        try:
            return codec.decode(item.payload)
        except ProtocolError as exc:
            log.warning("district node: rejected a message on %s: %s", item.key, exc)
            return None

    def step(
        self, state: NetworkState, inbox: Inbox, codec: Codec, outbox: Outbox, keys: Keys
    ) -> EndOfRun | None:
        """Answer one network state: the iterations, then its plan (an end of run met while
        waiting is returned)."""
        c = self.coordinator
        occ = np.asarray(state.occupancy_pct, dtype=float)
        applied = np.asarray(state.rate_veh_h, dtype=float)
        ramps = RampReadings(
            np.add(state.queue_veh, state.backlog_veh), np.asarray(state.served_veh_h, dtype=float)
        )
        messages = shifted_predictions(self._last, self.mpc.split.station_ids, occ, state.k)
        known = {d: m for d, m in messages.items() if d in self.reads}
        solve = wait = 0.0
        result = None
        end = None
        c.start(occ, applied, ramps, known)
        iterations = self.mpc.settings.iterations
        for p in range(1, iterations + 1):
            t0 = time.perf_counter()
            result = c.iterate(known, self.mpc.settings.relaxation if p > 1 else 1.0)
            solve += time.perf_counter() - t0
            if result is not None and (c.export_s or c.export_m):
                outbox.put(keys.boundary(self.id), c.message(state.k, state.t_s, p, result))
                self.stats.published += 1
            if p == iterations or not self.reads:
                continue  # the last iteration's plan is final
            t1 = time.perf_counter()
            got, end = self._collect(inbox, codec, state.k, p)
            wait += time.perf_counter() - t1
            known.update(got)
            if end is not None:
                return end
        meters = c.district.meter_ids
        detail = json.dumps({"solve_s": solve, "wait_s": wait})
        ok = result is not None
        mpc: tuple[Source, ...] = ("mpc",)
        rates = () if result is None else tuple(float(r) for r in result.rates)
        plan = Plan(k=state.k, t_s=state.t_s, sender=f"district:{self.id}", incarnation=self.id,
                    seq=self.stats.steps, status="ok" if ok else "no_plan", meter_ids=meters,
                    rates_veh_h=rates, detail=detail,
                    sources=mpc * len(meters) if ok else ())  # fmt: skip
        outbox.put(keys.plan, plan)
        self.stats.steps += 1
        self.stats.solve_s.append(solve)
        self.stats.wait_s.append(wait)
        if self.reads:  # the neighbours' last predictions: the next step's first guesses
            got, end = self._collect(inbox, codec, state.k, iterations)
            known.update(got)
        self._last = dict(known)
        return end


def run_district_node(
    mpc: DistrictMPC, district_id: str, bus: BusConfig, *, key: bytes | None = None,
    wait_s: float = 5.0, idle_s: float = 120.0,
) -> NodeStats:  # fmt: skip
    """Run one district node until an end of run (or ``idle_s`` without a state).

    Parameters
    ----------
    mpc : DistrictMPC
    district_id : str
    bus : BusConfig
    key : bytes, optional
        Deployment key (sign and check messages).
    wait_s : float
        Longest wait for a neighbour's prediction of an iteration (s).
    idle_s : float
        Exit after this long without a network state (s).
    """
    node = DistrictNode(mpc, district_id, wait_s)
    keys, codec, inbox = bus.keys, Codec(key), Inbox()
    with bus.open() as session:
        subscribers = [
            session.declare_subscriber(keys.state, inbox.callback("state")),
            session.declare_subscriber(keys.all_boundaries, inbox.callback("boundary")),
            session.declare_subscriber(keys.control, inbox.callback("control")),
        ]
        token = session.liveliness().declare_token(
            keys.alive("coordinator", f"district-{district_id}")
        )
        outbox = Outbox(session, codec)
        try:
            while True:
                item = inbox.get(idle_s)
                if item is None:
                    break
                message = node._decode(item, codec)
                if isinstance(message, EndOfRun):
                    break
                if isinstance(message, BoundaryPrediction):
                    if message.district in node.reads:
                        node._early[(message.k, message.iteration, message.district)] = message
                    continue
                if isinstance(message, NetworkState):
                    if node.step(message, inbox, codec, outbox, keys) is not None:
                        break
        finally:
            token.undeclare()
            for sub in subscribers:
                sub.undeclare()
    return node.stats


def node_process(
    model: object,
    config: object,
    split: object,
    settings: object,
    district_id: str,
    bus: BusConfig,
    key: bytes | None = None,
    wait_s: float = 5.0,
) -> dict[str, object]:
    """Entry point of a district node's own process (picklable arguments): builds the district
    MPC from the network's model, configuration, split and settings, then runs the node;
    returns its :class:`NodeStats` as a dict."""
    from rampnet.coordinator.districts.scheme import DistrictSettings
    from rampnet.coordinator.districts.split import DistrictSplit
    from rampnet.coordinator.mpc import MPCConfig

    if not (isinstance(config, MPCConfig) and isinstance(split, DistrictSplit)
            and isinstance(settings, DistrictSettings)):  # fmt: skip
        raise ConfigError("a district node needs an MPCConfig, a DistrictSplit and settings")
    mpc = DistrictMPC(model, config, split, settings)  # type: ignore[arg-type]
    return run_district_node(mpc, district_id, bus, key=key, wait_s=wait_s).to_dict()
