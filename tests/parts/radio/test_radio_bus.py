"""Bus-level integration: real processes on a real python-can-remote server on 127.0.0.1.

Layout of every test here: the plugin's bus server (OS-chosen port), a medium process
(the RF channel, source node 127), the Table 5.3 server (node 6) in one process, clients 1–5 in
another, and the test itself as one more bus client that watches (and, below, floods) the bus.
Every child is bounded by --duration-s and terminated in the fixture's finalizer.
"""

from __future__ import annotations

import time

import can
import numpy as np
import pytest

from swarmlink.adapters.can import decode, encode
from swarmlink.adapters.can.bus import open_bus
from swarmlink.parts.radio import table53
from swarmlink.run.children import Child
from swarmlink.testing.fuzz import bad_frames


@pytest.fixture
def bus_spec(swarmlink_can_bus) -> str:
    return swarmlink_can_bus.spec


def _radio(procs, *args: object) -> Child:
    """``swarmlink-radio ARGS`` as a child of the test."""
    return procs.module("radio", "swarmlink.parts.radio", *args)


def _table_5_3(procs, spec: str, duration_s: float) -> list[Child]:
    d = str(duration_s)
    started = []
    for args in (
        ("medium", "--bus", spec, "--duration-s", d),
        ("nodes", "--bus", spec, "--nodes", "6", "--role", "server", "--duration-s", d,
         "--status-period-s", "0.5"),
        ("--bus", spec, "--nodes", "1-5", "--server-id", "6", "--law",
         ",".join(table53.LAWS_TABLE_5_3), "--duration-s", d, "--status-period-s", "0.5"),
    ):
        child = _radio(procs, *args)
        assert child.ready.program == "swarmlink-radio" and child.ready["bus"] == spec
        started.append(child)
    return started


def test_bus_server_carries_frames_between_processes(bus_spec: str) -> None:
    a, b = open_bus(bus_spec), open_bus(bus_spec)
    try:
        for k in range(100):
            a.send(encode("RADIO_TX", 4, seq=k, pa_level=3, law="fixed", dest=0, tx_dbm=-25.0, psdu_bytes=34))
        got = []
        while len(got) < 100 and (m := b.recv(timeout=10.0)) is not None:
            got.append(decode(m)["seq"])
        assert got == list(range(100))
    finally:
        a.shutdown()
        b.shutdown()


def test_receive_filters_are_applied_by_the_server(bus_spec: str) -> None:
    """A client that names its frames gets only those, from any node; ``()`` gets none."""
    tx = open_bus(bus_spec)
    rssi_only = open_bus(bus_spec, receive=("RADIO_RSSI",))
    nothing = open_bus(bus_spec, receive=())
    everything = open_bus(bus_spec)
    try:
        for k in range(20):
            tx.send(encode("RADIO_TX", 4, seq=k, pa_level=3, law="fixed", dest=0, tx_dbm=-25.0,
                           psdu_bytes=34))
            tx.send(encode("RADIO_RSSI", 127, receiver=5, transmitter=4, seq=k, kind="data",
                           delivered="delivered", lqi=100, rssi_dbm=-60.0, cir_db=10.0))
        all_names = []
        while len(all_names) < 40 and (m := everything.recv(timeout=10.0)) is not None:
            all_names.append(decode(m).name)
        assert all_names.count("RADIO_TX") == all_names.count("RADIO_RSSI") == 20
        got = []
        while (m := rssi_only.recv(timeout=0.5)) is not None:
            got.append((decode(m).name, decode(m)["seq"]))
        assert got == [("RADIO_RSSI", k) for k in range(20)]
        assert nothing.recv(timeout=0.5) is None
    finally:
        for b in (tx, rssi_only, nothing, everything):
            b.shutdown()


