"""The medium with airtime (mac = "csma"): when reports come, who collides, who hears through it;
and the mesh's feedback carried in the beacons (RADIO_LINK) instead of one ACK per peer."""

from __future__ import annotations

import numpy as np
import pytest

from swarmlink.adapters.can import decode, encode
from swarmlink.errors import ParameterError
from swarmlink.laws import mac
from swarmlink.laws.channel import ChannelParams, Medium
from swarmlink.parts.radio.air import Air
from swarmlink.parts.radio.loop import Router, run_lockstep
from swarmlink.parts.radio.node import LINK_ENTRIES_MAX, NodeConfig, RadioNode

#: the swarm's channel (scenario.schema: R_0 −5 dBm at 10 cm, γ_t 0 dB under CSMA), no shadowing
SWARM = ChannelParams(r0_dbm=-5.0, gamma_t=1.0, shadowing_db=0.0)


def _tx(node: int, seq: int, tx_dbm: float = 0.0, psdu: int = 34):
    return encode("RADIO_TX", node, seq=seq, pa_level=31, law="fixed", dest=0, tx_dbm=tx_dbm,
                  psdu_bytes=psdu)


def _air(pos, params: ChannelParams = SWARM, seed: int = 0) -> Air:
    n = len(pos)
    return Air(list(range(1, n + 1)), np.array(pos, float), Medium(n, params, np.random.default_rng(seed)),
               mac="csma")


def _reports(frames) -> dict[tuple[int, int], str]:
    return {(f["transmitter"], f["receiver"]): f["delivered"] for f in map(decode, frames)}


def _rounds(air: Air, a: int, b: int, n: int):
    """``n`` rounds 0.1 s apart in which radios ``a`` and ``b`` queue a 127-byte packet at the
    same instant; yields each round's reports, {(transmitter, receiver): verdict}."""
    for k in range(n):
        air.on_frame(_tx(a, k % 256, psdu=127), k * 0.1)
        air.on_frame(_tx(b, k % 256, psdu=127), k * 0.1)
        yield _reports(air.tick(k * 0.1 + 0.05))


def test_a_packet_is_judged_once_it_has_left_the_air() -> None:
    air = _air([[0, 0], [100, 0], [0, 100]])
    assert air.on_frame(_tx(1, 1), 0.0) == []  # handed to the MAC, not on air yet
    assert air.tick(0.001) == []  # backoff + CCA + turnaround + 1.28 ms: not over at 1 ms
    got = _reports(air.tick(0.01))
    assert got == {(1, 2): "delivered", (1, 3): "delivered"}
    assert air.packets == 1 and air.channel_load(1.0) == pytest.approx(mac.airtime_s(34))


def test_hidden_terminals_collide_at_the_radio_between_them() -> None:
    """1 and 3 are 6 km apart: each reads the other at −100 dBm, below the −77 dBm CCA threshold,
    so both find the channel clear; at 2, halfway, their packets arrive equally strong."""
    air = _air([[0, 0], [3000, 0], [6000, 0]])
    collided = clean = 0
    for got in _rounds(air, 1, 3, 200):
        collided += got[(1, 2)] == got[(3, 2)] == "lost"
        clean += got[(1, 2)] == got[(3, 2)] == "delivered"
    # two 4.3 ms packets, each 0–7 backoffs of 0.32 ms: they overlap nearly every time; the few
    # that do not are heard. (At 2, neither is ever heard alone through the other: SINR ≈ 0 dB.)
    assert collided > 150 and collided + clean == 200


def test_a_more_sensitive_cca_turns_hidden_terminals_into_deferring_ones() -> None:
    """The same 6 km line with the CCA at −99 dBm (radio.medium.cca_dbm): 1 and 3 now hear each
    other above the −100 dBm noise floor, so only a shared backoff slot (1 in 8) lets them collide
    at 2. A threshold at or below the noise floor would never find the channel clear: refused."""
    from dataclasses import replace

    with pytest.raises(ParameterError, match="cca_dbm"):
        _air([[0, 0], [1, 0]], replace(SWARM, cca_dbm=-100.0))
    air = _air([[0, 0], [3000, 0], [6000, 0]], replace(SWARM, cca_dbm=-99.0))
    collided = sum(got[(1, 2)] == got[(3, 2)] == "lost" for got in _rounds(air, 1, 3, 200))
    assert collided / 200 == pytest.approx(1 / 8, abs=0.07)


