"""A bounded fuzz of live processes: 10⁴ malformed datagrams at a SITL, its agent (on both its
sockets) and the hub, 10⁴ malformed CAN frames at the radio host (``bench/fuzz.py``: 10⁵)."""

from __future__ import annotations

from pathlib import Path

from swarmlink.testing.fuzz import CAN_KINDS, MAVLINK_KINDS, bad_frames, bad_mavlink, fuzz_swarm

COUNT = 10_000
MEMORY_MB = 20.0  # growth bound per process; a leak of a few bytes per datagram would pass 20


def test_the_generators_cover_every_kind_and_are_seeded():
    assert list(bad_mavlink(50, seed=3)) == list(bad_mavlink(50, seed=3))
    assert list(bad_mavlink(50, seed=3)) != list(bad_mavlink(50, seed=4))
    frames = list(bad_frames(len(CAN_KINDS), seed=1))
    assert [f.is_remote_frame for f in frames].count(True) == 1
    assert [f.is_error_frame for f in frames].count(True) == 1
    assert [f.is_fd for f in frames].count(True) == 1
    assert len(MAVLINK_KINDS) == 7


def test_ten_thousand_malformed_inputs_crash_nothing_and_are_counted(swarmlink_processes,
                                                                     tmp_path: Path):
    results = {r.target: r for r in fuzz_swarm(swarmlink_processes, tmp_path, COUNT, seed=5)}
    assert set(results) == {"sitl", "agent", "hub", "radiohost"}
    for r in results.values():
        assert r.alive and not r.traceback, r
        assert r.rss_growth_mb < MEMORY_MB, r
        assert r.rejected is not None, r
        assert r.log_lines < 200, r  # a few kinds a second for a few seconds, not one per datagram
    sitl, agent, hub, radio = (results[k].rejected for k in ("sitl", "agent", "hub", "radiohost"))
    # about 4/7 of the datagrams cannot decode (random, truncated ×2, bad CRC, unknown id); the
    # kernel may drop some of a burst, so the counts are bounded below, not equal
    assert sitl["undecodable"] >= COUNT // 4 and sitl["setpoints"] > 0, sitl
    assert agent["undecodable"] >= COUNT // 4 and agent["vehicle_foreign"] >= COUNT // 2, agent
    assert hub["unknown_sender"] > 0, hub
    assert radio["undecodable"] >= COUNT // 2, radio  # 4 of the 7 kinds reach it past its filter
