"""A controller daemon of your own (worked example 2, docs/testing.md): it flies one MAVLink vehicle
to a point with SET_POSITION_TARGET_GLOBAL_INT, using nothing but pymavlink.

    python goto_daemon.py --vehicle udpout:127.0.0.1:5760 --lat -37.8 --lon 144.96 --alt-m 100

Its first line of output, ``goto_daemon sysid=N``, says it has found the vehicle.
"""

from __future__ import annotations

import argparse
import sys
import time

from pymavlink import mavutil

M = mavutil.mavlink
POSITION_ONLY = (
    M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--vehicle", required=True, help="pymavlink connection string")
    p.add_argument("--lat", type=float, required=True)
    p.add_argument("--lon", type=float, required=True)
    p.add_argument("--alt-m", type=float, default=100.0, help="above home")
    p.add_argument("--duration-s", type=float, default=300.0, help="wall seconds, then exit")
    args = p.parse_args()
    conn = mavutil.mavlink_connection(args.vehicle, source_system=200, source_component=191,
                                      dialect="common")
    conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    hb = conn.wait_heartbeat(timeout=30)
    if hb is None:
        print("goto_daemon: no heartbeat from the vehicle", file=sys.stderr)
        return 1
    sysid = hb.get_srcSystem()
    print(f"goto_daemon sysid={sysid}", flush=True)
    end = time.monotonic() + args.duration_s
    while time.monotonic() < end:
        # one setpoint per position report: the vehicle's own rate, whatever its clock does
        if conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1.0) is None:
            conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            continue
        conn.mav.set_position_target_global_int_send(
            0, sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY,
            round(args.lat * 1e7), round(args.lon * 1e7), args.alt_m, 0, 0, 0, 0, 0, 0, 0, 0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
