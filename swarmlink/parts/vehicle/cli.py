"""``swarmlink-sitl``: one JSBSim glider per process, a MAVLink 2 UDP server on 127.0.0.1.

Ports derive from ``--instance I`` like ArduPilot SITL: system id I+1, UDP port BASE_PORT + 10·I
(``--port`` overrides; 0 lets the OS choose). The bound address is its ready line
(:mod:`swarmlink.adapters.contracts`), ``swarmlink-sitl sysid=N udp=HOST:PORT``.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from swarmlink.adapters.contracts import write_json
from swarmlink.adapters.mavlink.codec import signing_for
from swarmlink.adapters.mavlink.transport import UdpTransport, parse_udp_url
from swarmlink.errors import ParameterError
from swarmlink.parts.clock import Clock, StepClock, WallClock
from swarmlink.parts.daemon import run_daemon
from swarmlink.parts.vehicle.airframe import DEFAULT_AIRCRAFT, InitialState
from swarmlink.parts.vehicle.endpoint import PARAMS
from swarmlink.parts.vehicle.loop import VehicleLoop
from swarmlink.parts.vehicle.node import DEFAULT_HORIZON_S, make_node

BASE_PORT = 5760  # ArduPilot SITL's SERIAL0 base port (there TCP), here the UDP server port
PORT_STRIDE = 10  # ArduPilot SITL: instance I uses base + 10·I

# Defaults: PX4 SITL's home (Zurich), 300 m above the terrain there.
DEFAULT_LAT_DEG = 47.397742
DEFAULT_LON_DEG = 8.545594
DEFAULT_TERRAIN_M = 488.0
DEFAULT_RELEASE_AGL_M = 300.0


def instance_port(instance: int) -> int:
    return BASE_PORT + PORT_STRIDE * instance


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarmlink-sitl",
        description="JSBSim glider SITL that speaks MAVLink 2 like an autopilot.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--instance", type=int, default=0, help="system id = I+1, port = base+10·I")
    p.add_argument("--port", type=int, default=None,
                   help=f"UDP port (default {BASE_PORT} + {PORT_STRIDE}·instance; 0 = OS chooses)")
    p.add_argument("--bind", default="127.0.0.1", help="address to bind")
    p.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                   help="also push the stream to this listener (repeatable)")
    p.add_argument("--aircraft", default=DEFAULT_AIRCRAFT, help="JSBSim aircraft model name")
    p.add_argument("--param", action="append", default=[], type=_param, metavar="NAME=VALUE",
                   help=f"start with this parameter value (repeatable): {', '.join(PARAMS)}")
    p.add_argument("--lat", type=float, default=DEFAULT_LAT_DEG, help="release latitude, deg")
    p.add_argument("--lon", type=float, default=DEFAULT_LON_DEG, help="release longitude, deg")
    p.add_argument("--terrain-alt-m", type=float, default=DEFAULT_TERRAIN_M,
                   help="terrain elevation above mean sea level, m (flat)")
    p.add_argument("--alt-m", type=float, default=None,
                   help=f"release altitude above mean sea level, m "
                        f"(default terrain + {DEFAULT_RELEASE_AGL_M:g})")
    p.add_argument("--heading-deg", type=float, default=0.0, help="initial heading, deg true")
    p.add_argument("--airspeed-m-s", type=float, default=7.0, help="initial airspeed, m/s")
    p.add_argument("--speedup", type=float, default=1.0, help="sim time per wall time")
    p.add_argument("--lockstep", action="store_true",
                   help="time moves only on MAV_CMD_SIM_STEP (COMMAND_LONG 31010, param1 = t_s)")
    p.add_argument("--fdm-rate-hz", type=int, default=100, help="JSBSim integration rate")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this much sim time")
    p.add_argument("--clock-from", default=None, metavar="HOST:PORT",
                   help="lock-step: take SIM_STEP only from this address (default: from the first "
                   "peer whose step is taken)")
    p.add_argument("--horizon-s", type=float, default=None,
                   help="lock-step: refuse SIM_STEP past this sim time (default: --duration-s, "
                   f"else {DEFAULT_HORIZON_S:g})")
    p.add_argument("--counters", default=None,
                   help="JSON file written at exit: what this SITL refused, by kind")
    p.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                   help="logging level (stderr)")
    return p


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError("no '='")
        return name.strip(), float(value)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE ({err})") from None


def make_loop(args: argparse.Namespace, clock: Clock | None = None) -> VehicleLoop:
    """Build the glider, endpoint, clock and socket the arguments describe."""
    if args.instance < 0 or args.instance > 254:
        raise ParameterError(f"--instance must be in 0..254, got {args.instance}")
    port = instance_port(args.instance) if args.port is None else args.port
    alt_m = args.terrain_alt_m + DEFAULT_RELEASE_AGL_M if args.alt_m is None else args.alt_m
    init = InitialState(
        lat_deg=args.lat, lon_deg=args.lon, alt_m=alt_m, heading_deg=args.heading_deg,
        airspeed_m_s=args.airspeed_m_s, terrain_alt_m=args.terrain_alt_m,
    )
    outs = tuple(parse_udp_url(u) for u in args.out)
    if clock is None:
        clock = StepClock() if args.lockstep else WallClock(args.speedup)
    horizon = args.horizon_s if args.horizon_s is not None else args.duration_s
    if horizon is not None and not (math.isfinite(horizon) and horizon > 0):
        raise ParameterError(f"--horizon-s {horizon!r}: expected a finite number > 0")
    clock_from = parse_udp_url(f"udp:{args.clock_from}") if args.clock_from else None
    node = make_node(init, clock, args.instance + 1, args.aircraft, args.fdm_rate_hz, outs,
                     unix_epoch_s=time.time(), clock_from=clock_from,
                     horizon_s=DEFAULT_HORIZON_S if horizon is None else horizon,
                     signing=signing_for(), params=dict(args.param))
    return VehicleLoop(node, UdpTransport(args.bind, port))


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")

    def build() -> tuple[VehicleLoop, dict[str, object]]:
        loop = make_loop(args)
        assert isinstance(loop.transport, UdpTransport)
        host, port = loop.transport.local_address
        return loop, {"sysid": loop.node.endpoint.system_id, "udp": f"{host}:{port}"}

    def done(loop: VehicleLoop) -> bool:
        return args.duration_s is not None and loop.node.time_s >= args.duration_s

    def finish(loop: VehicleLoop) -> None:
        if args.counters:
            ep = loop.node.endpoint
            write_json(Path(args.counters), {"rejected": ep.rejections(),
                                             "control": [c.event() for c in ep.control.changes]})

    return run_daemon("swarmlink-sitl", build, until=done, finish=finish)  # type: ignore[arg-type]


if __name__ == "__main__":
    sys.exit(main())
