"""The scenario schema: precise errors for bad files, and round trips of good ones."""

import json
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from swarmlink import scenario
from swarmlink.errors import ScenarioError
from swarmlink.laws.analysis import suggest_params, thesis_damping
from swarmlink.laws.geo import LocalFrame
from swarmlink.run.preflight import check
from swarmlink.scenario.shapes import APPENDIX_KEYS, POLYGON_POINTS

ORIGIN = """
[origin]
lat_deg = -37.8
lon_deg = 144.96
"""
AREA = """
[[areas]]
units = 12
shape = { a = 5, c = 0.5, d = 60 }
"""
BASE = ORIGIN + AREA


def _loads(text, tmp_path):
    return scenario.loads(text, source="t.toml", base_dir=tmp_path)


# (text, key path the message must start with, fragment it must contain)
BAD = [
    # wrong type: a string where an integer is expected
    pytest.param(ORIGIN + '[[areas]]\nunits = "12"\nshape = { a = 5, d = 60 }\n',
                 "areas[0].units", "expected an integer ≥ 1, got '12'", id="units-str"),
    # wrong type: a bool is not a number
    pytest.param(BASE + "[scenario]\nspeedup = true\n", "scenario.speedup",
                 "expected a finite number > 0, got true", id="bool-as-number"),
    # wrong type: a float where an integer is expected
    pytest.param(BASE + "[scenario]\nseed = 1.5\n", "scenario.seed",
                 "expected an integer ≥ 0, got 1.5", id="seed-float"),
    # wrong type: a string where a bool is expected
    pytest.param(BASE + '[outputs]\ntlog = "yes"\n', "outputs.tlog",
                 "expected true or false, got 'yes'", id="bool-str"),
    # guard_m: "auto" or metres
    pytest.param(BASE + '[controller]\nguard_m = "wide"\n', "controller.guard_m",
                 "expected \"auto\" or a number of metres ≥ 0, got 'wide'", id="guard-word"),
    pytest.param(BASE + "[units]\norbit_radius_m = 0.5\n", "units.orbit_radius_m",
                 "expected a finite number ≥ 1 and ≤ 10000, got 0.5", id="orbit-small"),
    # NaN is never a valid number
    pytest.param(BASE + "[scenario]\nspeedup = nan\n", "scenario.speedup", "got nan", id="nan"),
    # inf only where the schema says so (d_c_m, range_m)
    pytest.param(BASE + "[scenario]\ntime_limit_s = inf\n", "scenario.time_limit_s",
                 "expected a finite number > 0, got inf", id="inf-not-allowed"),
    # negative unit count
    pytest.param(ORIGIN + "[[areas]]\nunits = -3\nshape = { a = 5, d = 60 }\n",
                 "areas[0].units", "expected an integer ≥ 1, got -3", id="units-negative"),
    # latitude out of range
    pytest.param("[origin]\nlat_deg = 95\nlon_deg = 0\n" + AREA, "origin.lat_deg",
                 "expected a finite number ≥ -90 and ≤ 90, got 95", id="lat-range"),
    # packet loss must be below 1
    pytest.param(BASE + "[radio]\npacket_loss = 1.0\n", "radio.packet_loss",
                 "≥ 0 and < 1, got 1.0", id="loss-range"),
    # medium values must be numbers
    pytest.param(BASE + '[radio]\nmedium = { sigma_db = "4" }\n', "radio.medium.sigma_db",
                 "expected a number", id="medium-str"),
    # medium keys are ChannelParams fields, checked on load (not first when the medium is built)
    pytest.param(BASE + "[radio]\nmedium = { gamma_tt = 0.1 }\n", "radio.medium",
                 "unknown key(s) ['gamma_tt']", id="medium-key"),
    # a CCA threshold at the noise floor would never find the channel clear
    pytest.param(BASE + "[radio]\nmedium = { cca_dbm = -100.0 }\n", "radio.medium.cca_dbm",
                 "not above the noise floor", id="cca-floor"),
    # a tlog's dates are UTC: a date-time without an offset, or none at all, is refused
    pytest.param(BASE + "[scenario]\nstart_utc = 2026-01-01T00:00:00\n", "scenario.start_utc",
                 "has no UTC offset: add Z", id="start-local"),
    pytest.param(BASE + '[scenario]\nstart_utc = "yesterday"\n', "scenario.start_utc",
                 "expected an ISO 8601 date-time, got 'yesterday'", id="start-str"),
    pytest.param(BASE + "[scenario]\nstart_utc = 2026\n", "scenario.start_utc",
                 "expected a date-time such as 2026-01-01T00:00:00Z, got 2026", id="start-int"),
    # the MAC is one of two
    pytest.param(BASE + '[radio]\nmac = "aloha"\n', "radio.mac", "expected one of csma, cdma",
                 id="mac-choice"),
    # the swarm network is a mesh: a client-server law is refused on load, by check as by run
    pytest.param(BASE + '[radio]\nlaw = "centralised_linear"\n', "radio.law",
                 "mesh of peers", id="law-not-mesh"),
    # a choice outside the allowed set
    pytest.param(BASE + '[controller]\noutput = "speed"\n', "controller.output",
                 "expected one of velocity, attitude, position, got 'speed'", id="bad-choice"),
    # a misspelt choice gets a suggestion
    pytest.param(BASE + '[scenario]\nmode = "sitll"\n', "scenario.mode",
                 "did you mean 'sitl'?", id="choice-typo"),
    # unknown key, with the closest allowed one and the list
    pytest.param(BASE + '[controller]\nouput = "position"\n', "controller.ouput",
                 "unknown key; did you mean 'output'? allowed: output, rate_hz,", id="unknown-key"),
    # unknown top-level table
    pytest.param(BASE + "[radios]\nlaw = 'direct'\n", "radios", "did you mean 'radio'?",
                 id="unknown-table"),
    # unknown Appendix I parameter
    pytest.param(ORIGIN + "[[areas]]\nunits = 3\nshape = { a = 5, d = 60, e = 1 }\n",
                 "areas[0].shape.e", "allowed: a, b, c, d, K", id="unknown-shape-key"),
    # missing required key
    pytest.param("[origin]\nlon_deg = 0\n" + AREA, "origin.lat_deg", "required key missing",
                 id="missing-lat"),
    # missing required table
    pytest.param(AREA, "origin", "required table missing", id="missing-origin"),
    # no areas at all
    pytest.param(ORIGIN, "areas", "required key missing", id="missing-areas"),
    # [areas] written as a table, not an array of tables
    pytest.param(ORIGIN + "[areas]\nunits = 3\n", "areas", "expected an array of tables",
                 id="areas-table"),
    # missing unit count
    pytest.param(ORIGIN + "[[areas]]\nshape = { a = 5, d = 60 }\n", "areas[0].units",
                 "required key missing", id="missing-units"),
    # Appendix I without its size d
    pytest.param(ORIGIN + "[[areas]]\nunits = 3\nshape = { a = 5 }\n", "areas[0].shape.d",
                 "required key missing", id="missing-d"),
    # two shape sources
    pytest.param(BASE + "points = [[0, 0], [1, 0], [0, 1]]\n", "areas[0]",
                 "2 shape sources (shape, points); give exactly one of shape, geojson, csv, points",
                 id="two-sources"),
    # no shape source
    pytest.param(ORIGIN + "[[areas]]\nunits = 3\n", "areas[0]",
                 "no shape source; give exactly one of", id="no-source"),
    # a point list with two points
    pytest.param(ORIGIN + "[[areas]]\nunits = 3\npoints = [[0, 0], [1, 0]]\n", "areas[0].points",
                 "expected an array of at least 3", id="two-points"),
    # rotation only applies to Appendix I shapes
    pytest.param(ORIGIN + "[[areas]]\nunits = 3\npoints = [[0, 0], [9, 0], [0, 9]]\n"
                 "rotation_deg = 10\n", "areas[0].rotation_deg", "applies to shape",
                 id="rotation-points"),
    # centre offset is a pair
    pytest.param(BASE + "center_m = [1, 2, 3]\n", "areas[0].center_m",
                 "expected [east, north] metres", id="center-3"),
    # weights table without k_M
    pytest.param(BASE + "weights = { k_A1 = 1, k_A2 = 1, k_R2 = 1 }\n", "areas[0].weights.k_M",
                 "required key missing", id="weights-missing"),
    # weights neither "auto" nor a table
    pytest.param(BASE + 'weights = "suggested"\n', "areas[0].weights",
                 'expected "auto" or a table', id="weights-str"),
    # auto weights cannot be suggested for one unit
    pytest.param(ORIGIN + "[[areas]]\nunits = 1\nshape = { a = 5, d = 60 }\n", "areas[0].units",
                 'weights "auto"', id="auto-one-unit"),
    # two areas with the same name
    pytest.param(BASE + AREA.replace("[[areas]]", '[[areas]]\nname = "area0"'), "areas[1].name",
                 "already the name of areas[0]", id="duplicate-name"),
    # d_c_m ≤ d_0_m
    pytest.param(BASE + "[controller]\nd_0_m = 20\nd_c_m = 20\n", "controller.d_c_m",
                 "expected > d_0_m (20), got 20", id="dc-le-d0"),
    # failsafe_s ≤ own_stale_s
    pytest.param(BASE + "[controller]\nown_stale_s = 2\nfailsafe_s = 2\n", "controller.failsafe_s",
                 "expected > own_stale_s (2), got 2", id="failsafe-le-stale"),
    # a peer held for less time than it takes to count as silent
    pytest.param(BASE + "[controller]\npeer_age_limit_s = 5\npeer_hold_s = 4\n",
                 "controller.peer_hold_s", "expected ≥ peer_age_limit_s (5)", id="hold-lt-age"),
    # switch_by_s neither "auto" nor seconds
    pytest.param(BASE + '[controller]\nswitch_by_s = "never"\n', "controller.switch_by_s",
                 'expected "auto" or a number of seconds > 0 (inf for no fallback), got \'never\'',
                 id="switch-by-str"),
    pytest.param(BASE + "[controller]\nswitch_by_s = 0\n", "controller.switch_by_s",
                 'expected "auto" or a number of seconds > 0', id="switch-by-zero"),
    # freezing above the release altitude, given or by default
    pytest.param(BASE + "[controller]\nfreeze_alt_m = 400\n", "controller.freeze_alt_m",
                 "below the release altitude units.alt_m (260)", id="freeze-above-release"),
    pytest.param(BASE + "[units]\nalt_m = 10\n", "controller.freeze_alt_m",
                 'got 15 (15 when left out; "none" for no freeze stage)', id="freeze-by-default"),
    pytest.param(BASE + '[controller]\nfreeze_alt_m = "off"\n', "controller.freeze_alt_m",
                 'expected a number of metres > 0 or "none", got \'off\'', id="freeze-str"),
    # a GeoJSON file that does not exist
    pytest.param(ORIGIN + '[[areas]]\nunits = 3\ngeojson = "nowhere.geojson"\n',
                 "areas[0].geojson", "file not found: ", id="geojson-missing"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "path", "fragment"), BAD)
