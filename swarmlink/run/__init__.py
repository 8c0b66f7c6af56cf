"""Running a scenario: its parts built (``build``), run in one process (``fast``) or as processes
(``sitl``, with ``children``), recorded (``recording``), scored (``scoring``) and written
(``outputs``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarmlink.run.fast import run_fast
from swarmlink.run.sitl import run_sitl
from swarmlink.scenario import Mode, Scenario


def run(scn: Scenario, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run ``scn`` in its mode; ``outcome.json`` and the other outputs land in ``out_dir``."""
    if scn.mode == Mode.SITL:
        return run_sitl(scn, out_dir, progress=progress)
    return run_fast(scn, out_dir, progress=progress)
