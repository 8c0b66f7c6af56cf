"""The agent's MAVLink 2 face, sans-I/O: datagrams in, typed events out; what to say in, datagrams
out. The controller never sees MAVLink, as the SITL's autopilot never does.

* From its vehicle: GLOBAL_POSITION_INT (kept, and forwarded to the swarm at most every
  ``SWARM_PERIOD_S``), EXTENDED_SYS_STATE (landed), COMMAND_ACK of the commands it asks,
  PARAM_VALUE of the parameters it asks for.
* From the swarm network: peers' GLOBAL_POSITION_INT, their agents' reference points
  (POSITION_TARGET_GLOBAL_INT, MAVLink's "current commanded position", component
  MAV_COMP_ID_ONBOARD_COMPUTER) and stages (HEARTBEAT ``custom_mode``). Anything else, or from a
  system id that is not a peer's, is counted in ``rejected_peer_msgs`` and dropped.
* To its vehicle: the setpoints, and until ACKed, once per ``COMMAND_RETRY_S``: fly the scenario's
  airspeed when guided (MAV_CMD_DO_CHANGE_SPEED) and no ATTITUDE stream (SET_MESSAGE_INTERVAL −1);
  until answered, PARAM_REQUEST_READ of the parameters asked for (:meth:`AgentEndpoint.ask_param`).
"""

from __future__ import annotations

from dataclasses import dataclass

from swarmlink.adapters.mavlink.codec import DatagramParser, Encoder, Signing, mavlink
from swarmlink.adapters.mavlink.messages import (
    AttitudeTarget,
    GlobalPosition,
    PositionTarget,
    command_long,
)
from swarmlink.laws.formation import Stage

M = mavlink
COMP_AGENT = M.MAV_COMP_ID_ONBOARD_COMPUTER  # 191: the agent's own component id
SWARM_PERIOD_S = 0.5  # own position and reference point to the swarm at most this often (2 Hz)
HEARTBEAT_PERIOD_S = 1.0  # MAVLink's heartbeat rule
COMMAND_RETRY_S = 1.0  # an unanswered command is sent again after this long
_STAGES = {int(s) for s in Stage}


@dataclass(frozen=True)
class OwnPosition:
    position: GlobalPosition


@dataclass(frozen=True)
class OwnLanded:
    """The vehicle says it is on the ground (EXTENDED_SYS_STATE landed_state ON_GROUND)."""


@dataclass(frozen=True)
class PeerPosition:
    unit: int
    position: GlobalPosition


@dataclass(frozen=True)
class PeerReference:
    unit: int
    target: PositionTarget  # its reference point; ``alt_m`` carries the sender's height


@dataclass(frozen=True)
class PeerStage:
    unit: int
    stage: Stage


@dataclass(frozen=True)
class OwnParam:
    """The vehicle's PARAM_VALUE: the value in force (an answer, or after anyone's PARAM_SET)."""

    name: str
    value: float


VehicleEvent = OwnPosition | OwnLanded | OwnParam
SwarmEvent = PeerPosition | PeerReference | PeerStage