def test_bad_input_names_file_key_and_expectation(text, path, fragment, tmp_path):
    with pytest.raises(ScenarioError) as info:
        _loads(text, tmp_path)
    msg = str(info.value)
    assert msg.startswith(f"t.toml: {path}: "), msg
    assert fragment in msg, msg
    assert isinstance(info.value, ValueError)


def test_bad_toml_syntax_names_line_and_column(tmp_path):
    text = BASE + "[units]\nalt_m = \n"  # the value is missing on the last line
    line = len(text.splitlines())
    assert text.splitlines()[-1] == "alt_m = "
    with pytest.raises(ScenarioError, match=rf"^t\.toml: line {line}, column 9: invalid TOML: "):
        _loads(text, tmp_path)


# geometry is checked when contours are built: (shape lines, key path, ContourError text)
BAD_GEOMETRY = [
    # a bow tie: the edges cross
    ("points = [[0, 0], [100, 100], [100, 0], [0, 100]]", "areas[0].points",
     "not a simple closed contour (Self-intersection"),
    # Appendix I with a negative size
    ("shape = { a = 5, d = -1 }", "areas[0].shape", "Appendix I parameter d=-1.0: expected d > 0"),
]  # fmt: skip


@pytest.mark.parametrize(("shape", "path", "fragment"), BAD_GEOMETRY)
def test_bad_geometry_names_key_and_contour_error(shape, path, fragment, tmp_path):
    file = tmp_path / "bad.toml"
    file.write_text(ORIGIN + f"[[areas]]\nunits = 3\n{shape}\n")
    scn = scenario.load(file)  # the schema is fine
    with pytest.raises(ScenarioError) as info:
        scn.contours()
    assert str(info.value).startswith(f"{file}: {path}: ") and fragment in str(info.value)
    ok, msg = check(file)
    assert not ok and msg == str(info.value)


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("not json", "cannot read GeoJSON"),  # not JSON at all
        ('{"type": "Point", "coordinates": [0, 0]}', "expected a GeoJSON Polygon"),  # wrong type
        # a coordinate that is a string
        ('{"type": "Polygon", "coordinates": [[["a", 1], [1, 2], [3, 4]]]}', "not numbers"),
    ],
)
def test_bad_geojson_content_names_key(content, fragment, tmp_path):
    (tmp_path / "f.geojson").write_text(content)
    (tmp_path / "f.toml").write_text(ORIGIN + '[[areas]]\nunits = 3\ngeojson = "f.geojson"\n')
    ok, msg = check(tmp_path / "f.toml")
    assert not ok and msg.startswith(f"{tmp_path / 'f.toml'}: areas[0].geojson: "), msg
    assert fragment in msg, msg


