"""Run the scenario gallery (``scenarios/*.toml``) over seeds and check it against its acceptance.

    python scripts/gallery.py [--seeds 1-3] [--only c_shape,strip] [--jobs 2] [--out runs/gallery]
                              [--thumbnails docs/gallery]

Each scenario × seed is one ``swarmlink run --mode fast`` (a process of its own, ``--jobs`` at a
time). The table gives, per run, what the gallery promises (README, "Scenario gallery"):
``inside_fraction`` = 1, no touchdown in an obstacle, ``min_separation_m`` and
``min_air_separation_m`` ≥ d_0, ``cvt_ratio`` ≤ 1.3 and ``hex_ratio`` ≥ 0.6, with ✗ where a run
misses one, and the run's ``problems``. ``--thumbnails`` keeps a small copy of each scenario's
first-seed plot for the README. Exit status 1 when any run misses.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CVT_MAX, HEX_MIN = 1.3, 0.6
THUMB_PX = 360


def seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += range(int(lo), int(hi or lo) + 1)
    return out


def run_one(path: Path, seed: int, out: Path) -> dict:
    folder = out / f"{path.stem}-seed{seed}"
    cmd = [sys.executable, "-m", "swarmlink", "run", str(path), "--mode", "fast", "--seed",
           str(seed), "--out", str(folder), "--force", "--quiet"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    outcome = folder / "outcome.json"
    if not outcome.exists():
        return {"error": (done.stderr or done.stdout).strip().splitlines()[-1:]}
    return json.loads(outcome.read_text())


def misses(result: dict) -> list[str]:
    if "error" in result:
        return [f"error {result['error']}"]
    m, d_0 = result["metrics"], result["scenario"]["controller"]["d_0_m"]
    checks = {
        "inside": m["inside_fraction"] == 1.0,
        "obstacle": not any(u["in_obstacle"] for u in result["units"]),
        "separation": (m["min_separation_m"] or 0.0) >= d_0,
        "air": (m["min_air_separation_m"] or 0.0) >= d_0,
        "cvt": (m["cvt_ratio"] or float("inf")) <= CVT_MAX,
        "hex": (m["hex_ratio"] or 0.0) >= HEX_MIN,
    }
    return [k for k, ok in checks.items() if not ok]


def row(name: str, seed: int, result: dict) -> str:
    if "error" in result:
        return f"{name:<15} {seed:>4}  {result['error']}"
    m = result["metrics"]
    bad = misses(result)
    cells = [
        f"{m['inside_fraction']:.3f}", f"{m['min_separation_m'] or 0:.1f}",
        f"{m['min_air_separation_m'] or 0:.1f}", f"{m['cvt_ratio'] or 0:.3f}",
        f"{m['hex_ratio'] or 0:.3f}", f"{m['coverage_fraction'] or 0:.3f}",
        f"{m['duration_s']:.0f}",
    ]
    problems = ",".join(p["problem"] for p in result["problems"]) or "-"
    verdict = "ok" if not bad else "✗ " + ",".join(bad)
    return f"{name:<15} {seed:>4}  " + "  ".join(f"{c:>8}" for c in cells) + f"  {verdict}  {problems}"


def thumbnail(plot: Path, dest: Path) -> None:
    from PIL import Image

    with Image.open(plot) as img:
        small = img.convert("RGB")
        small.thumbnail((THUMB_PX, THUMB_PX))
        small.quantize(64).save(dest, optimize=True)  # a 64-colour palette: ~20 kB a picture


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="1-3")
    p.add_argument("--only", default="", help="comma-separated scenario stems")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "gallery")
    p.add_argument("--thumbnails", type=Path)
    a = p.parse_args(argv)
    paths = sorted((ROOT / "scenarios").glob("*.toml"))
    if a.only:
        wanted = set(a.only.split(","))
        paths = [q for q in paths if q.stem in wanted]
    jobs = [(q, s) for q in paths for s in seeds(a.seeds)]
    a.out.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(a.jobs) as pool:
        results = list(pool.map(lambda job: run_one(*job, a.out), jobs))
    print(f"{'scenario':<15} {'seed':>4}  " + "  ".join(
        f"{h:>8}" for h in ("inside", "min sep", "min air", "cvt", "hex", "coverage", "sim s")
    ))  # fmt: skip
    failed = False
    for (q, s), r in zip(jobs, results, strict=True):
        print(row(q.stem, s, r))
        failed |= bool(misses(r))
    if a.thumbnails:
        a.thumbnails.mkdir(parents=True, exist_ok=True)
        first = min(seeds(a.seeds))
        for q in paths:
            plot = a.out / f"{q.stem}-seed{first}" / "plot.png"
            if plot.exists():
                thumbnail(plot, a.thumbnails / f"{q.stem}.png")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
