"""``check`` and ``run`` agree: what one refuses the other refuses, before anything is written,
with one line naming the file, the key, the value and what was expected; what cannot succeed is a
warning in both, and in ``outcome.json``."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from swarmlink import scenario
from swarmlink.cli import main
from swarmlink.laws.geo import LocalFrame
from swarmlink.run.folders import default_out
from swarmlink.run.preflight import MAX_UNITS, preflight

DEFAULT = (Path(scenario.__file__).parent.parent / "data" / "default_scenario.toml").read_text()


def _edit(text: str, key: str, value: str) -> str:
    """The first ``key = ...`` line at the start of a line given ``value``."""
    out, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text, count=1)
    assert n == 1, key
    return out


def _in_units(text: str, key: str, value: str) -> str:
    head, _, tail = text.partition("[units]")
    return head + "[units]" + _edit(tail, key, value)


REFUSED = {
    "self-intersecting points": (
        _edit(_edit(DEFAULT, "shape", "{ a = 5 }").replace(
            "shape = { a = 5 } ", "points = [[0, 0], [300, 300], [300, 0], [0, 300]]"),
            "rotation_deg", "0.0").replace("rotation_deg = 0.0 ", ""),
        "areas[0].points: field: not a simple closed contour"),
    "an aircraft JSBSim lacks": (_in_units(DEFAULT, "aircraft", '"cessna9000"'),
                                 "units.aircraft = 'cessna9000': no JSBSim aircraft"),
    "an airspeed outside the envelope": (_in_units(DEFAULT, "airspeed_m_s", "80.0"),
                                         "units.airspeed_m_s = 80: expected minisgs's envelope"),
    "an area the guard empties": (
        _edit(_edit(_edit(DEFAULT, "units", "20"), "shape", "{ a = 4, b = 1, c = 0, d = 10, K = 1000 }"),
              "guard_m", "35.0"),
        "controller.guard_m = 35: field: nothing (or several pieces) left after an inset"),
    "an area the automatic guard empties": (
        _edit(_edit(DEFAULT, "units", "20"), "shape", "{ a = 4, b = 1, c = 0, d = 4, K = 1000 }"),
        "controller.guard_m = 15 (auto, from [units]): field: nothing (or several pieces) left"),
    "more units than ids": (_edit(DEFAULT, "units", "500"),
                            f"500 units in all; at most {MAX_UNITS} fit"),
    "a controller rate no vehicle reads": (_edit(DEFAULT, "rate_hz", "1e6"),
                                           "controller.rate_hz: expected a finite number > 0 and ≤ 50"),
}


@pytest.mark.parametrize("text, message", REFUSED.values(), ids=REFUSED.keys())
def test_check_and_run_refuse_alike_and_run_writes_nothing(text, message, tmp_path, capsys):
    file = tmp_path / "bad.toml"
    file.write_text(text)
    assert main(["check", str(file)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{file}: ") and message in err and "\n" not in err, err
    out = tmp_path / "run"
    assert main(["run", str(file), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"swarmlink run: {file}: " + err.split(f"{file}: ", 1)[1] and message in err
    assert "Traceback" not in err and "\n" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing written


def _warnings(text: str, tmp_path: Path, capsys) -> list[str]:
    file = tmp_path / "warn.toml"
    file.write_text(text)
    assert main(["check", str(file)]) == 0
    return [line for line in capsys.readouterr().out.splitlines() if line.startswith("warning: ")]


def test_a_release_out_of_glide_range_is_a_warning_in_check_run_and_outcome(tmp_path, capsys):
    low = _in_units(_in_units(DEFAULT, "alt_m", "0.5"), "layer_m", "0").replace(
        "freeze_alt_m = 15.0", "freeze_alt_m = 0.2"
    )  # one layer: every unit as low
    (w,) = _warnings(low, tmp_path, capsys)
    assert "units.alt_m = 0.5" in w and "glides about 6 m" in w and "land short" in w
    out = tmp_path / "run"
    assert main(["run", str(tmp_path / "warn.toml"), "--out", str(out), "--quiet"]) == 0
    assert f"swarmlink run: warning: {w[len('warning: '):]}" in capsys.readouterr().err
    result = json.loads((out / "outcome.json").read_text())
    assert result["warnings"] == [w[len("warning: "):]]
    assert result["metrics"]["inside_fraction"] == 0.0  # and indeed: every unit landed short


def test_a_release_50_km_away_is_a_warning(tmp_path, capsys):
    (w,) = _warnings(_in_units(DEFAULT, "release_center_m", "[-50000.0, 0.0]"), tmp_path, capsys)
    assert "glides about 3319 m" in w and "released 4977" in w


def test_an_area_far_from_the_origin_is_a_warning(tmp_path, capsys):
    """A GeoJSON area about 16 000 km from the origin (a wrong sign of the origin's latitude)."""
    frame = LocalFrame(37.80, 144.96)  # north, where the scenario's origin is south
    lat, lon, _ = frame.to_geodetic([0, 400, 400, 0, 0], [0, 0, 300, 300, 0])
    (tmp_path / "far.geojson").write_text(
        json.dumps({"type": "Polygon", "coordinates": [np.c_[lon, lat].tolist()]}))
    text = _edit(DEFAULT, "shape", "{ a = 5 }").replace("shape = { a = 5 } ", 'geojson = "far.geojson"')
    text = text.replace("rotation_deg = 0.0 ", "").replace("center_m = [0.0, 0.0] ", "")
    warnings = _warnings(text, tmp_path, capsys)
    far = [w for w in warnings if "from the origin" in w]
    assert len(far) == 1 and "area 'field' reaches" in far[0], warnings
    km = re.search(r"reaches (\d+) km from the origin", far[0])
    assert km is not None and int(km.group(1)) > 5000  # its outline, on the origin's tangent plane


def test_a_hundred_layers_are_a_warning_that_names_the_shared_layers(tmp_path, capsys):
    """docs/theory.md §17: 100 units one layer each, 15 m apart from 260 m, span 1485 m."""
    hundred = _edit(DEFAULT, "units", "100")
    (w,) = _warnings(hundred, tmp_path, capsys)
    assert 'units.layers = "each": 100 units in layers 15 m apart span 1485 m' in w
    assert "6.7× as far as the lowest" in w and "units.layers = L" in w
    assert _warnings(_in_units(hundred, "layers", "12"), tmp_path, capsys) == []


def test_the_default_passes_without_warnings():
    pre = preflight(scenario.default())
    assert pre.warnings == [] and len(pre.guarded) == 1


def test_the_default_folder_carries_the_files_stem(tmp_path):
    file = tmp_path / "c-shape.toml"
    file.write_text(DEFAULT)
    assert default_out(scenario.load(file)) == Path("runs/c-shape-fast-seed1")
    assert default_out(scenario.default()) == Path("runs/default-fast-seed1")
    assert math.isfinite(scenario.default().units.alt_m)