def test_unreadable_file_is_named(tmp_path):
    with pytest.raises(ScenarioError, match=r"missing\.toml: cannot read scenario file"):
        scenario.load(tmp_path / "missing.toml")
    ok, msg = check(tmp_path / "missing.toml")
    assert not ok and "missing.toml" in msg


# --- the default --------------------------------------------------------------------------------
def test_default_is_the_documented_scenario():
    scn = scenario.default()
    assert scn.source == "<default>" and (scn.name, scn.seed, scn.mode) == ("default", 1, "fast")
    assert (scn.speedup, scn.time_limit_s) == (2.0, 900.0)
    assert scn.start_utc.isoformat() == "2026-01-01T00:00:00+00:00"
    assert scn.origin == LocalFrame(-37.80, 144.96, 30.0)
    assert scn.n_units == 12 and len(scn.areas) == 1 and scn.areas[0].weights is None
    shape = scn.areas[0].shape
    assert (shape.kind, shape.a, shape.b, shape.c, shape.d, shape.K) == (
        "appendix_i", 5, 1, 0.5, 60, 1000
    )  # fmt: skip
    u = scn.units
    assert (u.release, u.release_center_m, u.release_spacing_m) == ("line", (-800.0, 0.0), 60.0)
    assert (u.release_heading_deg, u.alt_m, u.airspeed_m_s) == (90.0, 260.0, 12.0)
    assert scn.controller.ref_speed_max_m_s == pytest.approx(0.8 * u.airspeed_m_s)
    ok, summary = check(None)
    assert ok, summary
    assert "12 units" in summary and "stage-1 circle" in summary and "line of 12" in summary


