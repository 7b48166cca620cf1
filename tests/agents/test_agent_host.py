"""The agent host: several agents in one process, each with its own Zenoh session and failure
domain, on a real Zenoh bus on loopback. No SUMO: the test plays the bridge and the coordinator
(it publishes measurements and plans, and collects the applied rates), on a scenario whose SUMO
files are placeholders."""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from rampnet.agents.agent_host import AgentHostConfig, agent_log_path, run_host
from rampnet.agents.agent_process import AgentConfig, AgentProcessConfig, HostShare, serve_agent
from rampnet.agents.law_spec import LawSpec
from rampnet.agents.laws import Alinea, LocalMeasurement
from rampnet.common.configfile import read_config, write_config
from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig, Inbox, Presence, free_tcp_endpoint
from rampnet.common.wire.protocol import Applied, Codec, EndOfRun, Plan, RampMeasurement
from rampnet.networks import ScenarioRef, load_scenario
from tests.scenario_files import placeholder_corridor

pytestmark = pytest.mark.timeout(180)
KEY = bytes(range(32))
#: The occupancy (%) on which the patched ALINEA raises: the crafted measurement that kills M2.
CRASH_OCC = 66.6
#: The agents' wait for a plan (s): each step without one takes that long. Plans published before
#: the measurement can still reach an agent's inbox after it (each subscription has its own
#: callback thread), so it must outlast a loaded machine's thread hand-over.
PLAN_TIMEOUT_S = 1.5
#: How long the test waits for an answer or a token (s): generous on a loaded 2-core machine.
WAIT_S = 20.0


class FakeWorld:
    """The test's end of the bus: it publishes as the bridge and the coordinator do (with their
    liveliness tokens up) and reads the agents' applied rates and tokens."""

    def __init__(self, session: Any, bus: BusConfig) -> None:
        self.session, self.keys, self.codec = session, bus.keys, Codec(KEY)
        self.inbox = Inbox()
        self.agents = Presence(self.keys, "agent")
        self.subs = [
            session.declare_subscriber(self.keys.all_applied, self.inbox.callback("applied")),
            session.liveliness().declare_subscriber(self.keys.all_alive("agent"),
                                                    self.inbox.liveliness_callback(),
                                                    history=True),
        ]  # fmt: skip
        alive = session.liveliness()
        self.tokens = [alive.declare_token(self.keys.alive("bridge", "world")),
                       alive.declare_token(self.keys.alive("coordinator", "c"))]  # fmt: skip
        self.seq = 0
        self.late: list[Applied] = []

    def wait_tokens(self, up: set[str], down: frozenset[str] | set[str] = frozenset()) -> None:
        give_up = time.monotonic() + WAIT_S
        while not (up <= self.agents.up and not (down & self.agents.up)):
            assert time.monotonic() < give_up, (up, down, self.agents.up)
            item = self.inbox.get(0.1)
            if item is not None and item.channel == "alive":
                self.agents.update(item)
            elif item is not None:
                self.late.append(self.codec.decode(item.payload, Applied))

    def step(self, k: int, occupancy: dict[str, float], rates: dict[str, float],
             expect: set[str], plan: dict[str, float] | None = None,
             ) -> dict[str, Applied]:  # fmt: skip
        """Publish step ``k`` (the plan first, when given) and collect the answers of the
        meters in ``expect`` (any other answer for ``k`` is kept too)."""
        if plan is not None:
            meters = tuple(sorted(plan))
            message = Plan(k=k, t_s=120.0 * k, sender="coordinator", incarnation="test",
                           seq=self.seq, status="ok", meter_ids=meters,
                           rates_veh_h=tuple(plan[m] for m in meters),
                           sources=("mpc",) * len(meters))  # fmt: skip
            self.seq += 1
            self.session.put(self.keys.plan, self.codec.encode(message))
        for meter, occ in occupancy.items():
            m = RampMeasurement(k=k, t_s=120.0 * k, sender="bridge", meter=meter,
                                occupancy_pct=occ, flow_veh_h=4000.0, queue_veh=2.0,
                                rate_veh_h=rates[meter], activation_occupancy_pct=occ,
                                activation_flow_veh_h=4000.0)  # fmt: skip
            self.session.put(self.keys.measurement(meter), self.codec.encode(m))
        got: dict[str, Applied] = {}
        give_up = time.monotonic() + WAIT_S
        while not expect <= set(got) and time.monotonic() < give_up:
            item = self.inbox.get(0.1)
            if item is None:
                continue
            if item.channel == "alive":
                self.agents.update(item)
                continue
            applied = self.codec.decode(item.payload, Applied)
            if applied.k == k:
                got[applied.meter] = applied
        # a moment more for answers from meters that should not answer
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            item = self.inbox.get(0.05)
            if item is not None and item.channel == "applied":
                applied = self.codec.decode(item.payload, Applied)
                if applied.k == k:
                    got[applied.meter] = applied
            elif item is not None:
                self.agents.update(item)
        return got

    def end(self) -> None:
        self.session.put(self.keys.control, self.codec.encode(
            EndOfRun(k=0, t_s=0.0, sender="bridge", reason="completed")))  # fmt: skip


