"""One installed name: the wheel holds ``rampnet`` and nothing else at the top, and runs from a
folder that has its own ``common/``, ``sim/``, ``agents/``, ``networks/`` and ``coordinator/``."""

from __future__ import annotations

import ast
import csv
import os
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

import rampnet

ROOT = Path(__file__).resolve().parents[2]
GENERIC = ("common", "sim", "agents", "coordinator", "networks")


def _imported_tops(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    tops: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            tops.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            tops.add(node.module.split(".")[0])
    return tops


@pytest.mark.parametrize("folder", ["rampnet", *GENERIC, "tests", "examples", "benchmarks"])
def test_no_file_imports_a_generic_top_level_name(folder):
    """Every import of the project's own code goes through ``rampnet``: a bare ``import sim``
    would pick up whatever ``sim`` the user's folder or site-packages holds."""
    offenders = [
        f"{path.relative_to(ROOT)} imports {sorted(_imported_tops(path) & set(GENERIC))}"
        for path in sorted((ROOT / folder).rglob("*.py"))
        if _imported_tops(path) & set(GENERIC)
    ]
    assert not offenders, "\n".join(offenders)


def test_the_design_folders_are_the_packages_rooms():
    """The top-level folders are what ``rampnet.<name>`` imports (linked, not copied)."""
    for name in GENERIC:
        link = ROOT / "rampnet" / name
        assert link.is_symlink(), f"rampnet/{name} should link to ../{name}"
        assert link.resolve() == (ROOT / name).resolve()


def _venv_python(folder: Path) -> Path:
    return folder / ("Scripts" if os.name == "nt" else "bin") / "python"


@pytest.fixture(scope="module")
def installed_wheel(tmp_path_factory) -> tuple[Path, Path]:
    """The wheel built from this checkout, installed with its dependencies into a fresh venv."""
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(dist),
                    str(ROOT)], check=True)  # fmt: skip
    (wheel,) = dist.glob("rampnet-*.whl")
    env_dir = tmp / "venv"
    venv.create(env_dir, with_pip=True)
    python = _venv_python(env_dir)
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", str(wheel)], check=True)
    return wheel, python


@pytest.mark.slow
def test_the_wheel_claims_one_top_level_name(installed_wheel):
    wheel, _ = installed_wheel
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    tops = {name.split("/")[0] for name in names}
    assert tops == {"rampnet", f"rampnet-{rampnet.__version__}.dist-info"}, sorted(tops)
    for needed in ("rampnet/py.typed", "rampnet/sim/world.py", "rampnet/common/errors.py",
                   "rampnet/networks/models/glendale_sindyc.json", "rampnet/networks/glendale.py",
                   "rampnet/cli/__main__.py", "rampnet/coordinator/mpc/sqp.py"):  # fmt: skip
        assert needed in names, needed
    metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
    with zipfile.ZipFile(wheel) as archive:
        text = archive.read(metadata).decode()
    assert f"Version: {rampnet.__version__}" in text
    assert "License-File: LICENSE" in text


def _shadowing_folder(path: Path) -> Path:
    """A research project's folder with its own packages named like the design's folders."""
    for name in GENERIC:
        package = path / name
        package.mkdir(parents=True)
        (package / "__init__.py").write_text(f"NAME = 'the user project {name}'\n")
        (package / "errors.py").write_text("raise ImportError('the user project module')\n")
    return path


@pytest.mark.slow
def test_the_installed_env_and_compare_run_beside_generic_folders(installed_wheel, tmp_path):
    _, python = installed_wheel
    work = _shadowing_folder(tmp_path / "project")
    env_code = (
        "import common, sim\n"
        "assert common.NAME == 'the user project common', common.NAME\n"
        "import rampnet.sim\n"
        "env = rampnet.sim.parallel_env('single')\n"
        "obs, infos = env.reset(seed=1)\n"
        "actions = {a: env.action_space(a).sample() for a in env.agents}\n"
        "obs, rewards, terms, truncs, infos = env.step(actions)\n"
        "env.close()\n"
        "print('agents', len(obs), 'reward', float(sum(rewards.values())))\n"
    )
    ran = subprocess.run([str(python), "-c", env_code], cwd=work, capture_output=True, text=True,
                         timeout=600)  # fmt: skip
    assert ran.returncode == 0, ran.stderr
    assert ran.stdout.startswith("agents 1 "), ran.stdout
    rampnet_cmd = _venv_python(python.parent.parent).parent / "rampnet"
    out = work / "results"
    ran = subprocess.run([str(rampnet_cmd), "compare", "--scenario", "single", "--controllers",
                          "none,alinea", "--duration", "480", "--burn-in", "240", "--no-progress",
                          "--out", str(out)], cwd=work, capture_output=True, text=True,
                         timeout=600)  # fmt: skip
    assert ran.returncode == 0, ran.stderr
    with (out / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["controller"] for r in rows] == ["none", "alinea"]
    assert all(float(r["tts_veh_h"]) > 0 for r in rows)
