"""The clocks a part's loop is given (docs/architecture.md, "Time"): nothing below reads the wall.

One protocol, three clocks:

* :class:`WallClock` -- simulation time runs at wall clock × speedup (``sitl`` mode, HIL users).
* :class:`StepClock` -- simulation time moves only when someone calls :meth:`StepClock.advance` or
  :meth:`StepClock.advance_to`. Fast mode advances one for every loop; across processes a SITL
  started ``--lockstep`` advances its own on each lock-step command
  (:data:`swarmlink.adapters.mavlink.messages.MAV_CMD_SIM_STEP`: "run until t"), and ACKs once its
  simulation has reached t, which makes the ACKs a barrier.
* :class:`FollowClock` -- another process's time, heard now and then (an agent follows its
  vehicle's ``time_boot_ms``), run on by a base clock between reports.

A process loop asks ``now_s()`` how far it may run and ``real_s_until(t)`` how long (in real
seconds) it may sleep before simulation time ``t`` arrives; ``math.inf`` means "only an external
advance can get there", so the loop sleeps on its socket instead.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from swarmlink.errors import ParameterError


@runtime_checkable
class Clock(Protocol):
    """Where simulation time is allowed to be, and how long to wait for it."""

    def now_s(self) -> float:
        """Simulation time (s) the process may run up to now."""
        ...

    def real_s_until(self, t_s: float) -> float:
        """Real seconds until ``now_s()`` reaches ``t_s``: 0 if it has, ``inf`` if only an
        external advance can get there."""
        ...


class WallClock:
    """Simulation time = (monotonic wall time since start) × speedup.

    ``monotonic`` is injectable so tests drive it without sleeping.
    """

    def __init__(self, speedup: float = 1.0, monotonic: Callable[[], float] = time.monotonic):
        if not (math.isfinite(speedup) and speedup > 0.0):
            raise ParameterError(f"speedup must be a finite number > 0, got {speedup!r}")
        self.speedup = float(speedup)
        self._monotonic = monotonic
        self._t0 = monotonic()

    def now_s(self) -> float:
        return (self._monotonic() - self._t0) * self.speedup

    def real_s_until(self, t_s: float) -> float:
        return max(0.0, (t_s - self.now_s()) / self.speedup)


class StepClock:
    """Externally advanced simulation time (lock-step). Thread-safe: another thread may advance it.

    Time never goes back: ``advance_to`` an earlier time is a no-op, so a repeated (retransmitted)
    step command is harmless.
    """

    def __init__(self, start_s: float = 0.0):
        if not math.isfinite(start_s) or start_s < 0.0:
            raise ParameterError(f"start_s must be finite and >= 0, got {start_s!r}")
        self._now_s = float(start_s)
        self._cond = threading.Condition()

    def now_s(self) -> float:
        return self._now_s

    def real_s_until(self, t_s: float) -> float:
        return 0.0 if t_s <= self._now_s else math.inf

    def advance(self, dt_s: float) -> float:
        """Move time forward by ``dt_s`` >= 0 seconds; returns the new time."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ParameterError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        with self._cond:  # read and move under one lock: two advancing threads lose no step
            return self.advance_to(self._now_s + dt_s)

    def advance_to(self, t_s: float) -> float:
        """Move time forward to ``t_s`` (ignored if ``t_s`` is not later); returns the new time."""
        if not math.isfinite(t_s):
            raise ParameterError(f"t_s must be finite, got {t_s!r}")
        with self._cond:
            if t_s > self._now_s:
                self._now_s = float(t_s)
                self._cond.notify_all()
            return self._now_s

    def wait_until(self, t_s: float, timeout_s: float) -> bool:
        """Block (real time, at most ``timeout_s``) until time reaches ``t_s``; True if it did.

        For a process loop that has no socket to sleep on while another thread advances the clock.
        """
        with self._cond:
            return self._cond.wait_for(lambda: self._now_s >= t_s, timeout=timeout_s)


class FollowClock:
    """Another process's sim time, as last heard, run on by ``base`` between reports; never
    backwards, and 0 until the first report.

    An agent follows its vehicle's ``time_boot_ms`` on ``WallClock(speedup)`` in sitl mode (so a
    silent vehicle ages, and every agent of a run shares the sim time the vehicles are stepped
    on), and on fast mode's :class:`StepClock`.
    """

    def __init__(self, base: Clock):
        self.base = base
        self._heard: tuple[float, float] | None = None  # (their t, our base t) of the latest news
        self._last = 0.0

    def heard(self, t_s: float) -> None:
        """The other side says it is ``t_s`` now; a repeat of the last report changes nothing."""
        if self._heard is None or self._heard[0] != t_s:
            self._heard = (t_s, self.base.now_s())

    def now_s(self) -> float:
        if self._heard is None:
            return 0.0
        self._last = max(self._last, self._heard[0] + self.base.now_s() - self._heard[1])
        return self._last

    def real_s_until(self, t_s: float) -> float:
        if self._heard is None:
            return math.inf
        return self.base.real_s_until(self.base.now_s() + t_s - self.now_s())
