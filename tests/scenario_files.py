"""Edited copies of bundled scenario files, for tests of bad input."""

from __future__ import annotations

from pathlib import Path


def scenario_copy(tmp_path: Path, spec: str, edit) -> Path:
    """Write an edited copy of a bundled scenario's TOML (SUMO paths made absolute).

    ``edit`` receives the parsed TOML dict and changes it in place.
    """
    import tomllib

    from rampnet import networks

    source = networks.resolve(spec)
    data = tomllib.loads(source.read_text())
    sumo = data["sumo"]
    sumo["net"] = str(source.parent / sumo["net"])
    sumo["routes"] = [str(source.parent / p) for p in sumo["routes"]]
    sumo["additional"] = [str(source.parent / p) for p in sumo.get("additional", [])]
    edit(data)
    path = tmp_path / "scenario.toml"
    path.write_text(_dump_toml(data))
    return path


def broken_demand_scenario(tmp_path: Path) -> Path:
    """`single` with a demand file whose flow starts on an edge the network does not have:
    the scenario checks pass (they read no demand), and SUMO refuses it in every run."""
    routes = tmp_path / "broken.rou.xml"
    routes.write_text('<routes><flow id="f" begin="0" end="600" period="2" from="nowhere" '
                      'to="main_4"/></routes>')  # fmt: skip

    def edit(data):
        data["sumo"]["routes"] = [str(routes)]

    return scenario_copy(tmp_path, "single", edit)


