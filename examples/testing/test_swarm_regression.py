"""Worked example 3 (docs/testing.md): a whole swarm as a regression test on a scenario file."""

from __future__ import annotations

from pathlib import Path

from swarmlink.testing.swarm import assert_all_inside

SCENARIO = Path(__file__).with_name("small_swarm.toml")
D_0_M = 10.0  # the scenario's operational diameter (its [controller] default)


def test_the_small_swarm_lands_inside_and_spread(swarmlink_swarm):
    run = swarmlink_swarm(SCENARIO, mode="fast", seed=1)
    assert_all_inside(run)
    m = run.metrics
    assert m["min_separation_m"] >= D_0_M
    # 0.6: above a random drop (about 0.5) and below the 0.75 this scenario gives with seed 1;
    # a change that breaks the spread fails this
    assert m["hex_ratio"] >= 0.6
    assert {"outcome.json", "tracks.csv", "flight.tlog"} <= set(run.paths)
