"""The radio firmware and the medium endpoint, wired in memory (fast mode, lock-stepped)."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest

from swarmlink.adapters.can import TOOL_NODE_ID, decode, encode
from swarmlink.errors import ParameterError
from swarmlink.laws import cc2420
from swarmlink.laws.channel import ChannelParams, Medium
from swarmlink.parts.clock import StepClock
from swarmlink.parts.radio import table53
from swarmlink.parts.radio.air import Air
from swarmlink.parts.radio.loop import RadioLoop, Router, run_lockstep
from swarmlink.parts.radio.node import NodeConfig, RadioNode


def _steady_error_db(node: RadioNode, last: int = 100) -> float:
    rim = np.array([s.rssi_at_server_dbm for s in node.history][-last:])
    return float(np.nanmean(rim) - node.config.r_t_dbm)


def test_table_5_3_static_every_law_settles_within_2_db() -> None:
    nodes, air = table53.nodes(), table53.air(moving=False, seed=0)
    run_lockstep(Router([*nodes, air]), 10.0, table53.PERIOD_S)
    for n in nodes[:5]:
        # ±2 dB: the PA_LEVEL half-step (≤ 1.25 dB, levels 3..7) plus the 1 dB RSSI register step
        assert abs(_steady_error_db(n)) <= 2.0, n
        assert len(n.history) >= 190
        assert n.bad_frame_count == 0
    assert air.bad_frame_count == 0
    # clients started at P_max (Remark 5.1.4) and came down
    assert all(n.history[0].tx_dbm == 0.0 and n.tx_dbm < 0.0 for n in nodes[:5])


def test_lockstep_is_deterministic() -> None:
    def once() -> list[float]:
        nodes = table53.nodes()
        run_lockstep(Router([*nodes, table53.air(moving=True, seed=5)]), 3.0, table53.PERIOD_S)
        return [s.tx_dbm for n in nodes[:5] for s in n.history]

    assert once() == once()


def test_config_frame_retargets_a_client() -> None:
    nodes, air = table53.nodes(), table53.air(seed=1)
    router = Router([*nodes, air])
    run_lockstep(router, 2.0, table53.PERIOD_S)
    cfg = encode("RADIO_CONFIG", TOOL_NODE_ID, target=1, law="centralised_sigmoid", role="client",
                 server=6, pa_level=31, r_t_dbm=-60.0, period_ms=50)
    router.receive(cfg, 2.0)
    assert nodes[0].config.law == "centralised_sigmoid" and nodes[0].config.r_t_dbm == -60.0
    assert nodes[1].config.r_t_dbm == -70.0  # addressed to node 1 only
    for k in range(1, 121):
        router.tick(2.0 + k * table53.PERIOD_S)
    assert abs(_steady_error_db(nodes[0], 40)) <= 2.0
    # an impossible configuration is refused and counted, not applied
    bad = encode("RADIO_CONFIG", TOOL_NODE_ID, target=2, law="all_to_all", role="client",
                 server=6, pa_level=31, r_t_dbm=-60.0, period_ms=50)
    assert nodes[1].on_frame(bad, 9.0) == [] and nodes[1].bad_frame_count == 1
    assert nodes[1].config.law == "centralised_sigmoid"


def test_bad_frames_are_counted_not_raised() -> None:
    node = RadioNode(NodeConfig(node_id=1, server_id=6))
    frames = [
        can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, data=bytes(8)),
        can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\x01"),
        can.Message(arbitration_id=0x08010005, is_extended_id=True, data=bytes(3)),
        can.Message(arbitration_id=0x08010005, is_extended_id=True,
                    data=bytes.fromhex("01df0cff7f000000")),
    ]
    for f in frames:
        assert node.on_frame(f, 0.0) == []
    assert node.bad_frame_count == len(frames)


def test_unanswered_packets_count_as_drops_and_energy_adds_up() -> None:
    node = RadioNode(NodeConfig(node_id=1, server_id=6, period_s=0.1, status_period_s=10.0))
    sent = []
    for k in range(11):
        sent += node.tick(k * 0.1)
    tx = [decode(m) for m in sent if decode(m).name == "RADIO_TX"]
    assert len(tx) == 11 and [f["seq"] for f in tx] == list(range(1, 12))
    assert node.drop_count == 10 and node.tx_count == 11
    airtime = 11 * cc2420.PACKET_AIRTIME_S
    expected = 3.0 * (17.4 * airtime + 18.8 * (1.0 - airtime + cc2420.PACKET_AIRTIME_S))
    assert node.meter.energy_mJ == pytest.approx(expected, rel=1e-6)
    status = {decode(m).name: decode(m) for m in node.status(1.0)}
    assert status["RADIO_STATUS"]["tx_count"] == 11
    assert status["RADIO_STATUS"]["energy_mJ"] == pytest.approx(node.meter.energy_mJ, abs=0.01)
    assert status["RADIO_ERRORS"]["drop_count"] == 10


def test_mesh_peers_run_the_all_to_all_law() -> None:
    n = 4
    r_t_dbm = -65.0
    peers = [RadioNode(NodeConfig(node_id=i + 1, role="peer", law="all_to_all", r_t_dbm=r_t_dbm,
                                  period_s=0.05)) for i in range(n)]
    pos = np.array([[0, 0], [1.5, 0], [0, 1.0], [1.2, 1.4]])
    medium = Medium(n, ChannelParams(shadowing_db=1.0), np.random.default_rng(2))
    air = Air([1, 2, 3, 4], pos, medium)
    run_lockstep(Router([*peers, air]), 3.0, 0.05)
    ev = medium.evaluate(pos, np.array([p.tx_dbm for p in peers]))
    off = ~np.eye(n, dtype=bool)
    e_dbm = 10 * np.log10((10 ** (ev.rss_dbm / 10))[off].reshape(n, n - 1).mean(axis=1))
    # e_i → R_t (5.1.9) up to the PA_LEVEL step and the 1 dB RSSI register
    assert np.all(np.abs(e_dbm - r_t_dbm) <= 2.0), e_dbm
    assert all(p.tx_dbm < 0 for p in peers)
    assert all(math.isfinite(p.meter.energy_mJ) for p in peers)


def test_config_checked_once() -> None:
    with pytest.raises(ParameterError, match="server_id"):
        NodeConfig(node_id=1)
    with pytest.raises(ParameterError, match="law"):
        NodeConfig(node_id=1, server_id=2, law="warp")
    with pytest.raises(ParameterError, match="node_id"):
        NodeConfig(node_id=126, server_id=2)
    with pytest.raises(ParameterError, match="server runs law fixed"):
        NodeConfig(node_id=6, role="server", law="direct")


class _Spy:
    """An endpoint that records what the router hands it; ``node_id`` None = sees everything."""

    def __init__(self, node_id: int | None) -> None:
        if node_id is not None:
            self.node_id = node_id
        self.seen: list[str] = []

    def on_frame(self, msg: can.Message, now_s: float) -> list[can.Message]:
        try:
            self.seen.append(decode(msg).name)
        except Exception:
            self.seen.append("bad")
        return []

    def tick(self, now_s: float) -> list[can.Message]:
        return []


def test_router_hands_a_radio_only_frames_for_it_or_for_all() -> None:
    medium, three, four = _Spy(None), _Spy(3), _Spy(4)
    router = Router([medium, three, four])
    rssi = dict(transmitter=5, seq=1, kind="data", delivered="delivered", lqi=90,
                rssi_dbm=-60.0, cir_db=9.0)
    router.receive(encode("RADIO_RSSI", 127, receiver=3, **rssi), 0.0)
    router.receive(encode("RADIO_ACK", 9, dest=4, seq=1, rssi_dbm=-60.0, tx_dbm=0.0, lqi=90), 0.0)
    router.receive(encode("RADIO_TX", 9, seq=2, pa_level=31, law="fixed", dest=0, tx_dbm=0.0,
                          psdu_bytes=34), 0.0)
    router.receive(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"x"), 0.0)
    assert medium.seen == ["RADIO_RSSI", "RADIO_ACK", "RADIO_TX", "bad"]
    assert three.seen == ["RADIO_RSSI", "RADIO_TX", "bad"]  # its RSSI, the broadcast, the garbage
    assert four.seen == ["RADIO_ACK", "RADIO_TX", "bad"]


def test_router_skips_radios_that_do_not_receive_a_broadcast_frames_name() -> None:
    """A radio that declares ``receives`` gets a broadcast only of those names: the other radios'
    beacons and status are for the medium, and with N radios each would be decoded N times."""
    medium, spy = _Spy(None), _Spy(3)
    spy.receives = frozenset({"RADIO_CONFIG"})
    router = Router([medium, spy])
    router.receive(encode("RADIO_TX", 9, seq=2, pa_level=31, law="fixed", dest=0, tx_dbm=0.0,
                          psdu_bytes=34), 0.0)
    router.receive(encode("RADIO_STATUS", 9, energy_mJ=1.0, tx_count=1, rx_count=1), 0.0)
    router.receive(encode("RADIO_CONFIG", TOOL_NODE_ID, target=0, law="fixed", role="peer",
                          server=1, pa_level=31, r_t_dbm=-60.0, period_ms=100), 0.0)
    router.receive(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"x"), 0.0)
    assert medium.seen == ["RADIO_TX", "RADIO_STATUS", "RADIO_CONFIG", "bad"]
    assert spy.seen == ["RADIO_CONFIG", "bad"]  # garbage still reaches it, to be counted
    assert RadioNode.receives >= {"RADIO_CONFIG", "RADIO_RSSI", "RADIO_ACK", "RADIO_LINK"}
    assert "RADIO_TX" not in RadioNode.receives and "RADIO_POSITION" not in RadioNode.receives


def test_a_noisy_medium_draws_each_report_afresh() -> None:
    """With measurement noise, two packets on one link at one instant (a node sending twice in a
    tick) must not share one draw: the per-instant cache is for a noiseless medium."""
    pos = np.array([[0, 0], [1.5, 0], [0, 1.0]])
    air = Air([1, 2, 3], pos, Medium(3, ChannelParams(measurement_db=2.0), np.random.default_rng(4)))
    by_link: dict = {}
    for seq in (1, 2, 3):
        tx = encode("RADIO_TX", 1, seq=seq, pa_level=31, law="fixed", dest=0, tx_dbm=0.0,
                    psdu_bytes=34)
        for f in map(decode, air.on_frame(tx, 0.0)):
            by_link.setdefault(f["receiver"], []).append(f["rssi_dbm"])
    assert sorted(by_link) == [2, 3]
    assert all(len(set(v)) == 3 for v in by_link.values()), by_link


def test_radio_loop_records_what_it_reads_and_sends_but_not_a_failed_send() -> None:
    """On a real python-can virtual bus. A send failure cannot be provoked on it, so that one
    path is a stand-in: ``send`` raises CanError for one frame ID, as a full TX queue would."""
    class Echo:  # answers every frame with one frame that goes out and one that fails
        def on_frame(self, msg: can.Message, now_s: float) -> list[can.Message]:
            return [can.Message(arbitration_id=0x100, data=b"ok"),
                    can.Message(arbitration_id=0x200, data=b"lost")]

        def tick(self, now_s: float) -> list[can.Message]:
            return []

    with (can.Bus(interface="virtual", channel="serve-record") as ours,
          can.Bus(interface="virtual", channel="serve-record") as theirs):
        real_send = ours.send

        def send(msg: can.Message, timeout: float | None = None) -> None:
            if msg.arbitration_id == 0x200:
                raise can.CanOperationError("transmit buffer full")
            real_send(msg, timeout)

        ours.send = send  # type: ignore[method-assign]
        theirs.send(can.Message(arbitration_id=0x050, data=b"in"))
        router = Router([Echo()])
        recorded: list[can.Message] = []
        loop = RadioLoop(router, ours, StepClock(), record=recorded.append)
        loop.wait(1.0)  # the frame from "theirs" arrives
        loop.poll()
        assert [m.arbitration_id for m in recorded] == [0x050, 0x100]
        assert router.error_count == 1
        heard = theirs.recv(timeout=1.0)
        assert heard is not None and heard.arbitration_id == 0x100
