"""The swarm's radio at scale, end to end in fast mode (slow): the airtime medium keeps delivering
as N grows, where the thesis' all-on-air CDMA case does not (docs/theory.md §20, §22)."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmlink import scenario
from swarmlink.run.fast import run_fast


@pytest.mark.slow
def test_fifty_units_deliver_95_percent_of_their_datagrams(tmp_path: Path, scenario_text) -> None:
    """50 units from a 60 m grid (420 m square), default radio, no loss: the first 30 s of flight,
    the gathering, when the swarm is most spread out. The issue's target is ≥ 0.95; bench/pdr.py
    prints the table at N = 12, 25, 50, 100 (README, the swarm network)."""
    text = scenario_text(units="50", release='"grid"', layer_m="0.0", time_limit_s="30.0")
    result = run_fast(scenario.loads(text, "fifty.toml"), tmp_path / "run", progress=False)
    m = result["metrics"]
    assert m["packets_delivered"] > 50 * 49 * 30  # both streams (2 Hz) reached most peers
    assert m["packet_delivery_ratio"] >= 0.95, m["packet_delivery_ratio"]