class AgentEndpoint:
    """MAVLink 2 endpoint of one unit's agent (system ``system_id``, component COMP_AGENT)."""

    def __init__(self, system_id: int, n_units: int, airspeed_m_s: float,
                 signing: Signing | None = None):
        self.system_id, self.n_units = system_id, n_units
        self.encoder = Encoder(system_id, COMP_AGENT, signing)
        self.vehicle_parser = DatagramParser(signing)
        self.swarm_parser = DatagramParser(signing)
        self.rejected_peer_msgs = 0
        self.last_setpoint: bytes | None = None
        self._forward: list[bytes] = []
        self._next_forward_s = self._next_heartbeat_s = 0.0
        self._next_reference_s = self._next_command_s = 0.0
        self.pending_commands: dict[int, tuple[float, ...]] = {
            M.MAV_CMD_DO_CHANGE_SPEED: (0.0, airspeed_m_s, -1.0),
            M.MAV_CMD_SET_MESSAGE_INTERVAL: (float(M.MAVLINK_MSG_ID_ATTITUDE), -1.0),
        }
        self.pending_params: set[str] = set()  # asked for, not yet answered

    # --- in ---------------------------------------------------------------------------------------
    def from_vehicle(self, data: bytes, now_s: float) -> list[VehicleEvent]:
        events: list[VehicleEvent] = []
        for msg in self.vehicle_parser.feed(data):
            if msg.get_srcSystem() != self.system_id:
                continue
            kind = msg.get_type()
            if kind == "GLOBAL_POSITION_INT":
                pos = GlobalPosition.from_mavlink(msg)
                if not pos.in_range:
                    self.rejected_peer_msgs += 1
                    continue
                events.append(OwnPosition(pos))
                if now_s >= self._next_forward_s:
                    self._forward.append(bytes(msg.get_msgbuf()))
                    self._next_forward_s = now_s + SWARM_PERIOD_S
            elif kind == "EXTENDED_SYS_STATE":
                if msg.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
                    events.append(OwnLanded())
            elif kind == "COMMAND_ACK" and msg.command in self.pending_commands:
                if msg.result == M.MAV_RESULT_ACCEPTED:
                    self.pending_commands.pop(msg.command)
            elif kind == "PARAM_VALUE":
                self.pending_params.discard(msg.param_id)  # pymavlink's str, NULs cut
                events.append(OwnParam(msg.param_id, float(msg.param_value)))
        return events

    def from_swarm(self, data: bytes) -> list[SwarmEvent]:
        events: list[SwarmEvent] = []
        for msg in self.swarm_parser.feed(data):
            unit = msg.get_srcSystem() - 1
            if unit == self.system_id - 1:
                continue  # our own, relayed back
            if not 0 <= unit < self.n_units:
                self.rejected_peer_msgs += 1
                continue
            memo = getattr(msg, _PEER_EVENT, None)
            if memo is None:  # in fast mode one parsed message reaches every peer: read it once
                memo = _peer_event(unit, msg)
                setattr(msg, _PEER_EVENT, memo)
            event, unusable = memo
            self.rejected_peer_msgs += unusable
            if event is not None:
                events.append(event)
        return events

    # --- out --------------------------------------------------------------------------------------
    def to_swarm(self, now_s: float, stage: int) -> list[bytes]:
        """Own positions waiting to go to the swarm, and the stage heartbeat when due."""
        out, self._forward = self._forward, []
        if now_s >= self._next_heartbeat_s:
            out.append(self.heartbeat(stage))
            self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S
        return out

    def ask_param(self, name: str) -> None:
        """Ask the vehicle for ``name`` with :meth:`commands` until a PARAM_VALUE of it comes."""
        self.pending_params.add(name)

    def commands(self, now_s: float) -> list[bytes]:
        """The commands not yet ACKed and the parameters not yet answered, when their retry is
        due."""
        if not (self.pending_commands or self.pending_params) or now_s < self._next_command_s:
            return []
        self._next_command_s = now_s + COMMAND_RETRY_S
        target = self.system_id, M.MAV_COMP_ID_AUTOPILOT1
        return [
            *(self.encoder.pack(command_long(*target, cmd, *p))
              for cmd, p in self.pending_commands.items()),
            *(self.encoder.pack(M.MAVLink_param_request_read_message(*target, name.encode(), -1))
              for name in sorted(self.pending_params)),
        ]

    def reference_due(self, now_s: float) -> bool:
        if now_s < self._next_reference_s:
            return False
        self._next_reference_s = now_s + SWARM_PERIOD_S
        return True

    def reference(self, target: PositionTarget) -> bytes:
        """POSITION_TARGET_GLOBAL_INT, MAVLink's "current commanded position": the reference."""
        return self.encoder.pack(target.to_report())

    def setpoint(self, target: PositionTarget | AttitudeTarget) -> bytes:
        """SET_POSITION_TARGET_GLOBAL_INT or SET_ATTITUDE_TARGET for our vehicle; kept, so a hold
        can repeat it."""
        msg = (
            target.to_setpoint(self.system_id) if isinstance(target, PositionTarget)
            else target.to_mavlink(self.system_id)
        )  # fmt: skip
        self.last_setpoint = self.encoder.pack(msg)
        return self.last_setpoint

    def heartbeat(self, stage: int) -> bytes:
        """HEARTBEAT as an onboard controller; ``custom_mode`` is the formation stage."""
        return self.encoder.pack(
            mavlink.MAVLink_heartbeat_message(
                M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, int(stage),
                M.MAV_STATE_ACTIVE, 3,
            )
        )  # fmt: skip


_PEER_EVENT = "_swarmlink_peer_event"  # what a parsed peer message said, kept on the message


def _peer_event(unit: int, msg: mavlink.MAVLink_message) -> tuple[SwarmEvent | None, bool]:
    """What a peer's message says (None for what we do not use), and whether it was a position
    or reference we cannot use (counted)."""
    kind, ours = msg.get_type(), msg.get_srcComponent() == COMP_AGENT
    event: SwarmEvent | None = None
    if kind == "GLOBAL_POSITION_INT":
        pos = GlobalPosition.from_mavlink(msg)
        event = PeerPosition(unit, pos) if pos.in_range else None
    elif kind == "POSITION_TARGET_GLOBAL_INT" and ours:
        target = PositionTarget.from_mavlink(msg)
        event = PeerReference(unit, target) if target.in_range and target.finite else None
    elif kind == "HEARTBEAT" and ours:
        stage = msg.custom_mode  # one we do not know is no error of the peer's datagram
        return (PeerStage(unit, Stage(stage)) if stage in _STAGES else None), False
    else:
        return None, False
    return event, event is None
