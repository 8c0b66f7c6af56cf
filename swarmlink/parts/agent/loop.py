"""An agent's I/O loop: its vehicle on one transport, the swarm hub on another, its radio's
position on the CAN bus, ticking on its vehicle's time (both modes).

The clock is a :class:`~swarmlink.parts.clock.FollowClock` of the vehicle's ``time_boot_ms``, run
on by the base clock between reports (wall × speedup in a process, fast mode's step clock), so a
silent vehicle ages and every agent of a run ticks on the sim time its vehicle flies on. A tick
that comes late is followed by the next a period later, not at once. A dead bus does not stop the
controller: the radio's position just stops going out. Datagrams on the vehicle link that do not
come from the vehicle's address are dropped and counted (``vehicle_foreign``): a forged
EXTENDED_SYS_STATE must not land the unit, a forged position must not move its clock.

Between polls it blocks on its vehicle link alone: the swarm's datagrams wait in their socket
(:data:`SWARM_RECEIVE_BUFFER_BYTES`) and are all read at the next poll, which comes with the
vehicle's next report or the tick, as fast mode reads them once a step; while a poll's
:data:`MAX_DRAIN` leaves more waiting, the next poll comes at once (a flood still gets a busy
reader). The controller uses them only at its tick; woken by each of them instead (five per
peer and second), the agents of a 50-unit sitl run took 0.84–0.88 of a core, against 0.66–0.72
so (``bench/max_n.py``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import can

from swarmlink.adapters.can.bus import TRANSPORT_ERRORS, shutdown
from swarmlink.adapters.contracts import TickRecord
from swarmlink.adapters.mavlink.transport import Address, Transport, wait_readable
from swarmlink.parts.agent.node import Agent, TickOutput
from swarmlink.parts.clock import FollowClock
from swarmlink.parts.ratelog import RateLimitedLog

log = logging.getLogger(__name__)

MAX_DRAIN = 256  # datagrams read per transport and poll: a flood cannot starve the controller
#: the swarm link's receive buffer (the agent CLI's): Linux's default 208 kB holds 256 small
#: datagrams, half a second of a 100-unit swarm's relays at speedup 1 (five per peer and second),
#: a stall's worth; asked for this, Linux grants twice it within net.core.rmem_max (4 MiB here):
#: 5 000, ten seconds of them
SWARM_RECEIVE_BUFFER_BYTES = 1 << 21
HELLO_PERIOD_S = 1.0  # base-clock s between heartbeats to the vehicle, which streams to its peers
NO_FIX_WAIT_S = 0.05  # real s between polls until the vehicle's first fix gives us a clock
TICK_TOLERANCE_S = 1e-6  # a tick due within this is due now (the clock counts whole ms)


class AgentLoop:
    def __init__(
        self,
        agent: Agent,
        vehicle: Transport,
        vehicle_address: Address,
        swarm: Transport,
        hub_address: Address | None,
        bus: can.BusABC | None,
        clock: FollowClock,
        record: Callable[[TickRecord], None] | None = None,
        bus_name: str = "bus",
    ):
        self.agent, self.clock, self.record = agent, clock, record
        self.vehicle, self.vehicle_address = vehicle, vehicle_address
        self.swarm, self.hub_address = swarm, hub_address
        self.bus, self.bus_name = bus, bus_name  # bus_name for messages
        self._next_tick_s = 0.0
        self._next_hello_s = -float("inf")  # base clock
        #: datagrams on the vehicle link from anywhere but ``vehicle_address``: dropped, counted
        self.vehicle_foreign = 0
        self.log = RateLimitedLog(log)

    def poll(self) -> float:
        agent, clock = self.agent, self.clock
        if clock.base.now_s() >= self._next_hello_s:
            self.vehicle.send(agent.hello(), self.vehicle_address)
            self._next_hello_s = clock.base.now_s() + HELLO_PERIOD_S
        for data, addr in self.vehicle.drain(MAX_DRAIN):
            if addr != self.vehicle_address:  # only the vehicle speaks for the vehicle
                self.vehicle_foreign += 1
                self.log.warn("vehicle_foreign", clock.base.now_s(),
                              f"datagram from {addr!r} on the vehicle link dropped: the vehicle is "
                              f"{self.vehicle_address!r} ({self.vehicle_foreign} so far)")
                continue
            agent.on_vehicle(data, clock.now_s())
            if agent.own is not None:
                clock.heard(agent.own.time_boot_ms / 1000.0)
        swarm = self.swarm.drain(MAX_DRAIN)
        for data, _ in swarm:
            agent.on_swarm(data, clock.now_s())
        backlog = len(swarm) == MAX_DRAIN  # more may wait: poll again at once, not at the tick
        if agent.own is None:  # no fix, no clock to tick on: block on the sockets, do not spin
            return 0.0 if backlog else NO_FIX_WAIT_S
        now = clock.now_s()
        if now + TICK_TOLERANCE_S >= self._next_tick_s:
            self._next_tick_s += agent.cfg.dt_s
            if self._next_tick_s <= now + TICK_TOLERANCE_S:
                self._next_tick_s = now + agent.cfg.dt_s
            self._send(agent.tick(now))
        return 0.0 if backlog else clock.real_s_until(self._next_tick_s)

    def _send(self, out: TickOutput) -> None:
        for data in out.to_vehicle:
            self.vehicle.send(data, self.vehicle_address)
        if self.hub_address is not None:
            for data in out.to_swarm:
                self.swarm.send(data, self.hub_address)
        if self.bus is not None:
            try:
                for m in out.to_can:
                    self.bus.send(m)
            except TRANSPORT_ERRORS as err:  # a dead bus must not stop the controller
                log.error("%s lost (%s: %s); no more radio positions", self.bus_name,
                          type(err).__name__, err)
                shutdown(self.bus)
                self.bus = None
        if self.record is not None and out.record is not None:
            self.record(out.record)

    def rejections(self) -> dict[str, int]:
        """Everything refused so far, by kind: what ``--counters`` writes at exit."""
        ep = self.agent.endpoint
        bad_sig = ep.vehicle_parser.bad_signatures + ep.swarm_parser.bad_signatures
        return {"vehicle_foreign": self.vehicle_foreign, "peer_msgs": ep.rejected_peer_msgs,
                "undecodable": ep.vehicle_parser.rejected + ep.swarm_parser.rejected - bad_sig,
                "bad_signature": bad_sig}

    def wait(self, timeout_s: float) -> None:
        """Until the vehicle says something or ``timeout_s`` passes; the swarm's datagrams wait
        for the next poll (the module's docstring says why)."""
        wait_readable([self.vehicle], timeout_s)

    def close(self) -> None:
        if self.bus is not None:
            shutdown(self.bus)
        self.vehicle.close()
        self.swarm.close()