def _dump_toml(data: dict) -> str:
    """Tiny TOML writer for scenario dicts (tables, arrays of tables, scalars, lists)."""
    import json

    def value(v: object) -> str:
        return json.dumps(v) if not isinstance(v, bool) else str(v).lower()

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, (dict, list))]
    for key, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {value(v)}" for k, v in table.items()]
        elif isinstance(table, list) and table and isinstance(table[0], dict):
            for item in table:
                lines.append(f"[[{key}]]")
                lines += [f"{k} = {value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


#: Demand of ``single`` written with junction ids (trips from and to junctions need SUMO's
#: ``junction-taz``, which :func:`sumocfg_scenario` sets only in the .sumocfg).
JUNCTION_ROUTES = """<routes>
    <vType id="car" vClass="passenger" lcAssertive="2"/>
    <flow id="main" type="car" begin="0" end="7200" period="exp(1.083333)"
          fromJunction="main_n0" toJunction="main_n5" departLane="best" departSpeed="max"/>
    <flow id="ramp" type="car" begin="0" end="7200" period="exp(0.388889)"
          fromJunction="ramp_n0" toJunction="main_n5" departLane="best" departSpeed="avg"/>
</routes>
"""


def sumocfg_scenario(
    tmp_path: Path,
    spec: str = "single",
    options: str = "",
    control: str = "",
    detector_file: str = "out.xml",
) -> Path:
    """A user's folder made from a ``single`` scenario: its network and detectors under
    ``net/``, ``JUNCTION_ROUTES`` and a ``.sumocfg`` naming them (relative paths) under
    ``cfg/``, and a scenario TOML beside them with ``[sumo] config = "cfg/my.sumocfg"`` and the
    bundled scenario's stations and meters.

    ``options`` is XML put into the .sumocfg (``junction-taz`` is always there); ``control``
    lines go into the TOML's ``[control]``. Every loop of the detector file writes to
    ``detector_file``, and one more loop, ``extra_0`` on ``main_4_0``, too.
    """
    import shutil
    import tomllib

    from rampnet import networks

    source = networks.resolve(spec)
    data = tomllib.loads(source.read_text())
    (tmp_path / "net").mkdir()
    (tmp_path / "cfg").mkdir()
    net = shutil.copy(source.parent / data["sumo"]["net"], tmp_path / "net")
    add = tmp_path / "net" / Path(data["sumo"]["additional"][0]).name
    text = (source.parent / data["sumo"]["additional"][0]).read_text()
    loop = '<inductionLoop id="extra_0" lane="main_4_0" pos="20" period="60" file="NUL"/>'
    text = text.replace("</additional>", f"    {loop}\n</additional>")
    add.write_text(text.replace('file="NUL"', f'file="{detector_file}"'))
    (tmp_path / "cfg" / "junction.rou.xml").write_text(JUNCTION_ROUTES)
    (tmp_path / "cfg" / "my.sumocfg").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<configuration>
    <input>
        <net-file value="../net/{Path(net).name}"/>
        <route-files value="junction.rou.xml"/>
        <additional-files value="../net/{Path(add).name}"/>
    </input>
    <time>
        <begin value="0"/>
        <end value="99999"/>
        <step-length value="1"/>
    </time>
    <processing>
        <junction-taz value="true"/>
    </processing>
    {options}
</configuration>
""")
    data["sumo"] = {"config": "cfg/my.sumocfg"}
    data["control"] = {}
    text = _dump_toml(data).replace("[control]\n", f"[control]\n{control}\n")
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def toy_scenario(
    tmp_path: Path, activation_stations: dict[str, list[str]] | None = None, **control: object
):
    """A made-up scenario for tests that run no SUMO: stations S1-S4 (S2 with two loops) and
    meters M1 at S1 (queue limit 30 veh), M2 at S3 (none) and M3 at S4 (50 veh); ``control``
    overrides its ``[control]`` entries (default: 120 s intervals, 240 s burn-in, 1200 s
    window, so 10 steps), ``activation_stations`` gives meters (by id) theirs. The SUMO files
    are empty placeholders."""
    from rampnet.common.scenario import parse_scenario

    for name in ("n.net.xml", "r.rou.xml"):
        (tmp_path / name).write_text("<x/>")
    station_loops = {"S1": ["a0"], "S2": ["b0", "b1"], "S3": ["c0"], "S4": ["d0"]}
    meters = [("M1", "S1", 30.0), ("M2", "S3", None), ("M3", "S4", 50.0)]
    data = {
        "name": "toy",
        "sumo": {"net": "n.net.xml", "routes": ["r.rou.xml"]},
        "control": {"interval_s": 120, "burn_in_s": 240, "duration_s": 1200, **control},
        "stations": [{"id": s, "loops": loops} for s, loops in station_loops.items()],
        "meters": [
            {"id": m, "tls": f"T{m}", "lanes": [f"r{m}_0"], "queue_edges": [f"r{m}"],
             "station": s, **({} if limit is None else {"queue_limit_veh": limit}),
             **({"activation_stations": (activation_stations or {})[m]}
                if m in (activation_stations or {}) else {})}
            for m, s, limit in meters
        ],
    }  # fmt: skip
    return parse_scenario(data, tmp_path / "toy.toml")


def toy_measurement(**values: object):
    """An interval measurement of :func:`toy_scenario` (4 stations, 3 meters) at k = 4, its
    fields made up; ``values`` overrides them."""
    import numpy as np

    from rampnet.sim.measurement import IntervalMeasurement

    fields: dict[str, object] = {
        "k": 4, "t_start_s": 720.0, "t_end_s": 840.0,
        "occupancy_pct": np.array([10.0, 30.0, 20.0, 15.0]),
        "flow_veh_h": np.array([1500.0, 3000.0, 1800.0, 1700.0]),
        "speed_m_s": np.array([25.0, 12.0, np.nan, 20.0]),
        "rate_veh_h": np.array([1800.0, 600.0, 200.0]),
        "dark": np.array([False, False, False]),
        "green_share_pct": np.array([100.0, 33.3, 11.1]),
        "queue_veh": np.array([6.0, 20.0, 45.0]),
        "max_queue_veh": np.array([8.0, 22.0, 50.0]),
        "backlog_veh": np.array([0.0, 3.0, 12.0]),
        "discharged_veh": np.array([50.0, 20.0, 7.0]),
        "ramp_time_veh_s": np.array([360.0, 720.0, 5400.0]),
        "tts_veh_h": 4.5, "arrived_veh": 100, "running_veh": 80, "waiting_veh": 15,
        "teleports": 0,
    }  # fmt: skip
    fields.update(values)
    return IntervalMeasurement(**fields)  # type: ignore[arg-type]


def placeholder_corridor(tmp_path: Path, meters: int) -> Path:
    """A ``corridor:N``-shaped scenario file (stations S1..SN, meters M1..MN) whose SUMO files are
    placeholders (empty roots): for tests that load a scenario and run agents, never SUMO (nothing
    is built). Its control settings are corridor's (120 s intervals, rates 200-1800 veh/h, ô 15
    %)."""
    folder = tmp_path / f"placeholder_corridor_{meters}"
    folder.mkdir(parents=True, exist_ok=True)
    for name, root in (("corridor.net.xml", "net"), ("corridor.rou.xml", "routes"),
                       ("corridor.det.add.xml", "additional")):  # fmt: skip
        (folder / name).write_text(f"<{root}/>\n")
    data: dict = {
        "name": f"placeholder:{meters}",
        "description": "corridor-shaped, SUMO files are placeholders",
        "sumo": {"net": "corridor.net.xml", "routes": ["corridor.rou.xml"],
                 "additional": ["corridor.det.add.xml"], "step_length_s": 1.0},
        "control": {"interval_s": 120, "burn_in_s": 240, "burn_in": "dark", "duration_s": 1200,
                    "r_min_veh_h": 200, "r_max_veh_h": 1800, "green_s": 2,
                    "target_occupancy_pct": 15},
        "stations": [{"id": f"S{i}", "loops": [f"S{i}_0", f"S{i}_1", f"S{i}_2"]}
                     for i in range(1, meters + 1)],
        "meters": [{"id": f"M{i}", "tls": f"M{i}", "lanes": [f"ramp{i}_meter_0"],
                    "queue_edges": [f"ramp{i}_in", f"ramp{i}_meter"], "station": f"S{i}",
                    "queue_limit_veh": 36} for i in range(1, meters + 1)],
    }  # fmt: skip
    path = folder / "scenario.toml"
    path.write_text(_dump_toml(data))
    return path
