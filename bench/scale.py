"""Fast mode's cost per unit and simulated second against N, and where it goes (not a test).

    python bench/scale.py [--sizes 12,25,50,100] [--sim-s 60] [--range-m R]

The default scenario with N units flies ``--sim-s`` sim seconds in fast mode; printed per N: the
wall time, the cost per unit and simulated second, its ratio to the first size's (the baseline,
measured in the same run; the target is ≤ 1.5 at N = 100 against N = 12), and the wall seconds
of each part's loops. ``--range-m R`` sets ``radio.range_m`` and ``controller.d_c_m`` to R: the
hub relays, and F_M counts, only peers within R.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from e2e import fast_run  # bench/ is the script's folder, first on sys.path

from swarmlink.run.sweep import set_key
from swarmlink.scenario import from_dict
from swarmlink.scenario.reader import default_text, parse_toml


def fly(n: int, sim_s: float, range_m: float | None) -> tuple[float, dict[str, float]]:
    data = parse_toml(default_text(), "default")
    if range_m is not None:
        set_key(data, "radio.range_m", range_m, "bench")
        set_key(data, "controller.d_c_m", range_m, "bench")
    scn = from_dict(data, "default", Path.cwd()).with_overrides(units=n)
    return fast_run(dataclasses.replace(scn, time_limit_s=sim_s))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="12,25,50,100", help="swarm sizes (comma list)")
    p.add_argument("--sim-s", type=float, default=60.0, help="sim seconds per size")
    p.add_argument("--range-m", type=float, default=None, help="radio.range_m and d_c_m")
    args = p.parse_args()
    base = None
    for n in (int(x) for x in args.sizes.split(",")):
        wall, parts = fly(n, args.sim_s, args.range_m)
        per_ms = wall / (n * args.sim_s) * 1e3
        base = base or per_ms
        where = ", ".join(f"{k} {v:.1f}" for k, v in parts.items())
        print(f"N={n}: {wall:.1f} s wall for {args.sim_s:g} sim s -> {per_ms:.1f} ms per unit and "
              f"sim s, {per_ms / base:.2f}x N={args.sizes.split(',')[0]}'s ({where} s)", flush=True)


if __name__ == "__main__":
    main()
