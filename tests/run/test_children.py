"""Child processes as the orchestrator runs them: how much CPU each kind used, at what priority."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from swarmlink.run.children import Supervisor

# a child that announces itself, then burns CPU for 0.4 s and sleeps
BUSY = ("import os, time; print('busy nice=%d' % os.nice(0), flush=True); "
        "end = time.process_time() + 0.4\nwhile time.process_time() < end: pass\ntime.sleep(30)")


def test_cpu_by_kind_adds_up_each_kinds_children_and_nice_lowers_their_priority(tmp_path: Path):
    sup = Supervisor(tmp_path)
    try:
        a = sup.start("sitl-1", [sys.executable, "-c", BUSY], nice=5)
        sup.start("sitl-2", [sys.executable, "-c", BUSY], nice=5)
        hub = sup.start("hub", [sys.executable, "-c", BUSY])
        assert int(a.ready["nice"]) == os.nice(0) + 5 and int(hub.ready["nice"]) == os.nice(0)
        end = time.monotonic() + 10.0  # each burn done: in a slow hour the hub may still be busy
        while ((used := sup.cpu_by_kind()).get("sitl", 0.0) < 0.8 or used.get("hub", 0.0) < 0.4
               ) and time.monotonic() < end:
            time.sleep(0.1)
        assert set(used) == {"sitl", "hub"}
        assert 0.8 <= used["sitl"] < 2.0 and 0.4 <= used["hub"] < 1.0  # 2 × 0.4 s, 1 × 0.4 s
    finally:
        sup.stop_all()
    assert sup.cpu_by_kind() == {}  # gone: nothing to read
