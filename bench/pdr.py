"""Packet delivery of the whole swarm (fast mode) against N: the table of the README's radio section.

    .venv/bin/python bench/pdr.py [--units 12,25,50,100] [--seconds 120] [--mac csma|cdma|both]
                                  [--cca-dbm -77,-85]

Each run is the default scenario with ``packet_loss = 0``, ``range_m = inf`` and the default
radio, released from a grid 60 m apart instead of a line (a line of 100 units spans 6 km, twice
the radios' range), no altitude layers, for the first ``--seconds`` of flight: the gathering,
where the swarm is most spread out. ``packet_delivery_ratio`` is ``outcome.json``'s: datagrams
the hub relayed over links the medium reported delivered, ÷ all it was asked to relay. The
baseline, measured in the same run with ``--mac both``: the thesis' all-on-air CDMA medium.
The target (the issue "Radio and swarm network at scale"): ≥ 0.95 at every N. ``--cca-dbm``
runs csma with other CCA thresholds too (``radio.medium.cca_dbm``; 802.15.4 allows up to 10 dB
above the −95 dBm sensitivity).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from swarmlink import scenario
from swarmlink.run.fast import run_fast
from swarmlink.scenario.schema import ReleasePattern

TARGET = 0.95


def default_like(n: int, seconds: float, mac: str, cca_dbm: float | None = None) -> scenario.Scenario:
    scn = scenario.default().with_overrides(units=n)
    medium = dict(scn.radio.medium) if cca_dbm is None else {**scn.radio.medium, "cca_dbm": cca_dbm}
    return dataclasses.replace(
        scn, time_limit_s=seconds,
        units=dataclasses.replace(scn.units, release=ReleasePattern.GRID, layer_m=0.0),
        radio=dataclasses.replace(scn.radio, mac=mac, packet_loss=0.0, range_m=float("inf"),
                                  medium=medium),
    )  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--units", default="12,25,50,100")
    p.add_argument("--seconds", type=float, default=120.0)
    p.add_argument("--mac", choices=("csma", "cdma", "both"), default="csma")
    p.add_argument("--cca-dbm", default="-77", help="csma CCA thresholds to run, comma-separated")
    args = p.parse_args()
    runs: list[tuple[str, float | None]] = []
    if args.mac in ("csma", "both"):
        runs += [("csma", float(c)) for c in args.cca_dbm.split(",")]
    if args.mac in ("cdma", "both"):
        runs.append(("cdma", None))
    print(f"fast mode, default radio, grid release, first {args.seconds:g} s of flight")
    print("    N  mac   CCA dBm  packet delivery  wall s")
    for n in (int(x) for x in args.units.split(",")):
        for mac, cca in runs:
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                result = run_fast(default_like(n, args.seconds, mac, cca), Path(tmp) / "run",
                                  progress=False)
                wall = time.perf_counter() - t0
            pdr = result["metrics"]["packet_delivery_ratio"]
            mark = "" if mac == "cdma" else ("  meets" if pdr >= TARGET else "  MISSES")
            shown = "" if cca is None else f"{cca:g}"
            print(f"  {n:3d}  {mac}  {shown:>7}  {pdr:15.3f}  {wall:6.0f}{mark}", flush=True)


if __name__ == "__main__":
    main()
