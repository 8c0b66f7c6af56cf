"""Area and obstacle files (GeoJSON, CSV) read by the scenario layer into contours."""

import json

import pytest

from swarmlink.errors import ContourError
from swarmlink.laws.geo import LocalFrame
from swarmlink.scenario.shapes import read_csv, read_geojson

FRAME = LocalFrame(-38.0, 145.0)
RING = [[145.0, -38.0], [145.01, -38.0], [145.01, -37.99], [145.0, -37.99], [145.0, -38.0]]
AREA_M2 = 876.4 * 1110.6  # the 0.01° square at 38° S: ~876 m east-west, ~1111 m north-south


def test_geojson_and_lonlat_csv_read_the_same_area(tmp_path):
    p = tmp_path / "area.geojson"
    p.write_text(json.dumps({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [RING]}}))
    c = read_geojson(p, FRAME, "area")
    assert c.area == pytest.approx(AREA_M2, rel=5e-3)
    csvp = tmp_path / "area.csv"
    csvp.write_text("lon,lat\n" + "\n".join(f"{lon},{lat}" for lon, lat in RING[:-1]))
    assert read_csv(csvp, FRAME, "area").area == pytest.approx(c.area, rel=1e-9)


def test_xy_csv_is_metres(tmp_path):
    xy = tmp_path / "xy.csv"
    xy.write_text("x,y\n0,0\n100,0\n100,50\n0,50\n")
    assert read_csv(xy, None, "xy").area == pytest.approx(5000.0)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("bad.csv", "x,y\n0,0\n1,zz\n2,2\n", r"bad\.csv: a coordinate is not a number"),  # a word
        ("cols.csv", "a,b\n0,0\n1,1\n2,2\n", "expected columns x,y or lon,lat"),  # no x,y
        ("empty.csv", "x,y\n", "no rows"),  # a header only
        ("bin.csv", None, "cannot read CSV"),  # not text
    ],
)
def test_bad_csv_files_name_the_file_and_the_fault(tmp_path, name, text, match):
    p = tmp_path / name
    if text is None:
        p.write_bytes(b"\xff\xfe\x00\x81" * 10)
    else:
        p.write_text(text)
    with pytest.raises(ContourError, match=match):
        read_csv(p, FRAME, name)


@pytest.mark.parametrize("content", ["{not json", "[1, 2]", '{"type": "Point", "coordinates": [0, 0]}'])
def test_bad_geojson_files_are_contour_errors(tmp_path, content):
    p = tmp_path / "area.geojson"
    p.write_text(content)
    with pytest.raises(ContourError):
        read_geojson(p, FRAME, "area")
