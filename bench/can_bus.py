"""Benchmark: CAN frames per second across processes through the bus server on 127.0.0.1.

Starts `swarmlink-radio bus` (OS-chosen port), a sender process that puts COUNT DBC frames
on the bus as fast as it can, and counts them arriving here. Baseline, measured in the same run:
python-can's virtual bus inside one process (no sockets), the ceiling of a python-can transport.
Target: ≥ 20 000 frames/s across processes. Also printed: what that rate would load a real
1 Mbit/s CAN bus with, and what the radio scenarios ask of it. Run:

    .venv/bin/python bench/can_bus.py [--count 50000]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time

import can

from swarmlink.adapters.can import encode
from swarmlink.adapters.can.bus import open_bus
from swarmlink.run.children import Child, python_module

TARGET_FPS = 20_000  # the target across processes (README, Benchmarks)
BITRATE_BPS = 1_000_000  # a classical CAN bus at 1 Mbit/s
# Extended data frame, 8 bytes: SOF 1 + ID 11 + SRR 1 + IDE 1 + ID 18 + RTR 1 + r1 r0 2 + DLC 4
# + data 64 + CRC 15 + delimiters/ACK/EOF 10 + intermission 3 = 131 bits before bit stuffing;
# stuffing adds at most ⌊(1 + 38 + 64 + 15 − 1)/4⌋ = 29 bits (ISO 11898-1, worst case).
FRAME_BITS = 131
FRAME_BITS_STUFFED = 160


def frames(count: int) -> list[can.Message]:
    return [encode("RADIO_TX", 1 + k % 100, seq=k % 256, pa_level=31, law="fixed", dest=0,
                   tx_dbm=0.0, psdu_bytes=34) for k in range(count)]


def rate(tx: can.BusABC, rx: can.BusABC, msgs: list[can.Message], timeout_s: float) -> float:
    got = [0]
    t_last = [0.0]

    def receive() -> None:
        while got[0] < len(msgs):
            if rx.recv(timeout=timeout_s) is None:
                return
            got[0] += 1
            t_last[0] = time.perf_counter()

    th = threading.Thread(target=receive)
    th.start()
    t0 = time.perf_counter()
    for m in msgs:
        tx.send(m)
    th.join()
    if got[0] < len(msgs):
        raise RuntimeError(f"only {got[0]} of {len(msgs)} frames arrived")
    return len(msgs) / (t_last[0] - t0)


def sender(spec: str, count: int) -> None:
    bus = open_bus(spec)
    msgs = frames(count)
    sys.stdin.readline()  # go
    for m in msgs:
        bus.send(m)
    sys.stdin.readline()  # the receiver has them all
    bus.shutdown()


def cross_process(count: int) -> float:
    server = Child("bus", python_module("swarmlink.parts.radio", "bus"))
    child = None
    try:
        spec = server.ready["bus"]
        rx = open_bus(spec)
        child = subprocess.Popen([sys.executable, __file__, "--send", spec, "--count", str(count)],
                                 stdin=subprocess.PIPE, text=True)
        assert child.stdin is not None
        time.sleep(2.0)  # let the sender connect and pre-encode
        child.stdin.write("go\n")
        child.stdin.flush()
        t0 = time.perf_counter()
        n = 0
        t_last = t0
        while n < count:
            if rx.recv(timeout=10.0) is None:
                raise RuntimeError(f"only {n} of {count} frames arrived")
            n += 1
            t_last = time.perf_counter()
        child.stdin.write("done\n")
        child.stdin.flush()
        child.wait(30)
        rx.shutdown()
        return count / (t_last - t0)
    finally:
        if child is not None and child.poll() is None:
            child.terminate()
            child.wait(10)
        server.stop()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=50_000)
    ap.add_argument("--send", metavar="SPEC", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.send:
        sender(args.send, args.count)
        return
    a, b = open_bus("virtual:bench"), open_bus("virtual:bench")
    base = rate(a, b, frames(args.count), 5.0)
    a.shutdown()
    b.shutdown()
    fps = cross_process(args.count)
    wire_fps = BITRATE_BPS / FRAME_BITS
    print(f"baseline, python-can virtual bus in one process: {base:10.0f} frames/s")
    print(f"across processes via the bus server (127.0.0.1): {fps:10.0f} frames/s")
    print(f"ratio cross-process / in-process: {fps / base:.2f}")
    print(f"target ≥ {TARGET_FPS} frames/s: {'meets' if fps >= TARGET_FPS else 'MISSES'}")
    print(f"a 1 Mbit/s CAN bus carries at most {wire_fps:.0f} such frames/s "
          f"({BITRATE_BPS / FRAME_BITS_STUFFED:.0f} with worst-case stuffing): "
          f"{fps:.0f} frames/s would load it {fps * FRAME_BITS / BITRATE_BPS:.0%}")
    # Table 5.3 at 20 Hz: per packet RADIO_TX + RADIO_RSSI + RADIO_ACK + RADIO_RSSI, 5 clients,
    # plus 2 status frames per node per second
    t53 = 5 * 4 * 20 + 6 * 2
    print(f"Table 5.3 at 20 Hz: {t53} frames/s = {t53 * FRAME_BITS / BITRATE_BPS:.1%} of 1 Mbit/s")
    for n in (10, 50):  # mesh: TX, N−1 RSSI, N−1 ACKs, N−1 RSSI of ACKs per node per period
        mesh = n * (1 + 3 * (n - 1)) * 20
        print(f"all-to-all mesh N={n} at 20 Hz: {mesh} frames/s = "
              f"{mesh * FRAME_BITS / BITRATE_BPS:.0%} of 1 Mbit/s")


if __name__ == "__main__":
    main()