def test_default_file_spells_every_key_out():
    raw = tomllib.loads(
        resources.files("swarmlink").joinpath("data/default_scenario.toml").read_text("utf-8")
    )
    d = scenario.default().to_dict()
    assert set(raw["scenario"]) == {"name", "seed", "mode", "speedup", "time_limit_s", "start_utc"}
    resolved_only = {"guard_from_vehicle"}  # what guard_m = "auto" resolved to, beside the metres
    for table in ("units", "controller", "radio", "outputs"):
        assert set(raw[table]) == set(d[table]) - resolved_only, table
    assert d["controller"]["guard_from_vehicle"] is True and d["controller"]["guard_m"] == 15.0
    assert set(raw["origin"]) == set(d["origin"])
    assert set(raw["areas"][0]) == {"name", "units", "shape", "center_m", "rotation_deg", "weights"}
    assert set(raw["areas"][0]["shape"]) == set(APPENDIX_KEYS)
    assert raw["obstacles"] == []


def test_the_guard_is_where_a_vehicle_may_land_unless_given_in_metres(tmp_path):
    glide = _loads(BASE + "[units]\norbit_radius_m = 20.0\n", tmp_path).controller
    assert (glide.guard_m, glide.guard_from_vehicle) == (15.0, True)  # on its point
    circling = BASE + "[units]\norbit_radius_m = 20.0\nfinal_glide = false\n"
    assert _loads(circling, tmp_path).controller.guard_m == 25.0  # anywhere on its orbit
    velocity = BASE + '[controller]\noutput = "velocity"\n'  # no point to glide onto
    assert _loads(velocity, tmp_path).controller.guard_m == 35.0
    fixed = _loads(BASE + "[controller]\nguard_m = 12.5\n", tmp_path).controller
    assert (fixed.guard_m, fixed.guard_from_vehicle) == (12.5, False)


