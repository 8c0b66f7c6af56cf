"""One SITL vehicle without sockets: glider + MAVLink endpoint + the clock it is given.

:class:`~swarmlink.parts.vehicle.loop.VehicleLoop` puts it behind a transport (UDP in a
``swarmlink-sitl`` process, an in-memory link in fast mode): feed it datagrams with
:meth:`SitlNode.receive`, let it catch up with its clock with :meth:`SitlNode.advance`, and send
what :meth:`SitlNode.data_to_send` returns to every address in :meth:`SitlNode.destinations`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping

from swarmlink.adapters.mavlink.codec import Signing, mavlink
from swarmlink.adapters.mavlink.messages import MAV_CMD_SIM_STEP
from swarmlink.errors import ParameterError
from swarmlink.parts.clock import Clock, StepClock
from swarmlink.parts.vehicle.airframe import DEFAULT_AIRCRAFT, InitialState
from swarmlink.parts.vehicle.autopilot import PositionSetpoint
from swarmlink.parts.vehicle.endpoint import (
    ModeSet,
    ParamChanged,
    Peer,
    SetpointReceived,
    SpeedChanged,
    StepRequested,
    VehicleEndpoint,
    param_problem,
)
from swarmlink.parts.vehicle.fdm import Glider
from swarmlink.parts.vehicle.modes import FlightMode

log = logging.getLogger(__name__)
#: how far a lock-step clock goes unless told (``--horizon-s``): a day of flight; a glider is down
#: long before, and a SIM_STEP to 10⁷ s must not set the SITL computing for hours
DEFAULT_HORIZON_S = 86_400.0


class SitlNode:
    """Glider and endpoint wired to a clock; lock-step commands drive a :class:`StepClock`."""

    def __init__(
        self,
        glider: Glider,
        endpoint: VehicleEndpoint,
        clock: Clock,
        outs: tuple[Peer, ...] = (),
        clock_from: Peer | None = None,
        horizon_s: float = DEFAULT_HORIZON_S,
    ):
        self.glider = glider
        self.endpoint = endpoint
        self.clock = clock
        self.outs = tuple(outs)
        #: who may step a lock-stepped clock: the peer given, else the first whose step was taken
        self.clock_owner = clock_from
        self.horizon_s = horizon_s
        self._pending_steps: list[StepRequested] = []
        self._touchdown_sent = False
        for name, value in endpoint.params.items():
            self._apply_param(name, value)
        endpoint.poll(glider.telemetry())

    @property
    def time_s(self) -> float:
        return self.glider.time_s

    def next_tick_s(self) -> float:
        return (self.glider.ticks + 1) * self.glider.dt_s

    def destinations(self) -> list[Peer]:
        """Every peer that has talked to us, then the ``--out`` listeners (no duplicates)."""
        return list(dict.fromkeys([*self.endpoint.peers, *self.outs]))

    def receive(self, data: bytes, peer: Peer) -> None:
        """One datagram from ``peer``; setpoints go to the autopilot at the current sim time."""
        for ev in self.endpoint.receive(data, peer, self.glider.time_s):
            if isinstance(ev, SetpointReceived):
                # a station's position target in GUIDED stands like a goto's: MAVSDK stops
                # streaming its offboard setpoints 3 s after start (it looks for PX4's OFFBOARD)
                held = (self.endpoint.control.mode is FlightMode.GUIDED
                        and isinstance(ev.setpoint, PositionSetpoint))
                self.glider.autopilot.command(ev.setpoint, self.glider.time_s, held=held)
            elif isinstance(ev, SpeedChanged):
                self.glider.autopilot.guided_airspeed_m_s = ev.airspeed_m_s
            elif isinstance(ev, ParamChanged):
                self._apply_param(ev.name, ev.value)
            elif isinstance(ev, StepRequested):
                self._step(ev, peer)
            elif isinstance(ev, ModeSet):
                self._fly_mode(ev)

    def _fly_mode(self, ev: ModeSet) -> None:
        """AUTO drops the held target; the others circle theirs: the point given, home for RTL,
        else where the glider is now."""
        ap = self.glider.autopilot
        if ev.mode is FlightMode.AUTO:
            ap.release()
            return
        if ev.target_ne is not None:
            north, east = ev.target_ne
        elif ev.mode is FlightMode.RTL:
            north, east = 0.0, 0.0
        else:
            s = self.glider.aircraft_state()
            north, east = s.north_m, s.east_m
        ap.command(PositionSetpoint(north, east), self.glider.time_s, held=True)

    def _step(self, ev: StepRequested, peer: Peer) -> None:
        """Lock-step: only the clock's owner moves it, and never past the horizon."""
        ep = self.endpoint
        why = None
        if not isinstance(self.clock, StepClock):
            kind, why = "sim_step_wall_clock", "this SITL runs on the wall clock"
        elif self.clock_owner is not None and peer != self.clock_owner:
            kind, why = "sim_step_foreign", f"the clock is {self.clock_owner!r}'s"
        elif ev.t_s > self.horizon_s:
            kind, why = "sim_step_past_horizon", f"past the horizon {self.horizon_s:g} s"
        if why is not None:
            ep.refuse(kind, f"SIM_STEP({ev.t_s:g}) from {peer!r} refused: {why}")
            ep.ack(MAV_CMD_SIM_STEP, mavlink.MAV_RESULT_DENIED, ev.source_system,
                   ev.source_component)
            return
        assert isinstance(self.clock, StepClock)
        self.clock_owner = peer
        ev = dataclasses.replace(ev, t_s=snap_to_tick(ev.t_s, self.glider.dt_s))
        self.clock.advance_to(ev.t_s)
        self._pending_steps.append(ev)

    def advance(self) -> int:
        """Run the simulation up to the clock; returns the number of ticks run."""
        g, ep = self.glider, self.endpoint
        target = math.floor(self.clock.now_s() / g.dt_s + 1e-9)
        n = 0
        while g.ticks < target:
            g.step()
            n += 1
            if g.landed and not self._touchdown_sent:
                self._touchdown_sent = True
                tm = g.telemetry()
                log.info("touchdown at %.7f, %.7f, %.1f m", tm.lat_deg, tm.lon_deg, tm.alt_m)
                ep.touchdown(tm)
            if g.time_s + 1e-9 >= ep.next_due_s():
                ep.poll(g.telemetry())
        if self._pending_steps:
            done = [s for s in self._pending_steps if math.floor(s.t_s / g.dt_s + 1e-9) <= g.ticks]
            for s in done:
                ep.ack(MAV_CMD_SIM_STEP, mavlink.MAV_RESULT_ACCEPTED,
                       s.source_system, s.source_component)
                self._pending_steps.remove(s)
        return n

    def data_to_send(self) -> list[bytes]:
        return self.endpoint.data_to_send()

    def _apply_param(self, name: str, value: float) -> None:
        ap = self.glider.autopilot
        if name == "SP_TIMEOUT_S":
            ap.setpoint_timeout_s = value
        elif name == "ORBIT_RADIUS_M":
            ap.orbit_radius_m = value
        elif name == "FINAL_GLIDE":
            ap.final_glide = value >= 0.5
        elif name == "BANK_MAX_DEG":
            ap.envelope = dataclasses.replace(ap.envelope, bank_max_rad=math.radians(value))


