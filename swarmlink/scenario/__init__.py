"""The scenario file (TOML): one schema, read once into frozen dataclasses, with precise errors.

Every error is a :class:`~swarmlink.errors.ScenarioError` whose message starts with
``{source}: {key path}: `` and says what was expected (``field.toml: areas[0].units: expected an
integer ≥ 1, got -3``). Unknown keys are errors that list the allowed keys and suggest the closest.

:func:`load` checks the schema and the relations between keys; the geometry (a self-intersecting
shape, an unreadable GeoJSON) is checked when contours are built; what needs the parts (the
aircraft, the guard inset) is checked by ``swarmlink.run.preflight``, which ``swarmlink check`` and
``swarmlink run`` share. The embedded default is ``swarmlink/data/default_scenario.toml``.

Modules: ``values`` (strict reading of one table), ``shapes`` (area and obstacle sources, the files
read), ``schema`` (the dataclasses and what they derive), ``reader`` (the file), ``check`` (the
summary ``swarmlink check`` prints), ``args`` (the scenario on a part's command line), and
``descent`` (what the gliders' descent allows: sink rate, release-altitude bound, the fallback
switch time, for the orchestrator and the agents alike).
"""

from swarmlink.errors import ScenarioError
from swarmlink.scenario.reader import default, from_dict, load, loads
from swarmlink.scenario.schema import (
    AreaSpec,
    ControllerSpec,
    Mode,
    Output,
    OutputsSpec,
    RadioSpec,
    ReleasePattern,
    Scenario,
    TrackFormat,
    UnitsSpec,
)
from swarmlink.scenario.shapes import ShapeKind, ShapeSpec

__all__ = [
    "AreaSpec", "ControllerSpec", "Mode", "Output", "OutputsSpec", "RadioSpec", "ReleasePattern",
    "Scenario", "ScenarioError", "ShapeKind", "ShapeSpec", "TrackFormat", "UnitsSpec",
    "default", "from_dict", "load", "loads",
]  # fmt: skip