def test_omitted_tables_take_the_default_files_values(tmp_path):
    bare = _loads(BASE, tmp_path).to_dict()
    full = scenario.default().to_dict()
    for key in ("name", "seed", "mode", "speedup", "time_limit_s", "start_utc"):
        assert bare[key] == full[key], key
    for table in ("units", "radio", "outputs"):
        assert bare[table] == full[table], table
    assert bare["controller"] == full["controller"]  # the freeze too: 15 m, as in the file
    assert bare["areas"][0]["name"] == "area0" and bare["areas"][0]["weights"] == "auto"


def test_to_dict_is_json_and_stable(tmp_path):
    a = scenario.default().to_dict()
    text = json.dumps(a)
    assert text == json.dumps(scenario.default().to_dict())
    back = json.loads(text)
    assert back == a
    assert back["controller"]["d_c_m"] == "inf" and back["radio"]["range_m"] == "inf"
    assert back["origin"] == {"lat_deg": -37.80, "lon_deg": 144.96, "alt_m": 30.0}
    assert list(back)[:3] == ["name", "seed", "mode"] and list(back)[-1] == "source"
    # the same text from a file resolves to the same scenario but for its source
    file = tmp_path / "copy.toml"
    file.write_text(
        resources.files("swarmlink").joinpath("data/default_scenario.toml").read_text("utf-8")
    )
    b = scenario.load(file).to_dict()
    assert b.pop("source") == str(file) and a.pop("source") == "<default>" and a == b


