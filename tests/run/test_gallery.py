"""The scenario gallery (``scenarios/``) flown in fast mode, seed 1, against what the README promises.

The 100-unit swarm is left to ``scripts/gallery.py``: in fast mode it takes longer than the whole
test budget (README, "Scenario gallery").
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from swarmlink import scenario

GALLERY = Path(__file__).resolve().parents[2] / "scenarios"
IN_TESTS = ("c_shape", "l_shape", "strip", "two_areas", "two_obstacles", "thesis_34")


@pytest.fixture(scope="module")
def gallery(tmp_path_factory) -> dict[str, dict]:
    out = tmp_path_factory.mktemp("gallery")

    def fly(stem: str) -> tuple[str, dict]:
        folder = out / stem
        subprocess.run([sys.executable, "-m", "swarmlink", "run", str(GALLERY / f"{stem}.toml"),
                        "--mode", "fast", "--seed", "1", "--out", str(folder), "--quiet"],
                       check=True, timeout=1500)
        return stem, json.loads((folder / "outcome.json").read_text())

    longest_first = sorted(IN_TESTS, key=lambda stem: stem != "thesis_34")  # 6 min of the ~13
    with ThreadPoolExecutor(2) as pool:  # two cores: the long one beside the five short ones
        return dict(pool.map(fly, longest_first))


def test_the_gallery_holds_every_scenario_the_readme_shows():
    assert sorted(p.stem for p in GALLERY.glob("*.toml")) == sorted((*IN_TESTS, "swarm_100"))
    for path in GALLERY.glob("*.toml"):
        assert scenario.load(path).n_units >= 10, path  # each one loads and is a swarm


@pytest.mark.slow
@pytest.mark.parametrize("stem", IN_TESTS)
def test_a_gallery_scenario_lands_inside_and_apart_on_the_ground_and_in_the_air(gallery, stem):
    result = gallery[stem]
    m, d_0 = result["metrics"], result["scenario"]["controller"]["d_0_m"]
    assert m["inside_fraction"] == 1.0 and m["units_lost"] == 0
    assert not any(u["in_obstacle"] for u in result["units"])
    assert m["min_separation_m"] >= d_0
    assert m["min_air_separation_m"] >= d_0  # altitude layers (docs/theory.md §17)
    assert result["problems"] == []  # and the outcome agrees that nothing went wrong


@pytest.mark.slow
@pytest.mark.parametrize("stem", IN_TESTS)
def test_a_gallery_scenario_spreads_near_the_best_placement(gallery, stem):
    m = gallery[stem]["metrics"]
    assert m["cvt_ratio"] <= 1.3 and m["hex_ratio"] >= 0.6  # the gallery's promise (README)


@pytest.mark.slow
def test_the_thesis_34_unit_swarm_switches_stage_and_spreads(gallery):
    """§4.5.1's 34 units and weights as gliders from a ring 2.2 km out at 400 m: the stage switch
    happens on evidence, before the fallback, and the spread reaches hex 0.65 (under the thesis'
    all-on-air CDMA medium it delivered 0.41 of the packets and reached 0.53)."""
    result = gallery["thesis_34"]
    m = result["metrics"]
    assert m["stage_switch_t_s"] is not None and m["stage_switch_t_s"] < m["switch_by_s"]
    assert m["inside_fraction"] == 1.0 and m["hex_ratio"] >= 0.65