@pytest.fixture
def bus() -> Iterator[tuple[BusConfig, FakeWorld]]:
    endpoint = free_tcp_endpoint()
    router = BusConfig(mode="router", listen=(endpoint,), multicast_scouting=False)
    client = BusConfig(mode="client", connect=(endpoint,), multicast_scouting=False)
    with router.open(), client.open() as session:
        world = FakeWorld(session, client)
        yield client, world
        for sub in world.subs:
            sub.undeclare()


def agent_files(tmp_path: Path, scenario_file: Path, bus: BusConfig, meters: list[str],
                broken: dict[str, BusConfig] | None = None) -> list[Path]:  # fmt: skip
    """One agent config file per meter (ALINEA, plans expected), as the launcher writes them;
    ``broken`` gives some meters another bus."""
    paths = []
    for meter in meters:
        config = AgentProcessConfig(
            scenario=ScenarioRef(str(scenario_file)),
            agent=AgentConfig(meter_id=meter, plan_timeout_s=PLAN_TIMEOUT_S, bridge_grace_s=60.0),
            bus=(broken or {}).get(meter, bus),
            stats_path=tmp_path / "agents" / f"{meter}.json",
        )
        paths.append(write_config(tmp_path / "config" / f"agent-{meter}.json", config))
    return paths


def alinea_rate(scenario: Any, meter: str, occ: float, rate: float) -> float:
    law = LawSpec("alinea").build(scenario, scenario.meter_ids.index(meter))
    return law.decide(LocalMeasurement(occ, 4000.0, 2.0), rate).rate_veh_h


