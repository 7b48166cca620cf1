"""Edited copies of bundled scenario files, for tests of bad input."""

from __future__ import annotations

from pathlib import Path


def scenario_copy(tmp_path: Path, spec: str, edit) -> Path:
    """Write an edited copy of a bundled scenario's TOML (SUMO paths made absolute).

    ``edit`` receives the parsed TOML dict and changes it in place.
    """
    import tomllib

    import networks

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
