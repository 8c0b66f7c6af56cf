"""The run's pictures: plot.png and timeline.png for every run, the film on request; each drawn
from what the run recorded (tracks, CAN log, outcome)."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import pytest
from PIL import Image

from swarmlink import scenario
from swarmlink.run import pictures
from swarmlink.run.fast import FastSwarm
from swarmlink.run.recording import Recorder
from swarmlink.run.scoring import lost_units, outcome


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory):
    """Three units, the first 60 s of flight: tracks, CAN log and a scored outcome."""
    out = tmp_path_factory.mktemp("pictures")
    scn = scenario.default().with_overrides(units=3)
    scn = dataclasses.replace(scn, time_limit_s=60.0)
    rec = Recorder(out, scn)
    swarm = FastSwarm(scn, rec)
    duration = swarm.run()
    swarm.close()
    rec.close()
    return scn, rec, outcome(scn, rec, swarm.hub.counters(), duration, lost_units(rec, set())), out


def test_titles_say_mode_seed_and_the_outcome_in_words(short_run) -> None:
    scn, _, result, _ = short_run
    head, outcome_line = pictures.title(scn, result).splitlines()
    assert head == "default · fast mode · seed 1"
    pdr = result["metrics"]["packet_delivery_ratio"]
    assert f"packet delivery {pdr:.0%}" in outcome_line and "of 3 deployed" in outcome_line


def test_plot_and_timeline_are_drawn(short_run, tmp_path: Path) -> None:
    scn, rec, result, _ = short_run
    for draw, name in ((pictures.plot, "plot.png"), (pictures.timeline, "timeline.png")):
        path = draw(scn, rec.tracks, result, tmp_path / name)
        with Image.open(path) as im:
            assert im.format == "PNG" and im.size[0] > 600 and im.size[1] > 600
            # not a blank canvas: the areas, paths and panels put many colours on it
            assert len(im.convert("RGB").getcolors(maxcolors=1 << 20)) > 50


def test_the_film_shows_the_swarm_moving_and_its_radio_links(short_run, tmp_path: Path) -> None:
    scn, rec, result, out = short_run
    links = pictures.links_from_can_log(out / "can.blf")
    assert links and all(tx != rx for _, tx, rx in links)  # the medium's delivered verdicts
    path = pictures.animate(scn, rec.tracks, result, out / "can.blf", tmp_path, frames_max=8)
    suffix, _ = pictures.animation_writer()
    assert path.name == f"animation{suffix}" and path.stat().st_size > 10_000
    if suffix == ".gif":  # no ffmpeg here: Pillow's GIF, whose frames we can open
        with Image.open(path) as im:
            assert im.n_frames == 8
            im.seek(0)
            first = im.convert("RGB").tobytes()
            im.seek(7)
            assert im.convert("RGB").tobytes() != first  # the swarm moved


def test_a_run_stopped_before_any_tick_draws_its_pictures_without_a_warning(
    short_run, tmp_path: Path
) -> None:
    scn, _, result, _ = short_run
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib warned of a legend with nothing in it
        for draw, name in ((pictures.plot, "plot.png"), (pictures.timeline, "timeline.png")):
            assert draw(scn, [], result, tmp_path / name).stat().st_size > 0