def test_one_agent_failing_leaves_the_others_answering(tmp_path, bus, monkeypatch) -> None:
    """M2's law raises on a crafted measurement, M4's session cannot open: both end alone, and
    M1 and M3 answer every step, locally when no plan comes and with the plan's rates when plans
    come; a garbage storm on M1's key changes nothing; kill and restart of M3 by command stop and
    start it alone; the host exits 1 and names the failed agents."""
    client, world = bus
    monkeypatch.setenv("RAMPNET_KEY", KEY.hex())
    decide = Alinea.decide

    def fragile(self: Alinea, m: LocalMeasurement, last: float) -> Any:
        if m.occupancy_pct == CRASH_OCC:
            raise RuntimeError("law blew up on a crafted measurement")
        return decide(self, m, last)

    monkeypatch.setattr(Alinea, "decide", fragile)
    scenario_file = placeholder_corridor(tmp_path, 4)
    scenario = load_scenario(scenario_file)
    # M4 listens on the router's own port: its session fails to open.
    taken = BusConfig(mode="peer", listen=client.connect, connect=client.connect,
                      multicast_scouting=False)  # fmt: skip
    files = agent_files(tmp_path, scenario_file, client, ["M1", "M2", "M3", "M4"], {"M4": taken})
    config = AgentHostConfig(agents=tuple(files), name="host:test",
                             stats_path=tmp_path / "hosts" / "host-test.json",
                             log_dir=tmp_path / "logs", commands=True)  # fmt: skip
    read_fd, write_fd = os.pipe()
    commands_in, commands_out = os.fdopen(read_fd, "r"), os.fdopen(write_fd, "w")
    codes: list[int] = []
    host = threading.Thread(target=lambda: codes.append(run_host(config, commands=commands_in)))
    host.start()
    try:
        world.wait_tokens({"M1", "M2", "M3"})
        rates = {m: 900.0 for m in scenario.meter_ids}
        live = {"M1", "M2", "M3"}
        # No plan comes: every live agent applies ALINEA after its plan timeout.
        for k in range(0, 3):
            occ = {m: 12.0 + k + i for i, m in enumerate(scenario.meter_ids)}
            if k == 1:
                occ["M2"] = CRASH_OCC
                for _ in range(100):  # a storm of garbage on M1's key
                    world.session.put(world.keys.measurement("M1"), b"\x00garbage")
            got = world.step(k, occ, rates, live - ({"M2"} if k >= 1 else set()))
            if k == 1:
                assert "M2" not in got  # it died on that measurement
                live.discard("M2")
            assert set(got) == live, (k, sorted(got))
            for meter in live:
                assert got[meter].source == "local", got[meter]
                expected = alinea_rate(scenario, meter, occ[meter], rates[meter])
                assert got[meter].rate_veh_h == pytest.approx(expected)
                rates[meter] = got[meter].rate_veh_h
        world.wait_tokens({"M1", "M3"}, down={"M2"})
        # Plans come: the live agents apply the plan's rates, source mpc.
        for k in range(3, 6):
            plan = {m: 400.0 + 10 * k + i for i, m in enumerate(scenario.meter_ids)}
            occ = {m: 14.0 for m in scenario.meter_ids}
            got = world.step(k, occ, rates, live, plan=plan)
            assert set(got) == live, (k, sorted(got))
            for meter in live:
                assert (got[meter].source, got[meter].rate_veh_h) == ("mpc", plan[meter])
                rates[meter] = got[meter].rate_veh_h
        # kill M3 (its host's command): it stops alone; M1 answers on.
        commands_out.write("kill M3\n")
        commands_out.flush()
        world.wait_tokens({"M1"}, down={"M2", "M3"})
        got = world.step(6, {m: 14.0 for m in scenario.meter_ids}, rates, {"M1"})
        assert set(got) == {"M1"} and got["M1"].source == "local"
        rates["M1"] = got["M1"].rate_veh_h
        commands_out.write("restart M3\n")
        commands_out.flush()
        world.wait_tokens({"M1", "M3"})
        got = world.step(7, {m: 14.0 for m in scenario.meter_ids}, rates, {"M1", "M3"})
        assert set(got) == {"M1", "M3"}
        world.end()
        host.join(timeout=WAIT_S)
        assert not host.is_alive(), "the host did not exit after the end of the run"
        commands_out.close()
    finally:
        if host.is_alive():
            world.end()
            commands_out.close()
            host.join(timeout=WAIT_S)
    assert codes == [1]  # M2 and M4 failed
    report = json.loads((tmp_path / "hosts" / "host-test.json").read_text())
    assert sorted(report["failed"]) == ["M2", "M4"]
    agents = report["agents"]
    assert agents["M1"]["status"] == "done" and agents["M1"]["errors"] == []
    assert "RuntimeError: law blew up" in agents["M2"]["errors"][0]
    assert "BusError" in agents["M4"]["errors"][0]
    assert agents["M3"]["starts"] == 2 and agents["M3"]["status"] == "done"
    assert agents["M1"]["thread_cpu_s"] > 0
    assert report["max_rss_mib"] > 10
    assert report["max_rss_mib_per_agent"] == pytest.approx(report["max_rss_mib"] / 4)
    # Each agent's stats file as its process writes it, memory as a share of the host's.
    m1 = json.loads((tmp_path / "agents" / "M1.json").read_text())
    assert m1["steps"] == 8 and m1["sources"] == {"local": 5, "mpc": 3}
    assert 0 < sum(m1["rejected"].values()) <= 100  # counted, never raised
    assert m1["host"]["name"] == "host:test" and m1["host"]["agents"] == 4
    assert m1["max_rss_mib"] == pytest.approx(m1["host"]["max_rss_mib"] / 4)
    m2 = json.loads((tmp_path / "agents" / "M2.json").read_text())
    assert m2["steps"] == 1  # written as a process writes it when its law raises
    m3 = json.loads((tmp_path / "agents" / "M3.json").read_text())
    assert m3["steps"] == 1 and m3["exit_reason"].startswith("end of run")  # its second run
    assert not (tmp_path / "agents" / "M4.json").exists()
    # Each failure is in that agent's own log, with its meter id.
    m2_log = agent_log_path(tmp_path / "logs", "M2").read_text()
    assert "agent M2 failed" in m2_log and "law blew up" in m2_log
    assert "law blew up" not in agent_log_path(tmp_path / "logs", "M1").read_text()


