"""benchmarks/soak.py: a real distributed run on `single` watched from outside, its accounting
(which must catch a lost step, a rate gone missing and a held rate that moved) and the memory
growth it computes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from rampnet.networks import load_scenario

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
_MODEL = Path(__file__).resolve().parents[2] / "examples" / "models" / "single_dmdc.json"
sys.path.insert(0, str(_BENCH))

from soak_analysis import account_steps, memory_per_period, targets  # noqa: E402


@pytest.fixture(scope="module")
def soak(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 30-min `single` run (DMD-MPC), paced to 0.5 s a step, periods of 10 simulated min."""
    out = tmp_path_factory.mktemp("soak")
    done = subprocess.run(
        [sys.executable, str(_BENCH / "soak.py"), "--scenario", "single",
         "--controller", f"dmd-mpc:{_MODEL}", "--duration", "1800", "--burn-in", "360",
         "--period", "600", "--every", "0.5", "--launch-arg=--pace=0.5", "--quiet",
         "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return out


def _scenario():  # the soak's scenario, as the script built it
    return load_scenario("single").with_control(duration_s=1800.0, burn_in_s=360.0)


def test_soak_samples_every_process_through_the_run(soak: Path) -> None:
    samples = pd.read_csv(soak / "soak_samples.csv")
    assert {"launcher", "bridge", "coordinator", "agent:M1"} <= set(samples["role"])
    bridge = samples[samples["role"] == "bridge"]
    # Seen from the first periods to the last, with SUMO's vehicles counted beside the memory.
    assert bridge["sim_t_s"].min() < 1200 and bridge["sim_t_s"].max() >= 1800
    stepping = bridge[bridge["vehicles"].notna()]  # after start-up: SUMO loaded, steps out
    assert len(stepping) >= 3 and (stepping["rss_mib"] > 100).all()
    memory = pd.read_csv(soak / "soak_memory.csv", index_col="role")
    assert {"period_1", "period_2", "period_3", "period_4"} <= set(memory.columns)
    latency = pd.read_csv(soak / "soak_latency.csv", index_col="period")
    assert latency["steps"].sum() == 15 and (latency["latency_p99_s"] < 3.0).all()
    doc = json.loads((soak / "soak.json").read_text())
    assert doc["exit_code"] == 0 and doc["accounting"]["steps_recorded"] == 15
    assert doc["targets"]["nothing_lost"] == {"problems": 0, "steps_without_rate": 0, "met": True}
    # The agents and the coordinator of a 30-min run do not grow (a leak of a few MiB would).
    for role in ("coordinator", "agent:M1"):
        assert abs(memory.loc[role, "growth_pct"]) < 10.0, memory.loc[role]
    assert (soak / "soak.png").stat().st_size > 10_000 and (soak / "soak.md").is_file()


def test_accounting_catches_a_lost_step_a_missing_rate_and_a_moved_hold(
    soak: Path, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    shutil.copytree(soak / "run", run)
    steps = run / "bridge" / "steps.jsonl"
    lines = steps.read_text().splitlines()
    records = [json.loads(line) for line in lines]
    records[3]["measurement"]["rate_veh_h"][0] = float("nan")  # a rate gone missing
    records[5]["sources"][0] = "hold"  # "held", yet its rate differs from the step before
    records[5]["measurement"]["rate_veh_h"][0] = records[4]["measurement"]["rate_veh_h"][0] + 50
    del records[8]  # a lost step
    steps.write_text("\n".join(json.dumps(r) for r in records) + "\n")
    accounting = account_steps(run, _scenario())
    assert accounting["missing_steps"] == [records[7]["measurement"]["k"] + 1]
    assert accounting["steps_without_rate"] == 1
    assert accounting["holds_changed"] == 1
    # The results files still hold the true rates and sources: every altered step differs.
    assert accounting["results_mismatch"] >= 3
    assert accounting["coordinator"]["lost"] == 0
    memory = pd.read_csv(soak / "soak_memory.csv", index_col="role")
    latency = pd.read_csv(soak / "soak_latency.csv", index_col="period")
    assert targets(memory, latency, accounting)["nothing_lost"]["met"] is False


def test_memory_growth_is_judged_after_the_first_period_while_the_bridge_runs() -> None:
    rows = []
    for wall, t, rss in [(0, 100, 100.0), (1, 3000, 104.0), (2, 4000, 108.0), (3, 8000, 112.0)]:
        rows.append({"wall_s": wall, "role": "coordinator", "pid": 7, "sim_t_s": t, "rss_mib": rss})
        rows.append({"wall_s": wall, "role": "bridge", "pid": 8, "sim_t_s": t, "rss_mib": 200.0})
    # After the bridge has gone the launcher builds the results: not part of the day.
    rows.append({"wall_s": 4, "role": "coordinator", "pid": 7, "sim_t_s": 8000, "rss_mib": 500.0})
    memory = memory_per_period(pd.DataFrame(rows), 3600.0)
    row = memory.loc["coordinator"]
    assert row["first_mib"] == 104.0 and row["later_max_mib"] == 112.0
    assert row["growth_pct"] == pytest.approx(100 * (112 / 104 - 1))
    assert row["results_peak_mib"] == 500.0 and memory.loc["bridge", "growth_pct"] == 0.0
    latency = pd.DataFrame({"steps": [30, 30], "latency_p99_s": [0.02, 0.05]}, index=[1, 2])
    nothing = {"missing_steps": [], "duplicate_steps": [], "torn_lines": 0,
               "steps_without_rate": 0, "holds_changed": 0, "results_mismatch": 0,
               "coordinator": {"lost": 0}}  # fmt: skip
    verdict = targets(memory, latency, nothing)
    assert verdict["memory"]["met"] is True  # 7.7 % < 10 %
    assert verdict["latency_p99"]["ratio"] == pytest.approx(2.5)
    assert verdict["latency_p99"]["met"] is False
