"""examples/hosts: the distributed system on namespace hosts under real link faults.

The proxy test runs anywhere (loopback). The others need root and network namespaces; where
they cannot be made they skip, saying why. The harness test runs the real processes (router,
bridge with SUMO, coordinator with its MPC, agent) each in its own namespace, cuts the
coordinator's link and restarts the router mid-run.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

_HOSTS = Path(__file__).resolve().parents[2] / "examples" / "hosts"
sys.path.insert(0, str(_HOSTS))

from fault_cases import Case, default_cases  # noqa: E402
from netns import Hosts, can_make_namespaces, cleanup_stale  # noqa: E402
from tcp_proxy import ProxyConfig, TcpProxy  # noqa: E402

from rampnet.common.errors import ConfigError  # noqa: E402
from rampnet.networks import load_scenario  # noqa: E402

_OK, _WHY = can_make_namespaces()
needs_namespaces = pytest.mark.skipif(not _OK, reason=f"no network namespaces here: {_WHY}")


def _echo_server() -> tuple[socket.socket, int]:
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    threading.Thread(target=serve, daemon=True).start()
    return server, server.getsockname()[1]


def test_proxy_forwards_everything_in_order_delayed_with_losses() -> None:
    server, port = _echo_server()
    proxy = TcpProxy(ProxyConfig(("127.0.0.1", 0), ("127.0.0.1", port), delay_s=0.05,
                                 jitter_s=0.04, loss=0.3, rto_s=0.05, seed=3))  # fmt: skip
    stop = threading.Event()
    thread = threading.Thread(target=proxy.serve, args=(stop,), daemon=True)
    thread.start()
    sent, received = b"", b""
    with socket.create_connection(("127.0.0.1", proxy.port)) as client:
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        first = time.monotonic()
        for i in range(30):
            chunk = f"<{i:03d}>".encode() * 10
            client.sendall(chunk)
            sent += chunk
            time.sleep(0.005)
        while len(received) < len(sent):
            data = client.recv(65536)
            if not data:
                break
            received += data
        took = time.monotonic() - first
    stop.set()
    thread.join(timeout=5)
    server.close()
    assert received == sent  # nothing lost, nothing reordered: TCP semantics kept
    stats = proxy.stats
    assert stats.connections == 1 and stats.bytes == 2 * len(sent)
    assert stats.losses > 0  # 30 % of the chunks each way stalled for a retransmission
    assert took >= 2 * (0.05 - 0.04)  # at least the least one-way delay, both ways
    assert stats.hold_s_max >= 0.05  # a loss holds a chunk at least one RTO


def test_proxy_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="jitter_s"):
        ProxyConfig(("127.0.0.1", 1), ("127.0.0.1", 2), delay_s=0.1, jitter_s=0.2)
    with pytest.raises(ValueError, match="loss"):
        ProxyConfig(("127.0.0.1", 1), ("127.0.0.1", 2), loss=1.0)


def test_cases_and_hosts_reject_bad_input() -> None:
    with pytest.raises(ConfigError, match="at least 8 steps"):
        default_cases(5)
    with pytest.raises(ConfigError, match="no window"):
        Case("bad", "cut", "coord", 5, 5)
    with pytest.raises(ConfigError, match="host names"):
        Hosts(["Router!"])
    with pytest.raises(ConfigError, match="subnet"):
        Hosts(["a"], subnet="10.77")


_SERVE = (
    "import socket,sys; s=socket.create_server((sys.argv[1], 9000)); print('up', flush=True)\n"
    "while True:\n c,_=s.accept(); c.sendall(b'hello'); c.close()"
)
_ASK = (
    "import socket,sys\n"
    "try:\n print(socket.create_connection((sys.argv[1], 9000), timeout=1.5).recv(5).decode())\n"
    "except OSError as e:\n print('fail', type(e).__name__)"
)


@needs_namespaces
def test_hosts_reach_each_other_a_cut_link_does_not_and_teardown_removes_all() -> None:
    hosts = Hosts(["srv", "cli"])
    with hosts:
        names = [hosts.namespace(h) for h in ("srv", "cli")] + [hosts.hub]
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert all(n in listed for n in names)
        serve = [*hosts.exec_prefix("srv"), sys.executable, "-c", _SERVE, hosts.address("srv")]
        server = subprocess.Popen(serve, stdout=subprocess.PIPE, text=True)
        assert server.stdout is not None and server.stdout.readline().strip() == "up"

        def ask() -> str:
            return subprocess.run([*hosts.exec_prefix("cli"), sys.executable, "-c", _ASK,
                                   hosts.address("srv")], capture_output=True, text=True,
                                  timeout=30).stdout.strip()  # fmt: skip

        assert ask() == "hello"
        hosts.cut("srv")
        assert not hosts.link_up("srv")
        assert ask().startswith("fail")
        hosts.restore("srv")
        assert hosts.link_up("srv")
        assert ask() == "hello"
        hosts.limit("cli", 64)
        assert "tbf" in hosts.qdisc("cli") and ask() == "hello"
        hosts.unlimit("cli")
        assert "tbf" not in hosts.qdisc("cli")
        # the host's namespace is not the machine's: its address is not reachable from here
        assert hosts.address("srv") not in subprocess.run(
            ["ip", "-o", "addr"], capture_output=True, text=True).stdout  # fmt: skip
    assert server.wait(timeout=10) != 0  # killed by the teardown
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(n in listed for n in names)


@needs_namespaces
def test_cleanup_stale_removes_namespaces_of_dead_runs_only() -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = f"rn-{dead.pid}-0-hub"
    subprocess.run(["ip", "netns", "add", stale], check=True)
    with Hosts(["x"]) as mine:
        removed = cleanup_stale()
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert stale in removed and stale not in listed
        assert mine.namespace("x") in listed  # this run's own are left alone


@pytest.fixture(scope="module")
def matrix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not _OK:
        pytest.skip(f"no network namespaces here: {_WHY}")
    out = tmp_path_factory.mktemp("hosts")
    subprocess.run(
        [sys.executable, str(_HOSTS / "run_hosts.py"), "--scenario", "single",
         "--duration", "1800", "--burn-in", "360", "--pace", "2.5", "--bridge-grace", "2",
         "--cases", "coordinator link cut,router restart", "--out", str(out)],
        check=True, timeout=600,
    )  # fmt: skip
    return out


@needs_namespaces
def test_runs_complete_on_namespace_hosts_with_a_rate_every_step(matrix: Path) -> None:
    table = pd.read_csv(matrix / "hosts_matrix.csv")
    assert list(table["case"]) == ["fault-free", "coordinator link cut", "router restart"]
    scenario = load_scenario("single").with_control(duration_s=1800, burn_in_s=360)
    assert table["completed"].all() and (table["steps_run"] == "15/15").all()
    assert (table["data_lost"] == 0).all()
    c = scenario.control
    for case in ("fault_free", "coordinator_link_cut", "router_restart"):
        lines = (matrix / case / "bridge" / "steps.jsonl").read_text().splitlines()
        steps = [json.loads(line) for line in lines][1:]
        assert [s["k"] for s in steps] == list(range(-1, 14))  # k: the measurement answered
        for s in steps:
            rates = s["measurement"]["rate_veh_h"]
            assert len(rates) == len(scenario.meter_ids)
            assert all(math.isfinite(r) and c.r_min_veh_h <= r <= c.r_max_veh_h for r in rates)
        report = json.loads((matrix / case / "fault_report.json").read_text())
        assert all(code == 0 for code in report["exit_codes"].values()), report["exit_codes"]
        config = json.loads((matrix / case / "config" / "coordinator.json").read_text())
        assert config["bus"]["connect"][0].startswith("tcp/10.77.0.")  # namespace addresses
        assert config["bus"]["multicast_scouting"] is False
    free = table.set_index("case").loc["fault-free"]
    assert free["plan_steps"] == 15 and free["local_fallback_steps"] == 0
    assert free["tts_change_pct"] == 0.0


@needs_namespaces
def test_coordinator_link_cut_falls_back_then_plans_again(matrix: Path) -> None:
    row = pd.read_csv(matrix / "hosts_matrix.csv").set_index("case").loc["coordinator link cut"]
    assert row["in_window_local"] > 0  # no plan reaches the agent while the cable is out
    planned, after = (int(x) for x in row["after_window_plan"].split("/"))
    assert after > 0 and planned == after  # the MPC plans every step again after the restore
    events = json.loads((matrix / "machine.json").read_text())["events"]["coordinator link cut"]
    assert [e["event"] for e in events] == ["coord link down", "coord link up"]
    # The cut (6 steps at >= 2.5 s) outlasts Zenoh's 10 s lease plus the 2 s bridge grace: cut
    # off from the bus, the coordinator took the bridge's vanished token for its own link's
    # loss and waited for the link, instead of exiting as if the bridge were gone.
    down_s = events[1]["wall_s"] - events[0]["wall_s"]
    log = (matrix / "coordinator_link_cut" / "logs" / "coordinator.log").read_text()
    assert down_s > 12.0 and "cut off from the bus, waiting for the link" in log
    assert "bridge gone" not in log


@needs_namespaces
def test_router_restart_every_process_reconnects_and_the_run_completes(matrix: Path) -> None:
    row = pd.read_csv(matrix / "hosts_matrix.csv").set_index("case").loc["router restart"]
    planned, after = (int(x) for x in row["after_window_plan"].split("/"))
    assert after > 0 and planned == after  # bridge, agent and coordinator all back on the bus
    assert row["in_window_local"] + row["in_window_hold"] > 0  # while it was down, no plans
    log = (matrix / "router_restart" / "logs" / "router.log").read_text()
    assert log.count("router: listening on tcp/10.77.0.1:7447") == 2  # started twice


@needs_namespaces
def test_readme_commands_run_on_namespace_hosts(tmp_path: Path) -> None:
    """README, "Running on several hosts": the four commands with their flags, each on its own
    namespace host, the run ends with every step planned by the MPC and every process exits 0."""
    model = Path(__file__).resolve().parents[2] / "examples" / "models" / "single_dmdc.json"
    env = {**os.environ, "RAMPNET_KEY": secrets.token_hex(32)}
    with Hosts(["router", "bridge", "coord", "agent1"]) as hosts:
        endpoint = f"tcp/{hosts.address('router')}:7447"
        client = ["--mode", "client", "--connect", endpoint, "--no-multicast"]
        window = ["--scenario", "single", "--duration", "1200", "--burn-in", "360"]
        rampnet = [sys.executable, "-m", "rampnet.cli"]

        def start(host: str, *args: str) -> subprocess.Popen[str]:
            log = (tmp_path / f"{host}.log").open("w")
            return subprocess.Popen([*hosts.exec_prefix(host), *rampnet, *args], stdout=log,
                                    stderr=subprocess.STDOUT, text=True, env=env)  # fmt: skip

        router = start("router", "router", "--listen", endpoint, "--no-multicast")
        while "listening" not in (tmp_path / "router.log").read_text():
            assert router.poll() is None, (tmp_path / "router.log").read_text()
            time.sleep(0.1)
        procs = {
            "coord": start("coord", "coordinator", *window, "--model", str(model), "--kind",
                           "dmdc", "--state", str(tmp_path / "state"), *client),
            "agent1": start("agent1", "agent", *window, "--meter", "M1", *client),
            "bridge": start("bridge", "bridge", *window, "--seed", "1", "--out",
                            str(tmp_path / "bridge"), "--expect-coordinator", *client),
        }  # fmt: skip
        try:
            codes = {name: p.wait(timeout=240) for name, p in procs.items()}
        finally:
            for p in [*procs.values(), router]:
                if p.poll() is None:
                    p.terminate()
                    p.wait(timeout=20)
    logs = {n: (tmp_path / f"{n}.log").read_text()[-2000:] for n in procs}
    assert codes == {"coord": 0, "agent1": 0, "bridge": 0}, logs
    lines = (tmp_path / "bridge" / "steps.jsonl").read_text().splitlines()
    steps = [json.loads(line) for line in lines][1:]
    assert [s["k"] for s in steps] == list(range(-1, 9))
    assert all(s["sources"] == ["mpc"] for s in steps)
