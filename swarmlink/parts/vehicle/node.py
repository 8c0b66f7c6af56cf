"""One SITL vehicle without sockets: glider + MAVLink endpoint + the clock it is given.

The same object runs behind a UDP socket (:mod:`sitl.cli`) or in one process with no transport at
all (``fast`` mode, :class:`swarmlink.swarm.FastSwarm`): feed it datagrams with
:meth:`SitlNode.receive`, let it catch up with its clock with :meth:`SitlNode.advance`, and send
what :meth:`SitlNode.data_to_send` returns to every address in :meth:`SitlNode.destinations`.
"""

from __future__ import annotations

import dataclasses
import logging
import math

from swarmlink.adapters.mavlink.codec import mavlink
from swarmlink.parts.clock import Clock, StepClock
from swarmlink.parts.vehicle.endpoint import (
    MAV_CMD_SIM_STEP,
    ParamChanged,
    Peer,
    SetpointReceived,
    SpeedChanged,
    StepRequested,
    VehicleEndpoint,
)
from swarmlink.parts.vehicle.fdm import DEFAULT_AIRCRAFT, Glider, InitialState

log = logging.getLogger(__name__)


class SitlNode:
    """Glider and endpoint wired to a clock; lock-step commands drive a :class:`StepClock`."""

    def __init__(
        self,
        glider: Glider,
        endpoint: VehicleEndpoint,
        clock: Clock,
        outs: tuple[Peer, ...] = (),
    ):
        self.glider = glider
        self.endpoint = endpoint
        self.clock = clock
        self.outs = tuple(outs)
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
                self.glider.autopilot.command(ev.setpoint, self.glider.time_s)
            elif isinstance(ev, SpeedChanged):
                self.glider.autopilot.guided_airspeed_m_s = ev.airspeed_m_s
            elif isinstance(ev, ParamChanged):
                self._apply_param(ev.name, ev.value)
            elif isinstance(ev, StepRequested):
                if isinstance(self.clock, StepClock):
                    self.clock.advance_to(ev.t_s)
                    self._pending_steps.append(ev)
                else:
                    log.warning("SIM_STEP from %r refused: this SITL runs on the wall clock", peer)
                    self.endpoint.ack(
                        MAV_CMD_SIM_STEP, mavlink.MAV_RESULT_DENIED,
                        ev.source_system, ev.source_component,
                    )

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
        elif name == "BANK_MAX_DEG":
            ap.envelope = dataclasses.replace(ap.envelope, bank_max_rad=math.radians(value))


def make_node(
    init: InitialState,
    clock: Clock,
    system_id: int = 1,
    aircraft: str = DEFAULT_AIRCRAFT,
    fdm_rate_hz: int = 100,
    outs: tuple[Peer, ...] = (),
    unix_epoch_s: float = 0.0,
) -> SitlNode:
    """A vehicle released at ``init``: glider, endpoint (home = the ground under the release)."""
    glider = Glider(init, aircraft=aircraft, fdm_rate_hz=fdm_rate_hz)
    endpoint = VehicleEndpoint(system_id, glider.home, unix_epoch_s=unix_epoch_s)
    return SitlNode(glider, endpoint, clock, outs)
