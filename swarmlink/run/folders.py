"""A run's folder: new or empty (or replaced with ``force``), filled in a staging folder beside it
and moved into place at the end, so an earlier run's files are never mixed with this one's and a
run cut short leaves what it had, marked by ``error.txt``."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from swarmlink.errors import OutputError
from swarmlink.scenario import Scenario
from swarmlink.scenario.schema import DEFAULT_SOURCE


def default_out(scn: Scenario) -> Path:
    """``runs/STEM-MODE-seedN``, STEM the scenario file's stem ("default" for the embedded one)."""
    stem = "default" if scn.source == DEFAULT_SOURCE else Path(scn.source).stem
    return Path("runs") / f"{stem}-{scn.mode}-seed{scn.seed}"


def stage(out: Path, force: bool = False) -> Path:
    """A fresh staging folder beside ``out``; OutputError (naming ``out``) if ``out`` is a file,
    holds files and ``force`` is off, or cannot be made."""
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise OutputError(f"--out {out}: is a file, not a folder")
        if not force and any(out.iterdir()):
            raise OutputError(
                f"--out {out}: not empty (an earlier run?); give a new folder, or --force to "
                "replace it"
            )
    blocked = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
    if blocked is not None:
        raise OutputError(f"--out {out}: {blocked} is a file, not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    except OSError as err:
        raise OutputError(f"--out {out}: cannot write there: {err.strerror or err}") from None


def publish(staging: Path, out: Path) -> None:
    """Move the staging folder to ``out``; what was there (empty, or forced) goes."""
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
        os.replace(out, old / out.name)
        os.replace(staging, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(staging, out)