@pytest.mark.parametrize(("cca_mode", "expected"), [(1, 1.0), (3, 22 / 64)])
def test_carrier_sense_defers_to_frames_too_faint_for_the_energy_threshold(cca_mode, expected) -> None:
    """1 and 3 are 1.5 km apart: each reads the other at −88.5 dBm, below the −77 dBm energy
    threshold but above the −95 dBm sensitivity. Energy only (mode 1): both find the channel
    clear and their 4.3 ms packets collide at 2, halfway, nearly always. The CC2420's reset mode
    3 also reports busy while it receives a frame, which it knows once the frame's preamble and
    SFD are in (160 µs): a radio whose CCA ends that long after the other began defers. Backoff
    slots 0–7 each: the same slot (8 of 64 pairs) or adjacent ones (14: the CCA ends 128 µs
    after a slot boundary, before the other's SFD) still collide, 22 in 64."""
    from dataclasses import replace

    air = _air([[0, 0], [750, 0], [1500, 0]], replace(SWARM, cca_mode=cca_mode))
    collided = sum(got[(1, 2)] == got[(3, 2)] == "lost" for got in _rounds(air, 1, 3, 400))
    assert collided / 400 == pytest.approx(expected, abs=0.07)  # 400 draws: σ ≈ 0.024


def test_a_radio_that_hears_its_neighbour_defers_instead_of_colliding() -> None:
    air = _air([[0, 0], [50, 0], [25, 40]])
    lost = sum(got[(1, 3)] == "lost" or got[(2, 3)] == "lost" for got in _rounds(air, 1, 2, 200))
    # only when both draw the same backoff slot (1 in 8) do they both find the channel clear
    assert lost / 200 == pytest.approx(1 / 8, abs=0.07)


def test_a_radio_on_air_hears_nothing_else() -> None:
    air = _air([[0, 0], [50, 0]])
    deaf = 0
    for got in _rounds(air, 1, 2, 100):
        overlapped = got[(1, 2)] == got[(2, 1)] == "lost"
        deaf += overlapped
        assert overlapped or got[(1, 2)] == got[(2, 1)] == "delivered"
    assert deaf > 0


def test_air_checks_its_mac_and_jitter() -> None:
    m = Medium(2, SWARM)
    with pytest.raises(ParameterError, match="mac"):
        Air([1, 2], np.zeros((2, 2)), m, mac="aloha")
    with pytest.raises(ParameterError, match="jitter"):
        Air([1, 2], np.zeros((2, 2)), m, mac="csma", handoff_jitter_s=-1.0)