# --- files with GeoJSON, CSV and point areas -----------------------------------------------------
def test_load_geojson_csv_and_points_areas(tmp_path):
    frame = LocalFrame(-37.8, 144.96)
    # a 200 m × 100 m rectangle east of the origin, as lon/lat
    lat, lon, _ = frame.to_geodetic([300, 500, 500, 300, 300], [0, 0, 100, 100, 0])
    (tmp_path / "shapes").mkdir()
    (tmp_path / "shapes" / "field.geojson").write_text(
        json.dumps({"type": "Polygon", "coordinates": [np.c_[lon, lat].tolist()]})
    )
    (tmp_path / "shapes" / "west.csv").write_text("x,y\n-500,0\n-400,0\n-400,50\n-500,50\n")
    file = tmp_path / "multi.toml"
    file.write_text(
        ORIGIN
        + '[[areas]]\nname = "gj"\nunits = 4\ngeojson = "shapes/field.geojson"\n'
        + '[[areas]]\nname = "cs"\nunits = 3\ncsv = "shapes/west.csv"\n'
        + '[[areas]]\nname = "pt"\nunits = 2\npoints = [[0, 0], [300, 0], [300, 200], [0, 200]]\n'
        + "center_m = [0, -400]\n"
        + "[[obstacles]]\nshape = { a = 2, c = 0, d = 10 }\ncenter_m = [400, 50]\n"
        + "[controller]\nguard_m = 15.0\n"  # the default 35 m would leave nothing of the 50 m strip
    )
    scn = scenario.load(file)
    assert scn.areas[0].shape.path == (tmp_path / "shapes" / "field.geojson").resolve()
    assert [a.units for a in scn.areas] == [4, 3, 2] and scn.n_units == 9
    assert list(scn.assignment()) == [0, 0, 0, 0, 1, 1, 1, 2, 2]
    gj, cs, pt = scn.contours()
    # projection round trip is sub-millimetre at this size; 1e-6 relative allows for it
    assert gj.area == pytest.approx(200 * 100, rel=1e-6)
    assert cs.area == pytest.approx(100 * 50) and pt.area == pytest.approx(300 * 200)
    assert pt.winding_number([150 - 300j])[0] == 1 and pt.winding_number([150 + 100j])[0] == 0
    # point-list edges are subdivided: about POLYGON_POINTS contour points, not 4
    assert all(len(c) >= POLYGON_POINTS for c in (gj, cs, pt))
    (obstacle,) = scn.obstacle_contours()
    assert abs(obstacle.centroid - (400 + 50j)) < 1e-6 and obstacle.r_c == pytest.approx(10, 1e-3)
    ok, summary = check(file)
    assert ok, summary
    assert "'gj': 4 units, 20000 m²" in summary and "obstacles: 1" in summary
    assert json.loads(json.dumps(scn.to_dict()))["areas"][0]["shape"]["path"] == str(
        scn.areas[0].shape.path
    )


def test_formation_areas_resolve_weights(tmp_path):
    text = BASE + AREA.replace("units = 12", "units = 4").replace(
        "d = 60 }", "d = 60 }\ncenter_m = [2000, 0]\nweights = { k_A1 = 0.01, k_A2 = 0.04, "
        "k_R2 = 5, k_M = 100, k_O = 2 }"
    ) + "[controller]\nmass_kg = 3\nd_0_m = 12\nd_c_m = 500\n"  # fmt: skip
    scn = _loads(text, tmp_path)
    auto, given = scn.formation_areas()
    # sized for the contour the references are steered into, which is also whose circle is judged
    steered = auto.contour.inset(scn.controller.guard_m)
    suggestion = suggest_params(auto.contour, 12, m=3.0, d_0=12.0, steered=steered, grow_circle=True)
    assert auto.params == suggestion.params.with_(d_c=500.0)
    assert auto.circle == suggestion.circle and given.stage1_circle is None
    p = given.params
    assert (p.k_A1, p.k_A2, p.k_R2, p.k_M, p.k_O, p.k_AC) == (0.01, 0.04, 5, 100, 2, 0)
    assert p.k_F == pytest.approx(thesis_damping(3.0, 0.01, given.contour.length))
    assert (p.m, p.d_0, p.d_c) == (3.0, 12.0, 500.0)


# --- overrides ---------------------------------------------------------------------------------
TWO_AREAS = BASE + AREA.replace("units = 12", "units = 4").replace(
    "d = 60 }", "d = 60 }\ncenter_m = [2000, 0]"
)


