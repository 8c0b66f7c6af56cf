"""Log lines that a flood cannot multiply: one per kind per period, with how many it stands for.

A process that rejects bad input says so (the reader must see it), but 10⁵ garbage datagrams
must not become 10⁵ log lines. Every part's endpoint keeps one :class:`RateLimitedLog` and reads
time off its own clock, so a lock-stepped process limits per simulated second.
"""

from __future__ import annotations

import logging
import math
import re

PERIOD_S = 1.0
_NUMBERS = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?|nan|inf", re.IGNORECASE)


def template(text: str) -> str:
    """``text`` with its numbers blanked: messages that differ only in values are one kind."""
    return _NUMBERS.sub("#", text)


class RateLimitedLog:
    """At most one warning per kind every ``period_s``; the next one says how many were held back."""

    def __init__(self, logger: logging.Logger, period_s: float = PERIOD_S):
        self.logger, self.period_s = logger, period_s
        self._next: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def warn(self, kind: str, now_s: float, text: str) -> None:
        if now_s < self._next.get(kind, -math.inf):
            self._held[kind] = self._held.get(kind, 0) + 1
            return
        held = self._held.pop(kind, 0)
        more = f" (and {held} more like it since the last report)" if held else ""
        self.logger.warning("%s%s", text, more)
        self._next[kind] = now_s + self.period_s
