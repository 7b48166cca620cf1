"""The dashboard's bus reader: subscribes, decodes with :class:`Codec`, folds into a RunState.

Zenoh callbacks only enqueue (:class:`rampnet.common.wire.bus.Inbox`); one thread drains the
inbox, decodes every payload and folds it into the :class:`~rampnet.dashboard.state.RunState`
under a lock the web app reads under. A payload that does not decode, or decodes to a message of
another kind than its key carries, is counted by reason and shown, never raised. The thread also
asks the bridge for the run's :class:`Layout` (a query, which the session is allowed) until it
has one, and works out the freeways from the scenario file when this host has it.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

from rampnet.common.errors import ProtocolError, RampnetError
from rampnet.common.wire.bus import Inbox, InboxItem
from rampnet.common.wire.protocol import (
    Applied,
    Codec,
    CoordinatorStatus,
    EndOfRun,
    Keys,
    Layout,
    Message,
    NetworkState,
    Plan,
)
from rampnet.dashboard.readonly import ReadOnlySession
from rampnet.dashboard.state import RunState

__all__ = ["BusReader", "freeways_of"]

log = logging.getLogger("rampnet.dashboard")
#: How often to ask for the layout while the dashboard has none (s).
LAYOUT_RETRY_S = 2.0


def freeways_of(layout: Layout) -> list[list[int]] | None:
    """The layout's stations per freeway in driving order (indices into ``station_ids``).

    Read from the scenario file the layout names when this host has it, else from the bundled
    scenario of that name; None (one strip in the layout's order) when neither is there or its
    stations are not the layout's.

    Parameters
    ----------
    layout : Layout
    """
    from rampnet.networks import load_scenario
    from rampnet.plots.freeways import station_freeways

    ids = list(layout.station_ids)
    for spec in (layout.scenario_file, layout.scenario):
        try:
            if spec == layout.scenario_file and not Path(spec).is_file():
                continue
            groups = station_freeways(load_scenario(spec))
        except (RampnetError, OSError) as exc:
            log.info("dashboard: no freeways from %r: %s", spec, exc)
            continue
        if sorted(s for g in groups for s in g) == sorted(ids):
            return [[ids.index(s) for s in g] for g in groups]
    return None


_CHANNELS: dict[str, type[Message]] = {
    "state": NetworkState,
    "plan": Plan,
    "applied": Applied,
    "control": EndOfRun,
    "status": CoordinatorStatus,
}


class BusReader:
    """Reads the bus into ``state`` on a thread of its own.

    Parameters
    ----------
    session : ReadOnlySession
    keys : Keys
    codec : Codec
        With the deployment key where messages are signed (unsigned or forged ones are counted
        as bad, reason ``signature``).
    state : RunState
    lock : threading.Lock
        Held while folding; the web app reads ``state`` under it.
    """

    def __init__(
        self,
        session: ReadOnlySession,
        keys: Keys,
        codec: Codec,
        state: RunState,
        lock: threading.Lock,
    ) -> None:
        self.session, self.keys, self.codec, self.state, self.lock = (
            session,
            keys,
            codec,
            state,
            lock,
        )
        self.inbox = Inbox()
        self.changed = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="dashboard-bus", daemon=True)
        self._asked_at = -1e9
        self.ended_at: float | None = None

    def start(self) -> None:
        """Subscribe and start folding."""
        keys, inbox = self.keys, self.inbox
        for channel, key in [
            ("state", keys.state),
            ("plan", keys.plan),
            ("applied", keys.all_applied),
            ("control", keys.control),
            ("status", keys.coordinator_status),
        ]:
            self.session.subscribe(key, inbox.callback(channel))
        self.session.watch_liveliness(keys.all_alive(), inbox.liveliness_callback())
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            item = self.inbox.get(0.2)
            if self.state.layout is None and time.monotonic() - self._asked_at > LAYOUT_RETRY_S:
                self._ask_layout()
            if item is None:
                continue
            with self.lock:
                self._fold(item)
            self.changed.set()

    def _fold(self, item: InboxItem) -> None:
        state = self.state
        if item.channel == "alive":
            state.on_alive(item.key, bool(item.alive))
            if self._run_over():
                self.ended_at = self.ended_at or time.monotonic()
            return
        try:
            message = self.codec.decode(item.payload, _CHANNELS[item.channel])
            if isinstance(message, Applied) and item.key != self.keys.applied(message.meter):
                raise ProtocolError(f"applied rate of {message.meter!r} on {item.key}",
                                    reason="meter")  # fmt: skip
        except ProtocolError as exc:
            state.on_bad(exc.reason)
            if sum(state.bad.values()) <= 20:
                log.warning("dashboard: unreadable %s message on %s (%s): %s", item.channel,
                            item.key, exc.reason, exc)  # fmt: skip
            return
        state.on_message(message, item.received)
        if isinstance(message, EndOfRun):
            self.ended_at = self.ended_at or time.monotonic()

    def _run_over(self) -> bool:
        s = self.state
        return bool(s.seen.get("bridge")) and not s.up.get("bridge")

    def _ask_layout(self) -> None:
        self._asked_at = time.monotonic()
        try:
            replies = self.session.ask(self.keys.layout, timeout_s=1.0)
        except Exception as exc:  # zenoh raises its own errors; the dashboard goes on
            log.info("dashboard: layout query failed: %s", exc)
            return
        for payload in replies:
            try:
                layout = self.codec.decode(payload, Layout)
            except ProtocolError as exc:
                with self.lock:
                    self.state.on_bad(exc.reason)
                continue
            freeways = freeways_of(layout)
            with self.lock:
                self.state.set_layout(layout, freeways)
            self.changed.set()
            log.info("dashboard: layout of %s: %d stations, %d meters", layout.scenario,
                     len(layout.station_ids), len(layout.meter_ids))  # fmt: skip
            return

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()
