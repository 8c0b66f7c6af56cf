"""The layout's rules (docs/architecture.md, "Layers"), read off the source with ``ast``: imports
point down only, parts meet only over MAVLink and CAN, and no import hides inside a function."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import swarmlink

ROOT = Path(swarmlink.__file__).parent

#: what each layer may import, besides itself and swarmlink.errors (the order is the layering)
MAY_IMPORT = {
    "laws": (),
    "adapters": ("laws",),
    "scenario": ("laws",),
    "parts": ("laws", "adapters", "scenario"),
    "reproduce": ("laws", "adapters", "scenario", "parts"),
    "run": ("laws", "adapters", "scenario", "parts", "reproduce"),
    "testing": ("laws", "adapters", "scenario", "parts", "reproduce", "run"),
}
PARTS = ("vehicle", "radio", "agent", "hub")  # each meets the others only over MAVLink or CAN
SHARED_BY_PARTS = ("clock", "daemon", "ratelog")  # what every part's loop and endpoint use
#: pandas: optional (the [parquet] extra), imported where it is needed; dask: only a sweep needs
#: dask.distributed, a second to import, which every other command would pay
LATE_IMPORTS_ALLOWED = {"pandas", "dask"}
#: the pytest plugin is imported at every pytest start where swarmlink is installed: its fixtures
#: import the components they start when first used
LATE_IMPORTS_IN = {"swarmlink/testing/plugin.py"}


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[str, int, bool]]:
    """(imported swarmlink module, line, inside a function) for every import in ``path``."""
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            if isinstance(node, ast.ImportFrom) and node.level:
                names = ["." * node.level + (node.module or "")]
            for name in names:
                out.append((name, node.lineno, False))
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import | ast.ImportFrom):
                    name = node.names[0].name if isinstance(node, ast.Import) else node.module or ""
                    out.append((name, node.lineno, True))
    return out


SOURCES = sorted(ROOT.rglob("*.py"))


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in MAY_IMPORT else None


def test_imports_are_absolute():
    relative = [f"{p.relative_to(ROOT.parent)}:{line}" for p in SOURCES
                for name, line, _ in _imports(p) if name.startswith(".")]
    assert relative == []


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_imports_point_down_only(path: Path):
    me = _module(path)
    layer = _layer(me)
    if layer is None:  # swarmlink/__init__, errors, cli, __main__: the edges
        return
    allowed = ("swarmlink.errors", f"swarmlink.{layer}", *(f"swarmlink.{x}" for x in MAY_IMPORT[layer]))
    bad = [f"line {line}: {name}" for name, line, _ in _imports(path)
           if name.startswith("swarmlink") and not name.startswith(allowed)]
    assert bad == [], f"{me} ({layer}) may import only {allowed}"


@pytest.mark.parametrize("part", PARTS)
def test_a_part_imports_no_other_part(part: str):
    others = tuple(f"swarmlink.parts.{p}" for p in PARTS if p != part)
    bad = [f"{_module(p)} line {line}: {name}" for p in (ROOT / "parts" / part).rglob("*.py")
           for name, line, _ in _imports(p) if name.startswith(others)]
    assert bad == []


def test_what_every_part_shares_imports_no_part():
    bad = [f"{name} in {shared}" for shared in SHARED_BY_PARTS
           for name, _, _ in _imports(ROOT / "parts" / f"{shared}.py")
           if name.startswith(tuple(f"swarmlink.parts.{p}" for p in PARTS))]
    assert bad == []


def test_no_import_hides_inside_a_function():
    """A function-level import of our own modules would hide a cycle; a late third-party import
    is only for an optional dependency, named here with its reason."""
    late = [(f"{p.relative_to(ROOT.parent)}:{line}", name) for p in SOURCES
            if str(p.relative_to(ROOT.parent)) not in LATE_IMPORTS_IN
            for name, line, inner in _imports(p) if inner]
    assert [x for x in late if x[1].split(".")[0] not in LATE_IMPORTS_ALLOWED] == []


def _loaded_by(module: str) -> set[str]:
    """The modules a fresh interpreter holds after importing ``module``."""
    code = f"import sys, {module}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


@pytest.mark.parametrize(
    "process, never",
    [
        # the controller meets its vehicle only over MAVLink and the radios only over CAN
        ("swarmlink.parts.agent.cli", ("jsbsim", "swarmlink.parts.vehicle", "swarmlink.parts.radio")),
        ("swarmlink.parts.hub.cli", ("jsbsim", "swarmlink.parts.vehicle", "swarmlink.parts.radio",
                                     "swarmlink.parts.agent")),
        # a SITL needs no scenario and no radio model
        ("swarmlink.parts.vehicle.cli", ("swarmlink.scenario", "swarmlink.parts.radio",
                                         "swarmlink.laws.channel", "swarmlink.parts.agent")),
        ("swarmlink.parts.radio.host", ("jsbsim", "swarmlink.parts.vehicle", "swarmlink.parts.agent")),
    ],
)
def test_a_process_loads_only_its_own_part(process: str, never: tuple[str, ...]):
    loaded = _loaded_by(process)
    assert process in loaded
    assert sorted(m for m in loaded if m.startswith(never)) == []