def test_a_killed_agent_writes_no_stats_and_its_token_goes(tmp_path, bus, monkeypatch) -> None:
    """:func:`serve_agent` stopped on its inbox's stop channel ends as a killed process: the
    open step unanswered, no stats file, exit reason ``killed``."""
    client, world = bus
    monkeypatch.setenv("RAMPNET_KEY", KEY.hex())
    scenario = load_scenario(placeholder_corridor(tmp_path, 1))
    inbox = Inbox()
    stats_path = tmp_path / "M1.json"
    done: list[Any] = []

    def agent() -> None:
        with client.open() as session:
            done.append(serve_agent(session, scenario, AgentConfig("M1", plan_timeout_s=30.0),
                                    client.keys, key=KEY, stats_path=stats_path, inbox=inbox,
                                    host=HostShare("h", 1)))  # fmt: skip

    thread = threading.Thread(target=agent)
    thread.start()
    world.wait_tokens({"M1"})
    # the coordinator's token is up and no plan comes: the agent waits 30 s for it
    world.step(0, {"M1": 14.0}, {"M1": 900.0}, set())
    inbox.wake("stop")
    thread.join(timeout=WAIT_S)
    assert not thread.is_alive()
    world.wait_tokens(set(), down={"M1"})
    assert done[0].exit_reason == "killed" and done[0].steps == 0
    assert not stats_path.exists()


def test_host_config_is_checked(tmp_path) -> None:
    with pytest.raises(ConfigError, match="at least one"):
        AgentHostConfig(agents=())
    with pytest.raises(ConfigError, match="listed twice"):
        AgentHostConfig(agents=(Path("a.json"), Path("a.json")))
    with pytest.raises(ConfigError, match="name"):
        AgentHostConfig(agents=(Path("a.json"),), name=" ")
    with pytest.raises(ConfigError, match="agents must be an integer"):
        HostShare("h", 0)
    config = AgentHostConfig(agents=(tmp_path / "a.json",), name="host:1", commands=True)
    assert read_config(write_config(tmp_path / "host.json", config), AgentHostConfig) == config


def test_an_unreadable_agent_config_fails_that_agent_alone(tmp_path, bus, monkeypatch) -> None:
    client, world = bus
    monkeypatch.setenv("RAMPNET_KEY", KEY.hex())
    scenario_file = placeholder_corridor(tmp_path, 2)
    files = agent_files(tmp_path, scenario_file, client, ["M1"])
    bad = tmp_path / "config" / "agent-M2.json"
    bad.write_text("{not json")
    config = AgentHostConfig(agents=(*files, bad), stats_path=tmp_path / "host.json")
    codes: list[int] = []
    host = threading.Thread(target=lambda: codes.append(run_host(config)))
    host.start()
    world.wait_tokens({"M1"})
    got = world.step(0, {"M1": 14.0, "M2": 14.0}, {"M1": 900.0, "M2": 900.0}, {"M1"})
    assert set(got) == {"M1"} and got["M1"].source == "local"
    world.end()
    host.join(timeout=WAIT_S)
    assert codes == [1]
    report = json.loads((tmp_path / "host.json").read_text())
    assert report["failed"] == [str(bad)] and report["agents"]["M1"]["status"] == "done"
