"""JSBSim glider wrapper: reads JSBSim properties, calls the pure autopilot, writes surfaces back.

The simulation advances in integer ticks of ``1/fdm_rate_hz`` (exact divisors, so every rate of a
run lands on the same instants: docs/architecture.md, "Time"), the
autopilot runs every ``control_divisor`` ticks (50 Hz by default). After touchdown JSBSim is no
longer integrated; sim time still advances so the vehicle keeps answering with a coherent
``time_boot_ms``.
"""

from __future__ import annotations

import math
import os

import jsbsim

from swarmlink.errors import ParameterError
from swarmlink.laws.geo import LocalFrame
from swarmlink.parts.vehicle.airframe import DEFAULT_AIRCRAFT, MINISGS_ENVELOPE, InitialState
from swarmlink.parts.vehicle.autopilot import AircraftState, Autopilot, Controls, Envelope
from swarmlink.parts.vehicle.reports import VehicleTelemetry

FT_M = 0.3048  # international foot, m (exact)
KT_M_S = 1852.0 / 3600.0  # knot, m/s (exact)
PSF_PA = 47.880258  # lbf/ft² in Pa
LBF_N = 4.4482216  # pound-force, N (NIST SP 811)
RHO_SL_KG_M3 = 1.225  # ISA sea-level air density (ISO 2533)
CL_MAX_ASSUMED = 1.2  # a typical clean-wing maximum lift coefficient, for models we have not measured
TOUCHDOWN_AGL_M = 0.05  # CG this close to the terrain, or any contact with weight on it: landed

def envelope_for(aircraft: str, fdm: jsbsim.FGFDMExec) -> Envelope:
    """minisgs' measured envelope; for other models, one estimated from the model's weight and wing
    area with an assumed CL_max: V_s = sqrt(2W/(ρ S CL_max)), min 1.3 V_s, cruise 1.6 V_s, max
    3.5 V_s."""
    if aircraft == DEFAULT_AIRCRAFT:
        return MINISGS_ENVELOPE
    weight_n = fdm["inertia/weight-lbs"] * LBF_N
    area_m2 = fdm["metrics/Sw-sqft"] * FT_M**2
    v_s = math.sqrt(2.0 * weight_n / (RHO_SL_KG_M3 * area_m2 * CL_MAX_ASSUMED))
    return Envelope(v_s, 1.3 * v_s, 1.6 * v_s, 3.5 * v_s)


def envelope_of(aircraft: str, root_dir: str | None = None) -> Envelope:
    """The envelope of a JSBSim model, loaded once to read it (ParameterError if it is missing)."""
    if aircraft == DEFAULT_AIRCRAFT:
        return MINISGS_ENVELOPE
    return envelope_for(aircraft, _load(aircraft, root_dir or jsbsim.get_default_root_dir()))


def _load(aircraft: str, root: str) -> jsbsim.FGFDMExec:
    aircraft_path(aircraft, root)
    jsbsim.FGJSBBase().debug_lvl = 0  # keep JSBSim's console banner and property dump quiet
    fdm = jsbsim.FGFDMExec(root)
    fdm.set_debug_level(0)
    if not fdm.load_model(aircraft):
        raise ParameterError(f"JSBSim could not load aircraft {aircraft!r} from {root}")
    return fdm


def aircraft_path(aircraft: str, root_dir: str) -> str:
    path = os.path.join(root_dir, "aircraft", aircraft, f"{aircraft}.xml")
    if not os.path.isfile(path):
        models = sorted(os.listdir(os.path.join(root_dir, "aircraft")))
        raise ParameterError(f"no JSBSim aircraft {aircraft!r} under {root_dir}; have {models}")
    return path