def test_static_server_rss_settles_within_2_db_of_r_t(swarmlink_processes, bus_spec: str) -> None:
    watch = open_bus(bus_spec)  # before the radios start, so it sees their first exchanges
    _table_5_3(swarmlink_processes, bus_spec, duration_s=40.0)
    acks: dict[int, list[float]] = {k: [] for k in table53.CLIENT_IDS}
    try:
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and min(len(v) for v in acks.values()) < 120:
            m = watch.recv(timeout=1.0)
            if m is None:
                continue
            f = decode(m)
            if f.name == "RADIO_ACK" and f.node_id == table53.SERVER_ID:
                acks[int(f["dest"])].append(float(f["rssi_dbm"]))
    finally:
        watch.shutdown()
    for client, rssi in acks.items():
        assert len(rssi) >= 120, f"client {client}: only {len(rssi)} ACKs"
        # steady state = the last 60 exchanges (3 s at 20 Hz); ±2 dB = the PA_LEVEL table's
        # half-step (≤ 1.25 dB between levels 3 and 7) plus the RSSI register's 1 dB step
        err = float(np.mean(rssi[-60:])) - table53.R_T_DBM
        law = table53.LAWS_TABLE_5_3[client - 1]
        assert abs(err) <= 2.0, f"client {client} ({law}): {err:+.2f} dB"
        assert rssi[0] >= table53.R_T_DBM + 3  # it started high, at P_max, and came down


def test_ten_thousand_bad_frames_are_counted_and_nodes_keep_running(
    swarmlink_processes, bus_spec: str
) -> None:
    n_bad = 10_000
    procs = _table_5_3(swarmlink_processes, bus_spec, duration_s=90.0)
    flood = list(bad_frames(n_bad, seed=7))  # every kind: unknown, 11-bit, DLC, remote, FD...
    watch = open_bus(bus_spec)
    try:
        for m in flood:
            watch.send(m)
        counts: dict[int, int] = {}
        tx_after: set[int] = set()
        deadline = time.monotonic() + 60.0
        nodes = {*table53.CLIENT_IDS, table53.SERVER_ID}
        while time.monotonic() < deadline and (
            any(counts.get(k) != n_bad for k in nodes) or tx_after != set(table53.CLIENT_IDS)
        ):
            m = watch.recv(timeout=1.0)
            if m is None:
                continue
            f = decode(m)  # everything the nodes send must still decode
            if f.name == "RADIO_ERRORS":
                counts[f.node_id] = int(f["bad_frame_count"])
            elif f.name == "RADIO_TX" and counts.get(f.node_id) == n_bad:
                tx_after.add(f.node_id)  # still transmitting after counting the whole flood
    finally:
        watch.shutdown()
    assert counts == {k: n_bad for k in nodes}
    assert tx_after == set(table53.CLIENT_IDS)
    assert all(p.alive for p in procs)  # nobody died


def test_mesh_of_five_peers_closes_the_all_to_all_loop_over_can(
    swarmlink_processes, bus_spec: str
) -> None:
    # N = 5 is inside the limited capacity (N ≤ 6.47 at γ_t = 0.1, §5.1.2); more would not be
    n, r_t_dbm, rounds = 5, -65.0, 30
    watch = open_bus(bus_spec)
    for args in (
        ("medium", "--bus", bus_spec, "--layout", "grid", "--nodes", f"1-{n}", "--spacing-m",
         "1.5", "--duration-s", "40"),
        ("--bus", bus_spec, "--nodes", f"1-{n}", "--role", "peer", "--r-t-dbm", str(r_t_dbm),
         "--period-s", "0.1", "--duration-s", "40"),
    ):
        _radio(swarmlink_processes, *args)
    heard: dict[int, dict[int, list[float]]] = {k: {} for k in range(1, n + 1)}
    tx: dict[int, float] = {}
    try:
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and min(len(v) for v in heard.values()) < rounds:
            m = watch.recv(timeout=1.0)
            if m is None:
                continue
            f = decode(m)
            if f.name == "RADIO_LINK":  # peer f.node_id heard peer's beacon peer_seq at rssi_dbm
                heard[int(f["peer"])].setdefault(int(f["peer_seq"]), []).append(float(f["rssi_dbm"]))
            elif f.name == "RADIO_TX":
                tx[f.node_id] = float(f["tx_dbm"])
    finally:
        watch.shutdown()
    for node, by_seq in heard.items():
        assert len(by_seq) >= rounds, f"node {node}: {len(by_seq)} rounds"
        # the last five complete rounds. On this grid the far links fall below γ_t = 0.1 (their
        # gains span ~10 dB, outside what Prop. 5.1.1 allows for R_t), so a far peer may not
        # hear; e_i is what the node itself averages: the peers' table entries about it
        seqs = sorted(by_seq)[-6:-1]
        assert all(len(by_seq[q]) >= 2 for q in seqs), {q: by_seq[q] for q in seqs}
        last = [r for q in seqs for r in by_seq[q]]
        e_dbm = 10 * np.log10(np.mean(10 ** (np.array(last) / 10)))
        # e_i → R_t (5.1.9), the mean in mW of what the peers heard; ±2 dB as in the client case,
        # unless the node is pinned at P_max = 0 dBm and still short of R_t
        assert abs(e_dbm - r_t_dbm) <= 2.0 or (tx[node] == 0.0 and e_dbm < r_t_dbm), (node, e_dbm)


