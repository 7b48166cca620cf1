"""A rogue process on the bus: tries to set meter rates and feeds every receiver garbage.

Run beside a ``rampnet launch`` (on ``glendale`` or any scenario) to check that nothing it sends
changes a single applied rate, and that every process survives::

    rampnet launch --scenario glendale --controller dmd-mpc:model.json \\
        --listen tcp/127.0.0.1:7447 --out results/rogue &
    python examples/rogue_publisher.py --connect tcp/127.0.0.1:7447 --meters "CA-134E OR #1"

Each time the bridge publishes a state, the rogue sends, on the plan, measurement, applied and
state keys: random bytes, JSON that is not a message, a wrong schema version, NaN, negative and
huge occupancies, out-of-range rates, wrong step numbers, unsigned plans setting every meter to
its lowest rate, plans signed with a wrong key, and replays of the coordinator's own signed
plans (captured from the bus) one step later. It prints what it sent at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import time
from collections import Counter

from rampnet.common.wire.bus import BusConfig, Inbox
from rampnet.common.wire.protocol import SCHEMA_VERSION, Applied, Codec, Plan, RampMeasurement


def _json(doc: dict) -> bytes:
    return json.dumps(doc).encode()


def attacks(k: int, meters: list[str], rng: random.Random) -> list[tuple[str, str, bytes]]:
    """(what, key kind, payload) for one step; key kind is plan, measurement, applied or state."""
    meter = rng.choice(meters)
    plain, forged = Codec(), Codec(os.urandom(32))
    low_plan = Plan(k=k, t_s=0.0, sender="coordinator", incarnation="rogue", seq=2**52, status="ok",
                    meter_ids=tuple(meters), rates_veh_h=tuple(200.0 for _ in meters),
                    sources=tuple("mpc" for _ in meters))  # fmt: skip
    good_measurement = RampMeasurement(k=k + 1, t_s=0.0, sender="bridge", meter=meter,
                                       occupancy_pct=99.0, flow_veh_h=0.0, queue_veh=0.0,
                                       rate_veh_h=200.0, activation_occupancy_pct=99.0,
                                       activation_flow_veh_h=0.0)  # fmt: skip
    applied = Applied(k=k, t_s=0.0, sender=f"agent:{meter}", meter=meter, rate_veh_h=200.0,
                      source="mpc")  # fmt: skip
    base = json.loads(plain.encode(low_plan))
    return [
        ("random bytes", "plan", os.urandom(rng.randint(1, 200))),
        ("not a message", "plan", b'{"hello": "world"}'),
        ("wrong schema", "plan", _json({**base, "v": SCHEMA_VERSION + 1})),
        ("NaN rate", "plan", plain.encode(low_plan).replace(b"200.0", b"NaN", 1)),
        ("huge rate", "plan", _json({**base, "rates_veh_h": [1e12] * len(meters)})),
        ("negative rate", "plan", _json({**base, "rates_veh_h": [-5.0] * len(meters)})),
        ("unsigned low plan", "plan", plain.encode(low_plan)),
        ("wrongly signed low plan", "plan", forged.encode(low_plan)),
        ("plan for a future step", "plan",
         forged.encode(Plan(**{**low_plan.__dict__, "k": k + 5}))),
        ("negative occupancy", "measurement",
         _json({**json.loads(plain.encode(good_measurement)), "occupancy_pct": -10.0})),
        ("huge occupancy", "measurement",
         _json({**json.loads(plain.encode(good_measurement)), "occupancy_pct": 1e9})),
        ("unsigned measurement", "measurement", plain.encode(good_measurement)),
        ("unsigned applied rate", "applied", plain.encode(applied)),
        ("out-of-range applied rate", "applied",
         _json({**json.loads(plain.encode(applied)), "rate_veh_h": 99999.0})),
        ("wrong-step applied rate", "applied", forged.encode(Applied(**{**applied.__dict__,
                                                                        "k": k - 3}))),
        ("garbage state", "state", b"\x00" * 64),
    ]  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--connect", required=True, help="Zenoh endpoint of the bus")
    parser.add_argument("--prefix", default="rampnet")
    parser.add_argument("--meters", required=True, help="comma-separated meter ids")
    parser.add_argument("--seconds", type=float, default=600.0, help="give up after (s)")
    args = parser.parse_args()
    meters = [m for m in args.meters.split(",") if m]
    bus = BusConfig(mode="client", connect=(args.connect,), multicast_scouting=False,
                    prefix=args.prefix)  # fmt: skip
    keys = bus.keys
    rng = random.Random(7)
    inbox = Inbox()
    sent: Counter[str] = Counter()
    captured: list[bytes] = []
    plain = Codec()
    ours: set[bytes] = set()
    with bus.open() as session:
        subs = [session.declare_subscriber(keys.state, inbox.callback("state")),
                session.declare_subscriber(keys.plan, inbox.callback("plan")),
                session.declare_subscriber(keys.control, inbox.callback("control"))]  # fmt: skip
        pubs = {"plan": session.declare_publisher(keys.plan),
                "state": session.declare_publisher(keys.state)}  # fmt: skip
        for m in meters:
            pubs[f"measurement/{m}"] = session.declare_publisher(keys.measurement(m))
            pubs[f"applied/{m}"] = session.declare_publisher(keys.applied(m))
        k = -1
        end = time.monotonic() + args.seconds
        while time.monotonic() < end:
            item = inbox.get(0.5)
            if item is None:
                continue
            if item.channel == "control":
                break
            if item.payload in ours:  # a session hears its own publications too
                continue
            if item.channel == "plan":
                captured.append(item.payload)
                continue
            try:
                k = plain.decode(item.payload).k  # signed messages are readable without the key
            except Exception:  # noqa: BLE001 - not the bridge's state: ignore it
                continue
            if captured:  # replay the coordinator's last genuine plan, one step late
                pubs["plan"].put(captured[-1])
                ours.add(captured[-1])
                sent["replayed genuine plan"] += 1
            for what, kind, payload in attacks(k, meters, rng):
                if kind in ("measurement", "applied"):
                    kind = f"{kind}/{rng.choice(meters)}"
                ours.add(payload)
                pubs[kind].put(payload)
                sent[what] += 1
        for sub in subs:
            sub.undeclare()
    print(json.dumps(dict(sent)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
