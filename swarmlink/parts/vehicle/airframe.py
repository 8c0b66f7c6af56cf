"""What a glider is before JSBSim runs it: where it is released, and what minisgs can do.

No JSBSim here: the orchestrator places vehicles without loading a flight model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmlink.errors import ParameterError
from swarmlink.parts.vehicle.autopilot import Envelope

DEFAULT_AIRCRAFT = "minisgs"  # JSBSim's 2.4 m, 5 kg model sailplane (see the README)

# Envelope of minisgs, measured with this SITL (bench/sitl.py --envelope prints them):
# stall from CL_max 1.26 (minisgs.xml lift table at α = 13°), W = 11.07 lbf, S = 42.23 ft²,
# ρ = 1.225 kg/m³: V_s = sqrt(2W/(ρ S CL_max)) = 4.0 m/s; min = 1.3 V_s (usual stall margin);
# cruise 7 m/s is the measured best glide (L/D 37); at 15 m/s the sink rate nears 2 m/s (L/D 8);
# 20 m is the smallest orbit the guidance holds within ±20% at cruise.
MINISGS_ENVELOPE = Envelope(
    airspeed_stall_m_s=4.0,
    airspeed_min_m_s=5.2,
    airspeed_cruise_m_s=7.0,
    airspeed_max_m_s=15.0,
    orbit_radius_min_m=20.0,
)
# its sink rate by airspeed, what the scenario's descent is judged on: swarmlink.scenario.descent


@dataclass(frozen=True)
class InitialState:
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level
    heading_deg: float = 0.0
    airspeed_m_s: float = 7.0
    terrain_alt_m: float = 0.0  # terrain elevation above mean sea level (flat)

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in vars(self).values()):
            raise ParameterError(f"initial state has a non-finite value: {self!r}")
        if not -90.0 <= self.lat_deg <= 90.0 or not -180.0 <= self.lon_deg <= 180.0:
            raise ParameterError(f"lat/lon out of range: {self.lat_deg}, {self.lon_deg}")
        if self.alt_m <= self.terrain_alt_m:
            raise ParameterError(
                f"alt_m ({self.alt_m}) must be above the terrain ({self.terrain_alt_m} m)"
            )
        if self.airspeed_m_s <= 0.0:
            raise ParameterError(f"airspeed_m_s must be > 0, got {self.airspeed_m_s}")