def test_record_command_writes_a_blf_python_can_reads_back(
    swarmlink_processes, bus_spec: str, tmp_path
) -> None:
    out = tmp_path / "bus.blf"
    rec = _radio(swarmlink_processes, "record", "--bus", bus_spec, "--out", str(out), "--duration-s", "60",
                         "--max-frames", "50")
    assert rec.ready["record"] == str(out)
    tx = open_bus(bus_spec)
    try:
        for k in range(50):
            tx.send(encode("RADIO_POSITION", 7, x_m=k * 0.5, y_m=-k * 0.25, z_m=100.0))
        assert rec.proc.wait(30) == 0  # it stops by itself after 50 frames and closes the file
    finally:
        tx.shutdown()
    xs = [decode(m)["x_m"] for m in can.LogReader(out)]
    assert xs == [k * 0.5 for k in range(50)]


def test_a_dead_bus_server_ends_a_node_process_with_a_clear_error(
    swarmlink_processes, swarmlink_can_bus
) -> None:
    spec, bus_server = swarmlink_can_bus.spec, swarmlink_can_bus.server
    node = _radio(swarmlink_processes, "--bus", spec, "--nodes", "1-3", "--server-id", "9",
                  "--duration-s", "60")
    bus_server.proc.kill()
    bus_server.proc.wait(10)
    assert node.proc.wait(30) == 1
    err = _stderr(node)
    assert f"bus {spec} lost" in err and "Traceback" not in err


def _stderr(child: Child) -> str:
    assert child.log_path is not None
    return child.log_path.read_text()


def test_radio_host_and_hub_outlive_a_dead_bus_server_with_a_clear_error(
    swarmlink_processes, swarmlink_can_bus, tmp_path
) -> None:
    """The radio host has nothing left to do and exits 1; the hub keeps relaying (its links age
    out) and still writes its counters; neither prints a traceback."""
    spec, bus_server = swarmlink_can_bus.spec, swarmlink_can_bus.server
    common = ("--scenario", "default", "--units", "3", "--bus", spec)
    counters = tmp_path / "hub.json"
    radiohost = swarmlink_processes.module("radiohost", "swarmlink.parts.radio.host", *common)
    hub = swarmlink_processes.module("hub", "swarmlink.parts.hub", *common, "--counters", counters)
    assert radiohost.ready.program == "swarmlink-radiohost" and radiohost.ready["units"] == "3"
    assert hub.ready.address("udp")[0] == "127.0.0.1"
    bus_server.proc.kill()
    bus_server.proc.wait(10)
    assert radiohost.proc.wait(30) == 1
    time.sleep(1.0)
    assert hub.alive  # still serving the agents
    hub.terminate()
    assert hub.proc.wait(30) == 0
    errs = [_stderr(radiohost), _stderr(hub)]
    assert f"bus {spec} lost" in errs[0] and f"bus {spec} lost" in errs[1]
    assert all("Traceback" not in e for e in errs)
    assert counters.exists()
