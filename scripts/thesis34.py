"""The thesis' 34-unit swarm (§4.5.1's area and weights, gliders from a ring 2.2 km out, 400 m),
fast mode, against what the README promises of it: the stage switch happens (on evidence, before
the fallback), every unit lands inside, hex ratio ≥ 0.65. Exit 1 when it misses. About 6 min a
seed on 2 cores: too long for the test budget, so it is a script.

    .venv/bin/python scripts/thesis34.py [--seed N] [--cdma]

With ``--cdma`` it also flies the thesis' all-on-air medium, for comparison.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

from swarmlink import scenario
from swarmlink.run.fast import run_fast

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "thesis_34.toml"
HEX_MIN = 0.65


def fly(seed: int, mac: str) -> tuple[dict, float]:
    scn = scenario.load(SCENARIO).with_overrides(seed=seed)
    scn = dataclasses.replace(scn, radio=dataclasses.replace(scn.radio, mac=mac))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_fast(scn, Path(tmp) / "run", progress=False)
        return result, time.perf_counter() - t0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--cdma", action="store_true", help="also fly the all-on-air medium")
    args = p.parse_args()
    ok = True
    for mac in ("csma", "cdma") if args.cdma else ("csma",):
        result, wall = fly(args.seed, mac)
        m = result["metrics"]
        rules = {u["stage_switch"]["by"] for u in result["units"] if u["stage_switch"]}
        switched = m["stage_switch_t_s"] is not None and m["stage_switch_t_s"] < m["switch_by_s"]
        meets = switched and m["inside_fraction"] == 1.0 and m["hex_ratio"] >= HEX_MIN
        ok &= meets or mac == "cdma"
        print(f"{mac}: seed {args.seed}: stage switch {m['stage_switch_t_s']} s (fallback "
              f"{m['switch_by_s']} s; by {', '.join(sorted(rules)) or 'none'}), inside "
              f"{m['inside_fraction']}, hex {m['hex_ratio']:.3f}, cvt {m['cvt_ratio']:.3f}, "
              f"closest in the air {m['min_air_separation_m']} m, packet delivery "
              f"{m['packet_delivery_ratio']:.3f}, problems {len(result['problems'])}; "
              f"{wall:.0f} s wall{'' if mac == 'cdma' else ('  meets' if meets else '  MISSES')}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