@pytest.mark.parametrize(
    ("total", "expected"),
    [
        (30, [23, 7]),  # quotas 22.5 / 7.5: the tie goes to the earlier area
        (32, [24, 8]),  # exact
        (2, [1, 1]),  # quotas 1.5 / 0.5 -> every area keeps one
    ],
)
def test_with_overrides_splits_units_in_proportion(total, expected, tmp_path):
    w = "\nweights = { k_A1 = 1, k_A2 = 1, k_R2 = 1, k_M = 1 }"  # given: one unit per area is fine
    scn = _loads(
        TWO_AREAS.replace("units = 12", "units = 12" + w).replace("units = 4", "units = 4" + w),
        tmp_path,
    )
    out = scn.with_overrides(units=total)
    assert [a.units for a in out.areas] == expected and out.n_units == total
    assert np.bincount(out.assignment()).tolist() == expected
    assert [a.units for a in scn.areas] == [12, 4]  # the original is unchanged


def test_with_overrides_small_total_keeps_one_per_area(tmp_path):
    w = "weights = { k_A1 = 1, k_A2 = 1, k_R2 = 1, k_M = 1 }"
    text = ORIGIN + "".join(
        f"[[areas]]\nunits = {n}\nshape = {{ a = 2, d = 50 }}\ncenter_m = [{400 * i}, 0]\n{w}\n"
        for i, n in enumerate([1, 1, 10])
    )
    scn = _loads(text, tmp_path)
    # quotas 5/12, 5/12, 50/12 -> floors 0, 0, 4; remainder to area 0; area 1 takes one from area 2
    assert [a.units for a in scn.with_overrides(units=5).areas] == [1, 1, 3]
    with pytest.raises(
        ScenarioError, match=r"^t\.toml: units \(override\): expected an integer ≥ 3"
    ):
        scn.with_overrides(units=2)


def test_with_overrides_validates(tmp_path):
    scn = _loads(TWO_AREAS, tmp_path)
    out = scn.with_overrides(seed=7, mode="sitl", speedup=20)
    assert (out.seed, out.mode, out.speedup) == (7, "sitl", 20.0)
    with pytest.raises(ScenarioError, match=r"^t\.toml: scenario\.seed: expected an integer ≥ 0"):
        scn.with_overrides(seed=-1)
    with pytest.raises(
        ScenarioError, match=r"^t\.toml: scenario\.mode: expected one of fast, sitl"
    ):
        scn.with_overrides(mode="slow")
    with pytest.raises(ScenarioError, match=r"^t\.toml: scenario\.speedup: expected a finite"):
        scn.with_overrides(speedup=0)
    # auto weights need two units per area: 3 units over 12 + 4 would leave the second with one
    with pytest.raises(ScenarioError, match=r"^t\.toml: areas\[1\]\.units: weights \"auto\""):
        scn.with_overrides(units=3)


# --- release patterns --------------------------------------------------------------------------
def _nearest(z):
    d = np.abs(z[:, None] - z[None, :])
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


@pytest.mark.parametrize("n", [1, 2, 12, 30])
@pytest.mark.parametrize("heading", [0.0, 90.0, 217.0])
def test_line_release_is_abreast_with_the_spacing(n, heading, tmp_path):
    text = ORIGIN + AREA.replace("units = 12", f"units = {n}") + (
        f"weights = {{ k_A1 = 1, k_A2 = 1, k_R2 = 1, k_M = 1 }}\n[units]\nrelease_spacing_m = 45\n"
        f"release_center_m = [100, -50]\nrelease_heading_deg = {heading}\n"
    )  # fmt: skip
    scn = _loads(text, tmp_path)
    z = scn.release_positions()
    assert z.shape == (n,) and np.unique(z).size == n
    assert abs(z.mean() - (100 - 50j)) < 1e-9
    fwd = complex(math.sin(math.radians(heading)), math.cos(math.radians(heading)))
    assert np.allclose(((z - (100 - 50j)) * fwd.conjugate()).real, 0, atol=1e-9)  # ⟂ heading
    if n > 1:
        assert np.allclose(np.abs(np.diff(z)), 45.0)
    assert np.allclose(scn.release_headings_deg(), heading % 360)


