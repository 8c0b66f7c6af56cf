"""Who flies the glider, in ArduPlane's words: its flight modes, and the rule for a ground station
that takes one glider out of its swarm and gives it back (docs/architecture.md, "A hand on one
glider"). Pure: the endpoint feeds it commands, the node applies what it decides.

* ``AUTO`` is swarm control: the onboard controller's setpoints fly the glider, as a mission
  would; when they stop, it circles where it is (the failsafe, reported as CIRCLE).
* A station that sets another mode, or sends a goto, takes the glider: ``GUIDED`` flies the
  station's target (DO_REPOSITION, a guided MISSION_ITEM, NAV_LAND, or the station's own offboard
  setpoints), ``LOITER`` and ``CIRCLE`` circle where it is, ``RTL`` circles home. Setpoints from
  anyone else are refused meanwhile.
* Setting ``AUTO`` gives it back.

A glider cannot climb, hover or stop: every mode ends in the final glide onto the point it
circles, and on the ground no mode can be set.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class FlightMode(enum.IntEnum):
    """HEARTBEAT.custom_mode in ArduPlane's numbering (ArduPlane mode.h)."""

    MANUAL = 0  # on the ground, disarmed; not settable
    CIRCLE = 1
    AUTO = 10
    RTL = 11
    LOITER = 12
    GUIDED = 15


SETTABLE = frozenset({FlightMode.CIRCLE, FlightMode.AUTO, FlightMode.RTL, FlightMode.LOITER,
                      FlightMode.GUIDED})


@dataclass(frozen=True)
class ControlChange:
    """One change of who flies the glider: ``mode`` set at ``t_s`` by system ``by``."""

    t_s: float
    mode: FlightMode
    by: int

    @property
    def swarm(self) -> bool:
        """Back under swarm control (AUTO)?"""
        return self.mode is FlightMode.AUTO

    def event(self) -> dict[str, object]:
        """As ``outcome.json`` ``events`` has it: ``hand_flown`` (by a station, in a mode) or
        ``handed_back``."""
        return {"t_s": round(self.t_s, 3), "event": "handed_back" if self.swarm else "hand_flown",
                "mode": self.mode.name, "by": self.by}


@dataclass
class Control:
    """The glider's flight mode and the station that holds it (None under swarm control)."""

    mode: FlightMode = FlightMode.AUTO
    station: int | None = None
    changes: list[ControlChange] = field(default_factory=list)

    def set(self, mode: FlightMode, by: int, t_s: float) -> None:
        """``by`` sets ``mode`` (already checked settable); the change is logged when it is one."""
        station = None if mode is FlightMode.AUTO else by
        if mode is self.mode and station == self.station:
            return
        self.mode, self.station = mode, station
        self.changes.append(ControlChange(t_s, mode, by))

    def obeys_setpoints_from(self, system_id: int) -> bool:
        """AUTO: anyone's (the controller's); GUIDED: the holding station's; else nobody's."""
        if self.mode is FlightMode.AUTO:
            return True
        return self.mode is FlightMode.GUIDED and system_id == self.station
