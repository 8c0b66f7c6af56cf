"""Signing on: a forger on the swarm's MAVLink links (here inside fast mode's in-memory network,
sending to every vehicle after each controller tick) cannot steer a unit; signing off, it can."""

from __future__ import annotations

from pathlib import Path

from swarmlink import scenario
from swarmlink.adapters.mavlink.codec import Encoder, mavlink
from swarmlink.adapters.mavlink.messages import POSITION_ONLY
from swarmlink.run.fast import FastSwarm, vehicle_address
from swarmlink.run.recording import Recorder
from swarmlink.run.scoring import lost_units, outcome
from swarmlink.testing.swarm import assert_all_inside

M = mavlink
DEFAULT = (Path(scenario.__file__).parent.parent / "data" / "default_scenario.toml").read_text()
#: 5 units released 300 m west at 120 m: down within about 150 s of sim time
SMALL = (DEFAULT.replace("units = 12", "units = 5").replace("alt_m = 260.0", "alt_m = 120.0")
         .replace("release_center_m = [-800.0, 0.0]", "release_center_m = [-300.0, 0.0]"))


def _forged_run(tmp_path: Path, passphrase: str) -> tuple[dict, list[dict[str, int]]]:
    text = SMALL.replace('signing_key = ""', f'signing_key = "{passphrase}"')
    scn = scenario.loads(text, "forged.toml")
    lat, lon, _ = scn.origin.to_geodetic(0.0, 2000.0, 0.0)  # 2 km north: far outside the area
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec)
    forger, enc = swarm.net.transport(("forger", 0)), Encoder(255, 190)  # unsigned
    try:
        while swarm.t_s < scn.time_limit_s and not rec.done(swarm.dead):
            swarm.step()
            for k in range(scn.n_units):
                target = M.MAVLink_set_position_target_global_int_message(
                    0, k + 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY,
                    round(float(lat) * 1e7), round(float(lon) * 1e7), 100.0, 0, 0, 0, 0, 0, 0, 0, 0)
                forger.send(enc.pack(target), vehicle_address(k))
    finally:
        swarm.close()
        rec.close()
    result = outcome(scn, rec, swarm.hub.counters(), swarm.t_s, lost_units(rec, swarm.dead))
    return result, [v.node.endpoint.rejections() for v in swarm.vehicles]


def test_signing_on_the_forged_setpoints_are_refused_and_the_swarm_lands_inside(tmp_path):
    result, rejected = _forged_run(tmp_path, "swarm-key")
    assert_all_inside(result)
    assert all(r["bad_signature"] > 100 and r["setpoints"] == 0 for r in rejected), rejected
    assert result["scenario"]["mavlink"] == {"signing": True}  # the passphrase is not written


def test_signing_off_the_same_forger_takes_the_swarm_away(tmp_path):
    """The control: without signing the forgery works, so the test above shows signing at work."""
    result, rejected = _forged_run(tmp_path, "")
    assert result["metrics"]["inside_fraction"] == 0.0
    assert all(r["bad_signature"] == 0 for r in rejected)
