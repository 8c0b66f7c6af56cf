"""Running a scenario: its parts built (``build``), run in one process (``fast``) or as processes
(``sitl``, with ``children``), recorded (``recording``), scored (``scoring``) and written
(``outputs``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swarmlink.run.fast import run_fast
from swarmlink.run.folders import publish, stage
from swarmlink.run.preflight import Preflight, preflight
from swarmlink.run.sitl import run_sitl
from swarmlink.scenario import Mode, Scenario


def run(
    scn: Scenario, out_dir: Path, progress: bool = True, force: bool = False,
    checked: Preflight | None = None, gcs: Sequence[str] = (), workers: int = 1,
) -> dict[str, Any]:  # fmt: skip
    """Run ``scn`` in its mode; ``outcome.json`` and the other outputs land in ``out_dir``, which
    must be new or empty unless ``force``. Nothing is written before :func:`preflight` and the
    folder check pass (ScenarioError, OutputError); the run fills a staging folder beside
    ``out_dir`` and moves it into place at the end, also when it stops on an error (then with
    ``error.txt`` saying which). ``checked``: this scenario's preflight, when the caller has it.
    ``gcs``: ground stations (``udp:HOST:PORT``) for a sitl run (:func:`run_sitl`); ``workers``:
    processes stepping a fast run's units (:func:`run_fast`)."""
    warnings = (checked or preflight(scn)).warnings
    staging = stage(out_dir, force)
    try:
        if scn.mode == Mode.SITL:
            result = run_sitl(scn, staging, progress=progress, warnings=warnings, gcs=gcs)
        else:
            result = run_fast(scn, staging, progress=progress, warnings=warnings,
                              workers=workers)
    except BaseException as err:
        (staging / "error.txt").write_text(f"{type(err).__name__}: {err}\n")
        publish(staging, out_dir)
        raise
    publish(staging, out_dir)
    return result