def test_grid_release(tmp_path):
    scn = _loads(BASE + "[units]\nrelease = 'grid'\nrelease_heading_deg = 0\n", tmp_path)
    z = scn.release_positions()  # 12 units: 4 columns × 3 rows, rows running east-west
    assert np.unique(z).size == 12 and np.allclose(_nearest(z), 60.0)
    assert np.unique(np.round(z.imag, 6)).size == 3 and np.unique(np.round(z.real, 6)).size == 4
    assert z[0].imag > z[-1].imag  # the first row leads (north, the heading)
    assert np.allclose(z.mean(), -800)


def test_ring_release_faces_the_centre(tmp_path):
    scn = _loads(BASE + "[units]\nrelease = 'ring'\nrelease_center_m = [0, 0]\n", tmp_path)
    z = scn.release_positions()
    assert np.unique(np.round(z, 6)).size == 12
    assert np.allclose(np.abs(z), 12 * 60 / (2 * math.pi))  # circumference N · spacing
    h = np.radians(scn.release_headings_deg())
    towards = -z / np.abs(z)
    assert np.allclose(np.sin(h) + 1j * np.cos(h), towards)


def test_units_are_released_in_altitude_layers_of_one_and_a_half_d0_unless_told(tmp_path):
    """docs/theory.md §17: the k-th unit k × layer_m above alt_m; 1.5 d_0 when left out."""
    default = scenario.default()
    np.testing.assert_allclose(default.release_altitudes_m(), 260.0 + 15.0 * np.arange(12))
    text = BASE + AREA + "[controller]\nd_0_m = 20\n"
    assert _loads(text, tmp_path).units.layer_m == 30.0
    flat = _loads(text.replace("[controller]", "[units]\nlayer_m = 0\n[controller]"), tmp_path)
    assert set(flat.release_altitudes_m()) == {flat.units.alt_m}
    with pytest.raises(ScenarioError, match="layer_m"):
        _loads(text.replace("[controller]", "[units]\nlayer_m = -1\n[controller]"), tmp_path)


def test_shared_layers_keep_the_units_of_one_layer_far_apart_at_release(tmp_path):
    """docs/theory.md §17: units.layers = L caps the layers; each unit joins the layer whose
    nearest member is farthest from it, so a 10 × 10 grid 60 m apart in 12 layers spans 11 layers
    of height, and no two units of one layer start closer than two grid steps diagonally."""
    grid = ORIGIN + "[[areas]]\nname = 'a'\nunits = 100\nshape = { a = 5, b = 1, c = 0.5, d = 160 }\n"
    grid += "[units]\nrelease = 'grid'\n"
    each = _loads(grid, tmp_path)
    assert each.units.layers is None and list(each.release_layers()) == list(range(100))
    shared = _loads(grid + "layers = 12\n", tmp_path)
    layer, z = shared.release_layers(), shared.release_positions()
    assert sorted(set(layer)) == list(range(12)) and list(layer[:12]) == list(range(12))
    same = layer[:, None] == layer[None, :]
    np.fill_diagonal(same, False)
    closest = np.abs(z[:, None] - z[None, :])[same].min()
    assert closest >= 2 * math.hypot(60.0, 60.0) - 1e-6  # 169.7 m: greedy, not a perfect tiling
    alt = shared.release_altitudes_m()
    np.testing.assert_allclose(alt, shared.units.alt_m + 15.0 * layer)
    assert alt.max() - alt.min() == pytest.approx(11 * 15.0)
    assert shared.to_dict()["units"]["layers"] == 12 and each.to_dict()["units"]["layers"] == "each"
    assert _loads(grid + 'layers = "each"\n', tmp_path).units.layers is None
    for bad in ("0", "2.5", "'some'"):
        with pytest.raises(ScenarioError, match=r"units\.layers.*\"each\" or an integer ≥ 1"):
            _loads(grid + f"layers = {bad}\n", tmp_path)
