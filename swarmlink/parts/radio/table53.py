"""The thesis' Table 5.3 experiment: five MicaZ clients, one server, R_t = −70 dBm (§5.2.5).

Client k runs the k-th law of Table 5.3; node 6 is the server. The thesis gives no geometry, so we
fix one (clients 0.5–2 m from the server, free-space exponent, a 2 dB reciprocal shadowing) that
keeps every client's target power inside the CC2420's −25..0 dBm.
"""

from __future__ import annotations

import math

import numpy as np

from swarmlink.laws.channel import ChannelParams, Medium
from swarmlink.parts.radio.air import Air, Motion
from swarmlink.parts.radio.node import NodeConfig, RadioNode, Role

LAWS_TABLE_5_3 = (  # thesis Table 5.3, clients 1..5
    "centralised_linear",
    "centralised_sigmoid",
    "decentralised_linear",
    "decentralised_sigmoid",
    "direct",
)
SERVER_ID = 6
CLIENT_IDS = (1, 2, 3, 4, 5)
R_T_DBM = -70.0  # thesis §5.2.5: target received power at the server
DISTANCES_M = (0.5, 0.8, 1.2, 1.6, 2.0)  # our choice: client k's distance from the server
PERIOD_S = 0.05  # one packet per 50 ms (our choice)
# Table 5.2: E(R_0^i) − E(R_0^m), each client's transmit-antenna asymmetry against the server, dB
ASYMMETRY_DB = (-0.28, -1.65, -0.92, 0.0, 1.99)

STATIC = ChannelParams(exponent=2.0, shadowing_db=2.0, measurement_db=1.0)
MOVING = ChannelParams(exponent=2.0, shadowing_db=2.0, measurement_db=1.0, fading_db=3.0,
                       coherence_s=0.5)


def positions_m() -> np.ndarray:
    """Clients on a spiral around the server at the origin; rows follow CLIENT_IDS + server."""
    ang = np.linspace(0.0, 2 * math.pi, len(CLIENT_IDS), endpoint=False)
    d = np.array(DISTANCES_M)
    clients = np.c_[d * np.cos(ang), d * np.sin(ang)]
    return np.vstack([clients, [0.0, 0.0]])


def server_motion(seed: int, speed_m_s: float = 0.3, radius_m: float = 0.8) -> Motion:
    """A smooth pseudo-random walk of the server inside radius_m: a sum of three sinusoids."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.2, 1.0, size=(3, 2)) * speed_m_s / radius_m
    ph = rng.uniform(0.0, 2 * math.pi, size=(3, 2))
    base = positions_m()

    def at(now_s: float) -> np.ndarray:
        pos = base.copy()
        pos[-1] = (radius_m / 3.0) * np.sin(w * now_s + ph).sum(axis=0)
        return pos

    return at


def nodes(period_s: float = PERIOD_S) -> list[RadioNode]:
    """Clients 1–5 with the laws of Table 5.3, starting at P_max, and the server, node 6."""
    out = [
        RadioNode(NodeConfig(node_id=nid, law=law, r_t_dbm=R_T_DBM, server_id=SERVER_ID,
                             period_s=period_s))
        for nid, law in zip(CLIENT_IDS, LAWS_TABLE_5_3, strict=True)
    ]
    out.append(RadioNode(NodeConfig(node_id=SERVER_ID, role=Role.SERVER, law="fixed",
                                    period_s=period_s)))
    return out


def air(
    moving: bool = False, seed: int = 0, asymmetric: bool = False,
    params: ChannelParams | None = None,
) -> Air:
    """The medium between the six radios; ``asymmetric`` applies Table 5.2's antenna offsets."""
    if params is None:
        params = MOVING if moving else STATIC
    tx_gain = np.r_[ASYMMETRY_DB, 0.0] if asymmetric else None
    medium = Medium(len(CLIENT_IDS) + 1, params, np.random.default_rng(seed), tx_gain_db=tx_gain)
    motion = server_motion(seed + 1) if moving else None
    return Air([*CLIENT_IDS, SERVER_ID], positions_m(), medium, motion)
