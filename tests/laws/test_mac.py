"""IEEE 802.15.4 airtime and unslotted CSMA-CA (swarmlink.laws.mac), against the standard's numbers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarmlink.errors import ParameterError
from swarmlink.laws import cc2420, mac


def _busy_if_on_air(node: int, t_s: float, on_air: list) -> bool:
    """A channel where every transmission is heard by everyone (one collision domain)."""
    return bool(on_air)


def test_airtime_is_the_ppdu_at_250_kbit_s() -> None:
    # our 40-byte data packet (6 B PHY header + 34 B PSDU) is the 1.28 ms the energy model uses
    assert mac.airtime_s(34) == pytest.approx(cc2420.PACKET_AIRTIME_S)
    assert mac.airtime_s(127) == pytest.approx(133 * 8 / 250e3)  # aMaxPHYPacketSize: 4.256 ms
    for bad in (0, 128):
        with pytest.raises(ParameterError, match="psdu_bytes"):
            mac.airtime_s(bad)


def test_a_lone_radio_transmits_after_its_first_backoff_cca_and_turnaround() -> None:
    starts = []
    for seed in range(200):
        csma = mac.Csma(1, np.random.default_rng(seed))
        csma.offer(0, 1.0, 34, "p")
        started, failed = csma.run_until(2.0, _busy_if_on_air)
        assert not failed and len(started) == 1
        starts.append(started[0].start_s - 1.0)
        assert started[0].end_s - started[0].start_s == pytest.approx(mac.airtime_s(34))
    # 0..2^macMinBE − 1 = 0..7 unit backoff periods, then CCA (128 µs) and turnaround (192 µs)
    slots = (np.array(starts) - mac.CCA_S - mac.TURNAROUND_S) / mac.UNIT_BACKOFF_S
    assert np.allclose(slots, np.round(slots)) and set(np.round(slots).astype(int)) == set(range(8))


def test_a_radio_that_hears_the_channel_busy_waits_for_it() -> None:
    csma = mac.Csma(2, np.random.default_rng(0))
    csma.offer(0, 0.0, 127, "long")  # 4.3 ms on air
    first, _ = csma.run_until(0.0035, _busy_if_on_air)
    assert [t.key for t in first] == ["long"]
    csma.offer(1, first[0].start_s + 1e-4, 34, "short")  # queued while "long" is on air
    second, failed = csma.run_until(1.0, _busy_if_on_air)
    assert not failed and [t.key for t in second] == ["short"]
    assert second[0].start_s >= first[0].end_s and not second[0].overlaps(first[0])


def test_a_channel_that_stays_busy_is_a_channel_access_failure() -> None:
    csma = mac.Csma(2, np.random.default_rng(1))
    always_busy = lambda node, t, on_air: True  # noqa: E731 (e.g. a jammer the MAC cannot see)
    csma.offer(0, 0.0, 34, "p")
    started, failed = csma.run_until(1.0, always_busy)
    assert not started and failed == ["p"] and csma.access_failures == 1
    # it gave up after macMaxCSMABackoffs + 1 = 5 CCAs; the radio is free for its next packet
    csma.offer(0, 1.0, 34, "q")
    started, _ = csma.run_until(2.0, _busy_if_on_air)
    assert [t.key for t in started] == ["q"]


def test_two_radios_queued_at_one_instant_collide_when_they_draw_the_same_backoff() -> None:
    """Different slots: the later CCA hears the earlier one (its transmission begins exactly
    where the later CCA window does). The same slot: both find the channel clear and collide, so
    the collision rate is P(same of 8 slots) = 1/8."""
    trials, collided = 4000, 0
    rng = np.random.default_rng(7)
    for _ in range(trials):
        csma = mac.Csma(2, rng)
        csma.offer(0, 0.0, 34, "a")
        csma.offer(1, 0.0, 34, "b")
        started, failed = csma.run_until(1.0, _busy_if_on_air)
        assert not failed and len(started) == 2
        collided += started[0].overlaps(started[1])
    # binomial σ = sqrt(p(1−p)/n) ≈ 0.0052 at n = 4000: ±4σ
    assert collided / trials == pytest.approx(1 / 8, abs=0.021)


def test_a_radio_holds_one_attempt_and_queues_the_rest() -> None:
    csma = mac.Csma(1, np.random.default_rng(3))
    for k in range(3):
        csma.offer(0, 0.0, 34, k)
    started, _ = csma.run_until(1.0, _busy_if_on_air)
    assert [t.key for t in started] == [0, 1, 2]
    assert all(b.start_s >= a.end_s for a, b in itertools.pairwise(started))
    assert csma.airtime_total_s == pytest.approx(3 * mac.airtime_s(34))


def test_nothing_offered_later_changes_what_run_until_returned() -> None:
    """The medium judges a packet once it has ended: every CCA before that time is final."""
    csma = mac.Csma(3, np.random.default_rng(5))
    csma.offer(0, 0.0, 34, "a")
    before, _ = csma.run_until(0.01, _busy_if_on_air)
    csma.offer(1, 0.0, 34, "late")  # offered "at 0" after the MAC ran to 0.01: it starts at 0.01
    after, _ = csma.run_until(1.0, _busy_if_on_air)
    assert [t.key for t in before] == ["a"] and after[0].start_s >= 0.01
    assert before[0].end_s < 0.01  # at most 7 backoffs + CCA + turnaround + 1.28 ms: 3.84 ms
    with pytest.raises(ParameterError, match="node"):
        csma.offer(3, 1.0, 34, "x")
