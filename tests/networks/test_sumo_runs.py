"""Raw libsumo runs of the built networks (each in its own process)."""

from __future__ import annotations

import pytest

from .conftest import probe


def test_single_smoke(built):
    out = probe(built["single"].path, "--mode", "dark", "--end", "300")
    assert out["departed"] > 300  # about 5300 veh/h for 300 s
    assert out["t"] == [120, 240]
    assert out["flow"]["S1"][-1] > 1000.0  # the loops count vehicles


def test_single_merge_smoke(built):
    out = probe(built["single:merge"].path, "--mode", "fixed", "--rate", "900", "--end", "300")
    assert out["departed"] > 300
    assert out["flow"]["S1"][-1] > 1000.0


def test_single_meter_discharges_its_rate_and_dark_congests(built):
    """The two properties the single scenario exists for (see networks/single.py)."""
    path = built["single"].path
    dark = probe(path, "--mode", "dark")
    metered = probe(path, "--mode", "fixed", "--rate", "600")
    # A commanded 600 veh/h discharges 600 +- 5 % (a standing queue forms on the ramp).
    assert metered["discharge_veh_h"]["M1"] == pytest.approx(600.0, rel=0.05)
    # Dark: the queue from the downstream bottleneck spills back over S1.
    late = slice(-8, None)  # the last 16 minutes
    dark_occ = dark["occupancy"]["S1"][late]
    metered_occ = metered["occupancy"]["S1"][late]
    assert max(dark_occ) > 20.0
    assert sum(dark_occ) / len(dark_occ) > 20.0
    assert sum(metered_occ) / len(metered_occ) < sum(dark_occ) / len(dark_occ) - 5.0


@pytest.mark.slow
def test_glendale_congests_dark_and_less_with_meters_at_600(built):
    """The full 5400 s glendale run, twice (several minutes)."""
    path = built["glendale"].path
    dark = probe(path, "--mode", "dark", timeout=1800)
    metered = probe(path, "--mode", "fixed", "--rate", "600", timeout=1800)
    analysis = slice(15, None)  # after the 30 min burn-in

    def mean_occ(out):
        vals = [v for series in out["occupancy"].values() for v in series[analysis]]
        return sum(vals) / len(vals)

    assert dark["vehicles"][-1] > 1.5 * dark["vehicles"][14]  # the network fills up
    assert mean_occ(dark) > 20.0
    assert mean_occ(metered) < mean_occ(dark) - 8.0
