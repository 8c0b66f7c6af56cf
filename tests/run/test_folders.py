"""Run folders: a run never mixes its files with an earlier run's, and one cut short keeps what it
wrote; SIGTERM and SIGHUP stop a run as Ctrl-C does."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from swarmlink import run as run_package
from swarmlink import scenario
from swarmlink.cli import main
from swarmlink.errors import LinkLostError
from swarmlink.run import run
from swarmlink.run.fast import FastSwarm
from swarmlink.run.interrupts import Interrupted, raise_pending, signal_name, stop_signals
from swarmlink.run.recording import Recorder

DEFAULT = (Path(scenario.__file__).parent.parent / "data" / "default_scenario.toml").read_text()
#: released at 0.5 m, all at one height: every unit lands within 3 s of sim time, so a whole
#: run takes a second (with the default's 15 m altitude layers the top unit flew 200 s)
QUICK = (DEFAULT.replace("alt_m = 260.0", "alt_m = 0.5").replace("freeze_alt_m = 15.0",
                                                                "freeze_alt_m = 0.2")
         .replace("layer_m = 15.0", "layer_m = 0.0"))


@pytest.fixture
def quick(tmp_path: Path) -> Path:
    file = tmp_path / "quick.toml"
    file.write_text(QUICK)
    return file


def test_a_folder_holding_an_earlier_run_is_refused_unless_forced(quick, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "hub.json").write_text("{}")  # an earlier sitl run's, which fast mode never writes
    (out / "plot.png").write_text("old")
    assert main(["run", str(quick), "--out", str(out), "--quiet"]) == 2
    assert "not empty (an earlier run?)" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["hub.json", "plot.png"]  # untouched
    assert main(["run", str(quick), "--out", str(out), "--quiet", "--force"]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert "hub.json" not in files and (out / "plot.png").read_bytes() != b"old"
    assert "hub.json" not in capsys.readouterr().out  # the summary lists this run's files only
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging left


def test_an_empty_folder_is_used(quick, tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert main(["run", str(quick), "--out", str(out), "--quiet"]) == 0
    assert (out / "outcome.json").exists()


@pytest.mark.parametrize("where, message", [
    ("a-file", "is a file, not a folder"),
    ("a-file/sub", "a-file is a file, not a folder"),
])
def test_an_out_that_is_or_lies_under_a_file_exits_2(quick, tmp_path, capsys, where, message):
    (tmp_path / "a-file").write_text("mine")
    assert main(["run", str(quick), "--out", str(tmp_path / where), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the scenario's warning
    assert err.startswith("swarmlink run: --out ") and message in err
    assert (tmp_path / "a-file").read_text() == "mine"


def test_an_unwritable_out_exits_2(quick, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root ignores the mode bits: use a path no one can make
            where = Path("/proc/swarmlink-run")
        else:
            where = locked / "run"
        assert main(["run", str(quick), "--out", str(where), "--quiet"]) == 2
        assert "cannot write there" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_a_run_that_fails_midway_keeps_what_it_wrote_marked_by_error_txt(tmp_path, monkeypatch):
    """The failure is injected after the run has written a file (the one stand-in in this file:
    a real mid-run failure of fast mode has no trigger from outside)."""

    def fails(scn, out_dir, progress, warnings, workers):
        (out_dir / "flight.tlog").write_bytes(b"recorded")
        raise LinkLostError("bus remote:127.0.0.1:1 lost")

    monkeypatch.setattr(run_package, "run_fast", fails)
    out = tmp_path / "run"
    with pytest.raises(LinkLostError):
        run(scenario.loads(QUICK, "q.toml"), out, progress=False)
    assert (out / "flight.tlog").read_bytes() == b"recorded"
    assert (out / "error.txt").read_text() == "LinkLostError: bus remote:127.0.0.1:1 lost\n"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_stop_signals_raise_a_keyboard_interrupt_that_names_them(sig):
    before = signal.getsignal(sig)
    with pytest.raises(KeyboardInterrupt) as info, stop_signals():
        os.kill(os.getpid(), sig)
        for _ in range(1000):  # the handler runs between bytecodes of the main thread
            pass
    assert isinstance(info.value, Interrupted) and signal_name(info.value) == signal.Signals(sig).name
    assert signal.getsignal(sig) is before  # restored after the block


def test_a_signal_ignored_before_the_run_stays_ignored():
    """``nohup`` ignores SIGHUP, a shell's background job SIGINT: a run keeps it so."""
    before = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with stop_signals():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)
            for _ in range(1000):
                pass
            raise_pending()  # nothing arrived
    finally:
        signal.signal(signal.SIGHUP, before)


class _SignalOnLookup(type):
    """Attribute lookups on the class run Python code, as on an ``IntEnum`` such as ``Stage``;
    here SIGTERM arrives during the one numpy makes for ``__array_ufunc__``."""

    def __getattr__(cls, name: str) -> object:
        if name == "__array_ufunc__":
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler raises in here
                pass
        raise AttributeError(name)


class _Operand(metaclass=_SignalOnLookup):
    pass


def test_a_stop_numpy_swallowed_is_raised_by_the_next_check():
    after_the_comparison = []
    with pytest.raises(Interrupted) as info, stop_signals():
        np.zeros(3) == _Operand()  # noqa: B015 - numpy clears what the lookup raised
        after_the_comparison.append(True)
        raise_pending()
    assert after_the_comparison and signal_name(info.value) == "SIGTERM"


def test_a_fast_run_stops_a_step_after_a_swallowed_signal(tmp_path: Path, small_scenario):
    """A fast run once finished as if never signalled: SIGTERM raised inside numpy's lookup of
    ``__array_ufunc__`` on ``Stage`` in the formation law, and numpy dropped it."""
    scn = small_scenario()
    rec = Recorder(tmp_path, scn)
    swarm = FastSwarm(scn, rec)

    def progress(t_s: float, landed: int) -> None:
        if abs(t_s - 5.0) < 1e-6:
            np.zeros(3) == _Operand()  # noqa: B015

    with pytest.raises(Interrupted), stop_signals():
        swarm.run(progress)
    swarm.close()
    rec.close()
    assert 5.0 < swarm.t_s < 5.5  # the next step's check, not the end of the flight


def test_outcome_json_is_written_whole(quick, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(quick), "--out", str(out), "--quiet"]) == 0
    json.loads((out / "outcome.json").read_text())
    assert not list(out.glob(".*.tmp"))