def _mesh(n: int, mac_name: str, r_t_dbm: float, spacing_m: float = 40.0, seed: int = 3):
    peers = [RadioNode(NodeConfig(node_id=i + 1, role="peer", law="all_to_all", r_t_dbm=r_t_dbm,
                                  period_s=1.0, phase_s=(i * 0.37) % 1.0)) for i in range(n)]
    side = int(np.ceil(np.sqrt(n)))
    pos = spacing_m * np.c_[np.arange(n) % side, np.arange(n) // side].astype(float)
    medium = Medium(n, ChannelParams(r0_dbm=-5.0, gamma_t=1.0, shadowing_db=1.0),
                    np.random.default_rng(seed))
    air = Air(list(range(1, n + 1)), pos, medium, mac=mac_name, handoff_jitter_s=0.1)
    return peers, air, pos, medium


def test_a_mesh_larger_than_one_beacon_table_closes_the_all_to_all_loop() -> None:
    """20 peers, 4 table entries a beacon: each peer hears of itself from a peer every 5 beacons,
    takes it as that beacon's gain, and still drives the mean RSS at its peers to R_t (5.1.9).
    (Under cdma 20 radios on air at once are past the Fig 5.4 capacity; test_radio_node has
    the four-peer cdma mesh.)"""
    n, r_t = 20, -72.0  # on this 200 m grid a node at 0 dBm reaches −61…−65 dBm on average
    peers, air, pos, medium = _mesh(n, "csma", r_t)
    frames: list = []
    run_lockstep(Router([*peers, air], tap=frames.append), 40.0, 0.05)
    g = medium.gains_db(pos)
    rss = 10 ** ((np.array([p.tx_dbm for p in peers])[:, None] + g) / 10)
    off = ~np.eye(n, dtype=bool)
    e_dbm = 10 * np.log10(rss[off].reshape(n, n - 1).mean(axis=1))
    # PA_LEVEL steps and the 1 dB RSSI register: ±2 dB, as for the four-peer mesh
    assert np.all(np.abs(e_dbm - r_t) <= 2.0), e_dbm
    assert all(p.tx_dbm < 0 for p in peers)  # the law acted: nobody is pinned at P_max
    # what each node learnt of its links from the tables is the link's gain, to the register's 1 dB
    err = [gd - g[i, j - 1] for i, p in enumerate(peers) for j, (gd, *_) in p._gain_db.items()]
    assert len(err) == n * (n - 1) and np.max(np.abs(err)) <= 1.0
    names = [decode(m).name for m in frames]
    beacons = names.count("RADIO_TX")
    # the feedback rides on the beacons: at most LINK_ENTRIES_MAX entries each, and no ACKs
    assert "RADIO_ACK" not in names and 0 < names.count("RADIO_LINK") <= LINK_ENTRIES_MAX * beacons


def test_an_entry_in_a_beacon_that_was_not_heard_is_not_used() -> None:
    node = RadioNode(NodeConfig(node_id=1, role="peer", law="all_to_all", period_s=1.0))
    node.tick(0.0)  # our beacon seq 1 at 0 dBm
    entry = encode("RADIO_LINK", 2, seq=5, peer=1, peer_seq=1, lqi=100, rssi_dbm=-60.0)

    def verdict(delivered: str):
        return encode("RADIO_RSSI", 127, receiver=1, transmitter=2, seq=5, kind="data",
                      delivered=delivered, lqi=100, rssi_dbm=-61.0, cir_db=20.0)

    node.on_frame(entry, 0.5)
    node.on_frame(verdict("lost"), 0.5)
    assert node._gain_db == {}
    node.on_frame(entry, 0.6)
    node.on_frame(verdict("delivered"), 0.6)
    # heard at −60 dBm of our 0 dBm beacon: G = −60 dB, of our latest beacon (lag 0)
    assert node._gain_db == {2: (-60.0, 0.6, 0, 1)}


def test_a_radio_its_peers_stopped_hearing_raises_its_power() -> None:
    """Two peers 2 m apart settle near −10 dBm for R_t = −75 dBm; 40 m apart neither hears the
    other at that power. Their last reports say the link was fine: without the stale rule each
    would hold −10 dBm for ever; with it, an unrefreshed report counts at the sensitivity."""
    from swarmlink.parts.radio import table53

    peers = [RadioNode(NodeConfig(node_id=k + 1, role="peer", law="all_to_all", r_t_dbm=-75.0))
             for k in range(2)]
    air = Air([1, 2], np.array([(0, 0, 0), (2, 0, 0)], float),
              Medium(2, table53.STATIC, np.random.default_rng(0)))
    router = Router([*peers, air])
    for k in range(40):
        router.tick(k * 0.05)
    assert all(p.tx_dbm <= -8.0 for p in peers)
    router.receive(encode("RADIO_POSITION", 2, x_m=40.0, y_m=0.0, z_m=0.0), 2.0)
    heard = []
    for k in range(40, 200):
        heard += [f for f in map(decode, router.tick(k * 0.05))
                  if f.name == "RADIO_RSSI" and f["delivered"] == "delivered"]
    assert max(p.tx_dbm for p in peers) >= -4.0 and heard


def test_a_finite_range_reports_a_broadcast_only_at_the_radios_within_it() -> None:
    pos = [[0, 0], [100, 0], [0, 250], [400, 300]]  # 100, 250 and 500 m from radio 1
    near = Air([1, 2, 3, 4], np.array(pos, float), Medium(4, SWARM, np.random.default_rng(0)),
               mac="csma", range_m=300.0)
    near.on_frame(_tx(1, 1), 0.0)
    assert set(_reports(near.tick(0.01))) == {(1, 2), (1, 3)}  # not at radio 4, 500 m away
    everyone = _air(pos)
    everyone.on_frame(_tx(1, 1), 0.0)
    assert set(_reports(everyone.tick(0.01))) == {(1, 2), (1, 3), (1, 4)}
    with pytest.raises(ParameterError, match="range_m"):
        Air([1, 2], np.zeros((2, 2)), Medium(2, SWARM), range_m=0.0)