def snap_to_tick(t_s: float, dt_s: float) -> float:
    """A lock-step target within a float32's resolution of a tick is that tick: SIM_STEP's
    param1 is a float32 (24-bit mantissa), so "run to 0.7 s" arrives as 0.69999999 and would stop
    one tick short, before the 0.7 s report."""
    k = round(t_s / dt_s)
    return k * dt_s if abs(t_s - k * dt_s) <= 2.0**-23 * max(abs(t_s), dt_s) else t_s


def make_node(
    init: InitialState,
    clock: Clock,
    system_id: int = 1,
    aircraft: str = DEFAULT_AIRCRAFT,
    fdm_rate_hz: int = 100,
    outs: tuple[Peer, ...] = (),
    unix_epoch_s: float = 0.0,
    clock_from: Peer | None = None,
    horizon_s: float = DEFAULT_HORIZON_S,
    signing: Signing | None = None,
    params: Mapping[str, float] | None = None,
) -> SitlNode:
    """A vehicle released at ``init``: glider, endpoint (home = the ground under the release).
    ``params``: values of :data:`PARAMS` to start with, as a parameter file gives them."""
    glider = Glider(init, aircraft=aircraft, fdm_rate_hz=fdm_rate_hz)
    env = glider.autopilot.envelope
    endpoint = VehicleEndpoint(system_id, glider.home, unix_epoch_s=unix_epoch_s, signing=signing,
                               airspeed_limits_m_s=(env.airspeed_min_m_s, env.airspeed_max_m_s))
    for name, value in (params or {}).items():
        why = param_problem(name, value)
        if why is not None:
            raise ParameterError(f"vehicle {system_id}: {why}")
        endpoint.params[name] = value
    return SitlNode(glider, endpoint, clock, outs, clock_from, horizon_s)
