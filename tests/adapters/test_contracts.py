"""What processes tell each other (ready lines, counters files, track rows): writer and reader agree,
and a reader refuses what is malformed instead of half-reading it."""

import json

import numpy as np
import pytest

from swarmlink.adapters.contracts import (
    AGENT_TRACK_COLUMNS,
    AgentTrackWriter,
    HubCounters,
    RadioCounters,
    ReadyLine,
    SetpointKind,
    TickRecord,
    announce,
    read_agent_track,
    read_control,
    read_tracks,
)
from swarmlink.errors import ProtocolError


def test_ready_line_round_trips_and_reads_addresses(capsys):
    line = announce("swarmlink-sitl", sysid=3, udp="127.0.0.1:5790")
    assert capsys.readouterr().out == "swarmlink-sitl sysid=3 udp=127.0.0.1:5790\n"
    back = ReadyLine.parse(str(line))
    assert back == line and back.address("udp") == ("127.0.0.1", 5790) and back["sysid"] == "3"


@pytest.mark.parametrize(
    "text",
    [
        "",  # a child that printed nothing
        "ready",  # fine by itself, but it names no field the caller asks for (below)
        "sysid=3 udp=x",  # no program
        "swarmlink-hub udp",  # a field without '='
        "swarmlink-hub udp=",  # an empty value
    ],
)
def test_malformed_ready_lines_are_protocol_errors(text):
    with pytest.raises(ProtocolError):
        ReadyLine.parse(text)["udp"]


def test_an_address_field_must_be_host_and_port():
    with pytest.raises(ProtocolError, match="HOST:PORT"):
        ReadyLine.parse("swarmlink-hub udp=127.0.0.1").address("udp")


def test_hub_counters_round_trip_and_refuse_another_swarm(tmp_path):
    c = HubCounters(np.array([[0, 3], [4, 0]]), np.array([[0, 1], [0, 0]]), 2, 1)
    c.write(tmp_path / "hub.json")
    back = HubCounters.read(tmp_path / "hub.json", 2)
    assert back is not None and back.delivered.tolist() == [[0, 3], [4, 0]]
    assert (back.unknown_datagrams, back.bad_frames) == (2, 1)
    assert back.packet_delivery_ratio == pytest.approx(7 / 8)
    assert HubCounters.read(tmp_path / "hub.json", 3) is None  # written for N = 2
    assert HubCounters.read(tmp_path / "missing.json", 2) is None  # the hub died unrecorded
    (tmp_path / "bad.json").write_text('{"delivered": [[0, "x"], [1, 0]], "dropped": [[0, 0], [0, 0]]}')
    assert HubCounters.read(tmp_path / "bad.json", 2) is None
    assert not list(tmp_path.glob(".*.tmp"))  # written whole, through a rename


def test_radio_counters_round_trip_and_refuse_what_is_not_theirs(tmp_path):
    p = tmp_path / "radio.json"
    RadioCounters(np.array([7, 9]), np.array([1.5, 2.5]), 9.5).write(p)
    back = RadioCounters.read(p, 2)
    assert back is not None and back.radio_tx.tolist() == [7, 9] and back.sim_s == 9.5
    assert RadioCounters.read(p, 1) is None
    p.write_text(json.dumps({"radio_tx": [1, 2], "energy_mJ": [1.0, 2.0]}))  # no sim_s
    assert RadioCounters.read(p, 2) is None
    p.write_text("{trunc")
    assert RadioCounters.read(p, 2) is None


def test_agent_track_rows_round_trip_and_a_cut_row_is_counted(tmp_path):
    p = tmp_path / "agent-1.csv"
    w = AgentTrackWriter(p)
    recs = [TickRecord(k / 8, complex(k, -k), 50.0, 1 + 2j, 3 + 4j, 0.5j, 1 + k % 2,
                       SetpointKind.POSITION if k else SetpointKind.HOLD, k, 3 - k,
                       "evidence" if k % 2 else "") for k in range(4)]
    for r in recs:
        w.write(r)
    w.close()
    assert p.read_text().splitlines()[0] == ",".join(AGENT_TRACK_COLUMNS)
    rows, bad = read_agent_track(p)
    assert bad == 0 and [r.setpoint for r in rows] == [r.setpoint for r in recs]
    assert rows == recs  # every field (times in eighths: exact in a CSV), peers_heard, the rule
    with open(p, "a") as fh:
        fh.write("9.9,1.0,2.0,3")  # the agent was killed mid-row
    rows, bad = read_agent_track(p)
    assert len(rows) == 4 and bad == 1
    assert read_agent_track(tmp_path / "none.csv") == ([], 0)


def test_a_runs_tracks_csv_reads_back_for_drawing_and_a_bad_row_is_named(tmp_path):
    p = tmp_path / "tracks.csv"
    p.write_text(
        "t,unit,lat,lon,alt,x,y,vx,vy,stage,setpoint,ref_x,ref_y,peers_known,peers_heard\n"
        "0.125,2,-37.8,144.96,250.5,-800.0,30.0,12.0,0.5,1,position,-790.0,31.0,3,4\n"
    )
    ((k, r),) = read_tracks(p)
    assert k == 1 and (r.t_s, r.z, r.alt_m, r.v, r.z_ref) == (0.125, -800 + 30j, 250.5, 12 + 0.5j,
                                                             -790 + 31j)
    assert (r.stage, r.setpoint, r.peers_known, r.peers_heard) == (1, SetpointKind.POSITION, 3, 4)
    with open(p, "a") as fh:
        fh.write("0.25,2,-37.8,144.96,oops\n")
    with pytest.raises(ProtocolError, match=r"tracks\.csv: line 3: not a tracks\.csv row"):
        read_tracks(p)


def test_a_sitls_mode_changes_read_back_and_a_bad_entry_is_counted(tmp_path):
    p = tmp_path / "sitl-3.json"
    good = {"t_s": 20.5, "event": "hand_flown", "mode": "GUIDED", "by": 255}
    p.write_text(json.dumps({"rejected": {}, "control": [good, {"t_s": "soon"}]}))
    assert read_control(p) == ([good], 1)
    assert read_control(tmp_path / "none.json") == ([], 0)
