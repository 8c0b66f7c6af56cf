"""A whole scenario run for a regression test, and the assertion that every unit landed inside."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmlink.run import run
from swarmlink.scenario import Scenario, default, load


@dataclass(frozen=True)
class SwarmOutcome:
    """A finished run: ``outcome.json`` as a dict, and where its files are."""

    result: dict[str, Any]
    out_dir: Path

    @property
    def metrics(self) -> dict[str, Any]:
        return self.result["metrics"]

    @property
    def units(self) -> list[dict[str, Any]]:
        return self.result["units"]

    @property
    def paths(self) -> dict[str, Path]:
        """Every file the run wrote, by name (``outcome.json``, ``tracks.csv``, ``flight.tlog``...)."""
        return {p.name: p for p in sorted(self.out_dir.iterdir()) if p.is_file()}


def load_scenario(source: Scenario | str | Path | None) -> Scenario:
    """A Scenario as given, the embedded default (None or "default"), or a TOML file's."""
    if isinstance(source, Scenario):
        return source
    if source is None or source == "default":
        return default()
    return load(Path(source))


def run_swarm(
    source: Scenario | str | Path | None,
    out_dir: Path,
    mode: str | None = None,
    units: int | None = None,
    seed: int | None = None,
    speedup: float | None = None,
) -> SwarmOutcome:
    """Run a scenario (fast or sitl, the scenario's own mode unless ``mode`` says) into ``out_dir``
    with the command line's overrides, quietly; what ``swarmlink run`` would write lands there."""
    scn = load_scenario(source).with_overrides(mode=mode, units=units, seed=seed, speedup=speedup)
    out_dir.mkdir(parents=True, exist_ok=True)
    return SwarmOutcome(run(scn, out_dir, progress=False), out_dir)


def assert_all_inside(outcome: SwarmOutcome | dict[str, Any]) -> None:
    """Every unit touched down, none was lost, and each landed inside its area; otherwise
    AssertionError listing each unit that did not, and why."""
    units = outcome.units if isinstance(outcome, SwarmOutcome) else outcome["units"]
    if not units:
        raise AssertionError("the outcome has no units")
    bad = []
    for u in units:
        if u["lost"]:
            bad.append(f"unit {u['id']}: lost")
        elif u["touchdown"] is None:
            bad.append(f"unit {u['id']}: no touchdown")
        elif not u["inside"]:
            td = u["touchdown"]
            bad.append(f"unit {u['id']}: landed outside {u['area']!r} at "
                       f"({td['x_m']:.1f}, {td['y_m']:.1f}) m")
    if bad:
        raise AssertionError(f"{len(bad)} of {len(units)} units not inside: " + "; ".join(bad))
