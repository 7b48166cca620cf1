"""``rampnet launch --agents-per-process N``: its setting checked, the hosts' config files, and
fault events reaching a host's agent through the host's command pipe (no SUMO)."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from rampnet.agents.agent_host import AgentHostConfig
from rampnet.agents.agent_process import AgentProcessConfig
from rampnet.cli.main import main
from rampnet.common.configfile import read_config
from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig
from rampnet.control.specs import ControllerSpec
from rampnet.launch.child_configs import (
    ChildFile,
    child_configs,
    host_plans,
    write_child_configs,
)
from rampnet.launch.children import Children
from rampnet.launch.config import LaunchConfig
from rampnet.launch.fault_plan import ProcessEvent
from rampnet.networks import load_scenario
from tests.scenario_files import placeholder_corridor

BUS = BusConfig(mode="client", connect=("tcp/127.0.0.1:7447",), multicast_scouting=False)
ALINEA = ControllerSpec.parse("alinea")


@pytest.mark.parametrize("value", [0, -3, 2.5, "2", True, None])
def test_agents_per_process_must_be_an_integer_of_at_least_one(value) -> None:
    with pytest.raises(ConfigError, match=r"agents_per_process \(--agents-per-process\)"):
        LaunchConfig(ALINEA, agents_per_process=value)
    assert LaunchConfig(ALINEA).agents_per_process == 1
    assert LaunchConfig(ALINEA, agents_per_process=50).agents_per_process == 50


def test_the_command_line_names_a_bad_agents_per_process(tmp_path: Path, capsys) -> None:
    scenario = placeholder_corridor(tmp_path, 3)
    out = tmp_path / "out"
    args = ["launch", "--scenario", str(scenario), "--out", str(out), "--no-progress"]
    assert main([*args, "--agents-per-process", "0"]) == 2
    err = capsys.readouterr().err
    assert ("rampnet: error: agents_per_process (--agents-per-process) must be an integer >= 1, "
            "got 0") in err, err  # fmt: skip
    with pytest.raises(SystemExit) as exit_:
        main([*args, "--agents-per-process", "two"])
    assert exit_.value.code == 2
    assert "--agents-per-process: invalid int value: 'two'" in capsys.readouterr().err
    assert not out.exists()


def test_hosts_take_consecutive_meters_the_last_the_rest(tmp_path: Path) -> None:
    meters = ("M1", "M2", "M3", "M4", "M5")
    assert host_plans(meters, 1, tmp_path) == ()
    plans = host_plans(meters, 2, tmp_path)
    assert [p.name for p in plans] == ["host:0", "host:1", "host:2"]
    assert [p.meters for p in plans] == [("M1", "M2"), ("M3", "M4"), ("M5",)]
    assert plans[1].stats_path == tmp_path / "hosts" / "host-1.json"
    assert plans[0].log_dir == tmp_path / "logs"
    assert [p.meters for p in host_plans(meters, 200, tmp_path)] == [meters]


def test_hosts_list_the_agents_files_which_are_written_as_before(tmp_path: Path) -> None:
    scenario = load_scenario(placeholder_corridor(tmp_path, 3))
    config = LaunchConfig(ALINEA, agents_per_process=2)
    configs = child_configs(scenario, config, tmp_path / "run", BUS)
    files = write_child_configs(tmp_path / "run" / "config", configs)
    assert [(f.name, f.role, f.agents) for f in files] == [
        ("host:0", "agent-host", ("M1", "M2")),
        ("host:1", "agent-host", ("M3",)),
        ("bridge", "bridge", ()),
    ]
    host = read_config(files[0].path, AgentHostConfig)
    assert host.name == "host:0" and host.commands
    assert host.stats_path == tmp_path / "run" / "hosts" / "host-0.json"
    assert host.log_dir == tmp_path / "run" / "logs"
    for path, meter in zip(host.agents, ("M1", "M2"), strict=True):
        assert read_config(path, AgentProcessConfig) == configs.agents[meter]
    # one process per agent: the agents are the children, no host file
    one_each = child_configs(scenario, LaunchConfig(ALINEA), tmp_path, BUS)
    alone = write_child_configs(tmp_path / "alone", one_each)
    assert [f.name for f in alone] == ["agent:M1", "agent:M2", "agent:M3", "bridge"]
    assert not list((tmp_path / "alone").glob("host-*.json"))


# A stand-in host: appends each line of its standard input to a file, exits at its end.
_HOST = (
    "import sys\n"
    "with open({path!r}, 'a') as fh:\n"
    "    for line in sys.stdin:\n"
    "        fh.write(line); fh.flush()\n"
)


def test_a_fault_event_for_a_hosted_agent_goes_to_its_host(tmp_path: Path) -> None:
    received = tmp_path / "commands.txt"
    script = _HOST.format(path=str(received))
    children = Children(tmp_path / "logs", dict(os.environ),
                        wrap=lambda _: [sys.executable, "-c", script])  # fmt: skip
    children.start(ChildFile("host:0", "agent-host", tmp_path / "h0.json", ("M1", "M2")))
    children.start(ChildFile("host:1", "agent-host", tmp_path / "h1.json", ("M3",)))
    try:
        assert children.host_of("agent:M2") == "host:0"
        assert children.host_of("agent:M3") == "host:1"
        assert children.host_of("agent:M9") is None and children.host_of("bridge") is None
        children.apply(ProcessEvent("kill", "agent:M2", 3))
        children.apply(ProcessEvent("restart", "agent:M2", 6))
        give_up = time.monotonic() + 30
        while not received.exists() or received.read_text().count("\n") < 2:
            assert time.monotonic() < give_up, "the host got no command"
            time.sleep(0.05)
        assert received.read_text() == "kill M2\nrestart M2\n"
        assert [e["event"] for e in children.events] == ["kill-agent:M2@3",
                                                         "restart-agent:M2@6"]  # fmt: skip
        assert {e["host"] for e in children.events} == {"host:0"}
        # Stopping closes the command pipes: the hosts end by themselves, not by a signal.
        children.stop(grace_s=20.0)
        assert children.exit_codes() == {"host:0": 0, "host:1": 0}
    finally:
        for proc in children.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                proc.wait()


def test_the_agent_host_command_takes_a_file_or_its_flags(tmp_path: Path) -> None:
    from rampnet.agents.agent_host import AgentHostConfig as Host
    from rampnet.cli.main import build_parser
    from rampnet.cli.processes import process_config_from_args

    def parse(argv: list[str]) -> Host:
        return process_config_from_args(build_parser().parse_args(["agent-host", *argv]), Host)

    by_hand = parse(["--agent", "a.json", "--agent", "b.json", "--name", "host:7", "--stats",
                     "h.json", "--log-dir", "logs", "--commands"])  # fmt: skip
    expected = Host(agents=(Path("a.json"), Path("b.json")), name="host:7",
                    stats_path=Path("h.json"), log_dir=Path("logs"), commands=True)  # fmt: skip
    assert by_hand == expected
    with pytest.raises(ConfigError, match="missing --agent"):
        parse(["--name", "x"])
    with pytest.raises(ConfigError, match="listed twice"):
        parse(["--agent", "a.json", "--agent", "a.json"])
