"""One unit's controller configuration, checked once; built from a scenario or by hand."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from swarmlink.adapters.mavlink.codec import Signing, signing_for
from swarmlink.errors import ParameterError
from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area, check_step
from swarmlink.laws.geo import LocalFrame
from swarmlink.scenario import ControllerSpec, Output, Scenario
from swarmlink.scenario.descent import switch_by_s
from swarmlink.scenario.schema import guarded_areas

#: a late tick moves the reference by at most this many controller periods (docs/theory.md §17)
MAX_CATCHUP = 5


@dataclass(frozen=True)
class AgentConfig:
    unit: int  # 0-based; MAVLink system id = unit + 1 (ArduPilot SITL's --instance rule)
    frame: LocalFrame  # scenario origin; alt0_m is the ground elevation AMSL
    areas: tuple[Area, ...]  # what the reference points are steered into (guarded)
    assignment: tuple[int, ...]  # area index of every unit of the swarm
    controller: ControllerSpec
    airspeed_m_s: float  # asked of the vehicle when guided
    obstacles: tuple[Contour, ...] = ()
    signing: Signing | None = None  # MAVLink 2 signing of its links (docs: README, security)
    #: still in stage 1 this long after release (its first own position): switch on its own
    #: (docs/theory.md §9.1); inf: never, as the thesis' rule
    switch_by_s: float = math.inf
    #: what it was built from: with guard_m = "auto" it is built again for the vehicle's guard
    scenario: Scenario | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.assignment)
        if not 0 <= self.unit < n:
            raise ParameterError(f"agent unit={self.unit!r}: expected 0..{n - 1}")
        c = self.controller
        if c.output not in tuple(Output):
            raise ParameterError(f"agent output={c.output!r}: expected one of {', '.join(Output)}")
        for key in ("rate_hz", "ref_speed_max_m_s", "peer_age_limit_s", "own_stale_s"):
            if not getattr(c, key) > 0:
                raise ParameterError(f"agent {key}={getattr(c, key)!r}: expected > 0")
        if not c.peer_hold_s >= c.peer_age_limit_s:
            raise ParameterError(f"agent peer_hold_s={c.peer_hold_s!r}: expected ≥ "
                                 f"peer_age_limit_s={c.peer_age_limit_s!r}")
        if not self.switch_by_s >= 0:
            raise ParameterError(f"agent switch_by_s={self.switch_by_s!r}: expected ≥ 0 (inf: none)")
        if not self.airspeed_m_s > 0:
            raise ParameterError(f"agent airspeed_m_s={self.airspeed_m_s!r}: expected > 0")
        if not c.failsafe_s > c.own_stale_s:
            raise ParameterError("agent failsafe_s must exceed own_stale_s")
        for area in self.areas:  # a late tick integrates up to MAX_CATCHUP periods in one step
            check_step(area.params, MAX_CATCHUP * self.dt_s)

    @classmethod
    def from_scenario(
        cls, scn: Scenario, unit: int, areas: list[Area] | None = None
    ) -> AgentConfig:
        """Unit ``unit``'s agent; ``areas``: the scenario's formation areas, if already built."""
        areas = scn.formation_areas() if areas is None else areas
        steered = guarded_areas(areas, scn.controller.guard_m)
        return cls(
            unit=unit,
            frame=scn.origin,
            areas=steered,
            assignment=tuple(int(a) for a in scn.assignment()),
            controller=scn.controller,
            airspeed_m_s=scn.units.airspeed_m_s,
            obstacles=tuple(scn.obstacle_contours()),
            signing=signing_for(scn.mavlink.signing_key),
            switch_by_s=switch_by_s(scn, steered),
            scenario=scn,
        )

    @property
    def guard_from_vehicle(self) -> bool:
        """The guard is to follow how the vehicle lands, as it says (``guard_m = "auto"``)."""
        return self.scenario is not None and self.controller.guard_from_vehicle

    def with_guard(self, guard_m: float) -> AgentConfig:
        """This unit's config with its areas inset by ``guard_m`` instead (docs/theory.md §17)."""
        if self.scenario is None:
            raise ParameterError("agent: a config built by hand has no scenario to inset again")
        scn = replace(self.scenario, controller=replace(self.scenario.controller, guard_m=guard_m))
        return AgentConfig.from_scenario(scn, self.unit)

    @property
    def system_id(self) -> int:
        return self.unit + 1

    @property
    def dt_s(self) -> float:
        return 1.0 / self.controller.rate_hz
