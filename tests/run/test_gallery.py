"""The scenario gallery (``scenarios/``) flown in fast mode, seed 1, against what the README promises.

Here: the C (non-convex, its centroid outside), the two areas and the two obstacles, the three
cases a user steps to first off the default field. The L and the strip (the same non-convex and
narrow-area paths as the C's arms, 12.6 of the five's 42.8 thousand unit-sim-seconds) are left to
``scripts/gallery.py`` with the 100-unit swarm (24–36 min a seed here) and the 34-unit
``thesis_34`` (12 min, also ``scripts/thesis34.py``), for the 30 min CI budget; their figures are
in the README ("Scenario gallery").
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
IN_TESTS = ("c_shape", "two_areas", "two_obstacles")
IN_SCRIPT = ("l_shape", "strip", "thesis_34", "swarm_100")


@pytest.fixture(scope="module")
def gallery(tmp_path_factory) -> dict[str, dict]:
    out = tmp_path_factory.mktemp("gallery")

    def fly(stem: str) -> tuple[str, dict]:
        folder = out / stem
        subprocess.run([sys.executable, "-m", "swarmlink", "run", str(GALLERY / f"{stem}.toml"),
                        "--mode", "fast", "--seed", "1", "--out", str(folder), "--quiet"],
                       check=True, timeout=1500)
        return stem, json.loads((folder / "outcome.json").read_text())

    with ThreadPoolExecutor(2) as pool:  # two cores
        return dict(pool.map(fly, IN_TESTS))


def test_the_gallery_holds_every_scenario_the_readme_shows():
    assert sorted(p.stem for p in GALLERY.glob("*.toml")) == sorted(
        (*IN_TESTS, *IN_SCRIPT))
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