class Glider:
    """One JSBSim glider flown by an :class:`Autopilot`."""

    def __init__(
        self,
        init: InitialState,
        aircraft: str = DEFAULT_AIRCRAFT,
        autopilot: Autopilot | None = None,
        fdm_rate_hz: int = 100,
        control_divisor: int = 2,
        root_dir: str | None = None,
    ):
        if fdm_rate_hz <= 0 or control_divisor <= 0:
            raise ParameterError("fdm_rate_hz and control_divisor must be positive integers")
        root = root_dir or jsbsim.get_default_root_dir()
        fdm = _load(aircraft, root)
        self.dt_s = 1.0 / fdm_rate_hz
        fdm.set_dt(self.dt_s)
        fdm["ic/lat-geod-deg"] = init.lat_deg
        fdm["ic/long-gc-deg"] = init.lon_deg
        fdm["ic/terrain-elevation-ft"] = init.terrain_alt_m / FT_M
        fdm["ic/h-sl-ft"] = init.alt_m / FT_M
        fdm["ic/psi-true-deg"] = init.heading_deg
        fdm["ic/vc-kts"] = init.airspeed_m_s / KT_M_S
        if not fdm.run_ic():
            raise ParameterError(f"JSBSim rejected the initial conditions {init!r}")
        self.fdm = fdm
        self.home = (init.lat_deg, init.lon_deg, init.terrain_alt_m)
        self.home_frame = LocalFrame(*self.home)  # the autopilot's local north/east metres
        self.autopilot = autopilot or Autopilot(envelope_for(aircraft, fdm))
        env = self.autopilot.envelope
        if not env.airspeed_stall_m_s <= init.airspeed_m_s <= env.airspeed_max_m_s:
            raise ParameterError(
                f"initial airspeed {init.airspeed_m_s:g} m/s: expected {aircraft}'s envelope, "
                f"{env.airspeed_stall_m_s:g}..{env.airspeed_max_m_s:g} m/s"
            )
        self.control_divisor = control_divisor
        self.ticks = 0
        self.fdm_steps = 0
        self.touchdown: tuple[float, float, float] | None = None  # lat_deg, lon_deg, alt_m
        self._controls = Controls(0.0, 0.0, 0.0)

    @property
    def time_s(self) -> float:
        return self.ticks * self.dt_s

    @property
    def landed(self) -> bool:
        return self.touchdown is not None

    def aircraft_state(self) -> AircraftState:
        """The state the autopilot and the reports read; on the ground it is still: JSBSim stops
        at touchdown, and its last velocities are the touchdown's, not the glider's now."""
        f = self.fdm
        e, n, _ = self.home_frame.point_to_local(
            f["position/lat-geod-deg"], f["position/long-gc-deg"], f["position/h-sl-meters"]
        )  # one point in floats: this runs at the inner loops' rate
        alt = f["position/h-sl-meters"] - self.home[2]
        if self.landed:
            return AircraftState(
                float(n), float(e), alt, 0.0, 0.0, 0.0,
                f["attitude/phi-rad"], f["attitude/theta-rad"], f["attitude/psi-rad"],
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            )  # fmt: skip
        return AircraftState(  # positional, in the fields' order: this runs at 50 Hz per unit
            float(n), float(e), alt,
            f["velocities/v-north-fps"] * FT_M,
            f["velocities/v-east-fps"] * FT_M,
            f["velocities/v-down-fps"] * FT_M,
            f["attitude/phi-rad"], f["attitude/theta-rad"], f["attitude/psi-rad"],
            f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"],
            f["velocities/vc-fps"] * FT_M,
            f["aero/beta-rad"],
            f["aero/qbar-psf"] * PSF_PA,
        )  # fmt: skip

    def telemetry(self) -> VehicleTelemetry:
        f = self.fdm
        return VehicleTelemetry(
            time_s=self.time_s,
            lat_deg=f["position/lat-geod-deg"],
            lon_deg=f["position/long-gc-deg"],
            alt_m=f["position/h-sl-meters"],
            state=self.aircraft_state(),
            mode=self.autopilot.mode(self.time_s),
            landed=self.landed,
        )

    def step(self) -> None:
        """One tick: autopilot (every ``control_divisor`` ticks), JSBSim, touchdown check."""
        if self.touchdown is None:
            if self.ticks % self.control_divisor == 0:
                ctl_dt = self.dt_s * self.control_divisor
                self._controls = self.autopilot.update(self.aircraft_state(), self.time_s, ctl_dt)
                f = self.fdm
                f["fcs/aileron-cmd-norm"] = self._controls.aileron
                f["fcs/elevator-cmd-norm"] = self._controls.elevator
                f["fcs/rudder-cmd-norm"] = self._controls.rudder
            self.fdm.run()
            self.fdm_steps += 1
            self._check_touchdown()
        self.ticks += 1

    def _check_touchdown(self) -> None:
        f = self.fdm
        if f["position/h-agl-ft"] * FT_M <= TOUCHDOWN_AGL_M or f["gear/wow"] > 0.5:
            self.touchdown = (
                f["position/lat-geod-deg"],
                f["position/long-gc-deg"],
                f["position/h-sl-meters"],
            )
            self.autopilot.set_landed()
