"""The like-for-like solver table: run on a few recorded glendale states, rebuilt from its CSV."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(_BENCH))  # the script imports its sibling mpc_bench_output
_spec = importlib.util.spec_from_file_location("mpc_like_for_like", _BENCH / "mpc_like_for_like.py")
lfl = importlib.util.module_from_spec(_spec)
sys.modules["mpc_like_for_like"] = lfl  # its dataclasses look their module up
_spec.loader.exec_module(lfl)


SOLVERS = {
    "glendale_sindyc_study": {"rampnet", "ipopt", "casadi_qrqp", "casadi_osqp"},
    "glendale_dmdc_rampnet": {"rampnet", "ipopt", "casadi_qrqp"},
}


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _table_rows(text: str, case: str) -> dict[str, list[str]]:
    """The main table's cells per solver of one case."""
    out = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 11 and cells[0] == case:
            out[cells[2]] = cells
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("lfl")
    argv = sys.argv
    sys.argv = ["mpc_like_for_like.py", "--cases", "glendale_sindyc_study,glendale_dmdc_rampnet",
                "--limit", "3", "--out", str(out)]  # fmt: skip
    try:
        lfl.main()
    finally:
        sys.argv = argv
    return out


def test_every_solver_solves_every_state_three_times_against_one_reference(run: Path) -> None:
    states = _rows(run / "states.csv")
    reference = _rows(run / "reference.csv")
    for case in ("glendale_sindyc_study", "glendale_dmdc_rampnet"):
        rows = [r for r in states if r["case"] == case]
        solvers = {r["solver"] for r in rows}
        assert solvers == SOLVERS[case]
        assert len(rows) == len(solvers) * 3
        refs = {r["state"]: float(r["reference_merit"]) for r in reference if r["case"] == case}
        for r in rows:
            merits = [float(v) for v in r["merits"].split()]
            assert len(merits) == 3 and all(float(r[f"t{j}_ms"]) > 0 for j in (1, 2, 3))
            assert float(r["reference_merit"]) == refs[r["state"]]
            # the stored gap and match are those of the stored merits
            gap = max(lfl.rel_gap(m, refs[r["state"]]) for m in merits)
            assert float(r["rel_gap"]) == pytest.approx(gap, rel=1e-9, abs=1e-15)
            assert (r["matched"] == "True") == (gap <= 1e-4)
            # the reference is the lowest tight merit: nobody's tight solve is below it
            tight = [r2 for r2 in reference if r2["case"] == case and r2["state"] == r["state"]]
            lows = [float(tight[0][f"{s}_tight_merit"]) for s in solvers]
            assert min(lows) >= refs[r["state"]] - 1e-12 * abs(refs[r["state"]])
    # the rampnet preset's problem carries its queues: 8 stations + 6 queues, and wait rows
    run_info = json.loads((run / "run.json").read_text())
    assert run_info["cases"] == ["glendale_sindyc_study", "glendale_dmdc_rampnet"]
    assert set(run_info["case_wall_s"]) == set(run_info["cases"])
    info = run_info["case_info"]
    study, ramp = info["glendale_sindyc_study"], info["glendale_dmdc_rampnet"]
    assert (study["state_size"], study["meters"], study["rampnet_solver"]) == (8, 6, "SQPMPC")
    assert not study["ramp_queues"] and not study["wait_rows"]
    assert (ramp["state_size"], ramp["meters"], ramp["rampnet_solver"]) == (14, 6, "LinearMPC")
    assert ramp["wait_rows"] and ramp["ramp_queues"]


def test_calibration_picks_the_loosest_setting_that_matches_as_often_as_the_best(run: Path) -> None:
    cal = _rows(run / "calibration.csv")
    for case in ("glendale_sindyc_study", "glendale_dmdc_rampnet"):
        for solver in SOLVERS[case]:
            rows = [r for r in cal if r["case"] == case and r["solver"] == solver]
            assert rows[-1]["setting"] == "tight"
            chosen = [i for i, r in enumerate(rows) if r["chosen"] == "True"]
            assert len(chosen) == 1
            best = max(int(r["matched"]) for r in rows)
            assert int(rows[chosen[0]]["matched"]) == best
            assert all(int(r["matched"]) < best for r in rows[: chosen[0]])


def test_the_table_is_rebuilt_from_the_stored_csv_and_recounts_the_matches(run: Path) -> None:
    written = (run / "table.md").read_text(encoding="utf-8").strip()
    assert lfl.table_from(run) == written
    states = _rows(run / "states.csv")
    case = "glendale_sindyc_study"
    before = _table_rows(written, case)
    assert set(before) == {"rampnet", "ipopt", "casadi_qrqp", "casadi_osqp"}
    # push one timed solve of IPOPT 1 % above the reference: the rebuilt table counts one
    # match fewer (the count comes from the stored merits, not from a stored flag)
    target = next(r for r in states if r["case"] == case and r["solver"] == "ipopt"
                  and r["matched"] == "True")  # fmt: skip
    merits = target["merits"].split()
    was = float(merits[1])
    merits[1] = repr(float(target["reference_merit"]) * 1.01)
    target["merits"] = " ".join(merits)
    with open(run / "states.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(states[0]))
        writer.writeheader()
        writer.writerows(states)
    try:
        after = _table_rows(lfl.table_from(run), case)
        matched = lambda cells: int(cells[4].split("/")[0])  # noqa: E731
        assert matched(after["ipopt"]) == matched(before["ipopt"]) - 1
        assert matched(after["rampnet"]) == matched(before["rampnet"])
        # a looser accuracy bar (2 %) counts it again
        loose = _table_rows(lfl.table_from(run, rel_tol=0.02), case)
        assert matched(loose["ipopt"]) >= matched(before["ipopt"])
    finally:
        merits[1] = repr(was)
        target["merits"] = " ".join(merits)
        with open(run / "states.csv", "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(states[0]))
            writer.writeheader()
            writer.writerows(states)
    # the speed ratio column is IPOPT's median over the solver's
    rows = [r for r in states if r["case"] == case]
    med = {s: sorted(float(r["median_ms"]) for r in rows if r["solver"] == s)[1]
           for s in ("rampnet", "ipopt")}  # fmt: skip
    assert before["rampnet"][7] == f"{med['ipopt'] / med['rampnet']:.2f}×"
