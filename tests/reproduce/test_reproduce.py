"""`swarmlink reproduce`: every thesis run of chapters 3–4 is registered, and a run writes its report
row and PNG."""

from pathlib import Path

import pytest

from swarmlink.cli import main
from swarmlink.reproduce import REGISTRY, Result, Run, load_runs
from swarmlink.reproduce.report import reproduce

THESIS_RUNS = [
    "fig3.3-3.5",
    "fig3.8-3.9",
    "fig3.10-3.12",
    "fig3.15",
    "fig3.17",
    "sec4.5.1",
    "sec4.5.2",
    "sec4.5.3",
    "sec4.5.4",
    "sec4.5.5",
    "sec4.4.3",
]


def test_every_spec_8_row_is_registered():
    runs = load_runs()
    missing = [r for r in THESIS_RUNS if r not in runs]
    assert not missing


def test_reproduce_writes_report_and_pictures(tmp_path: Path, capsys):
    assert (
        main(
            [
                "reproduce",
                "--out",
                str(tmp_path),
                "--only",
                "fig3.17",
                "--only",
                "fig3.3",
                "--workers",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    report = (tmp_path / "report.md").read_text()
    assert "| run | thesis says | measured | tolerance and why | verdict |" in report
    assert report.count("\n| Fig") == 2  # two table rows
    assert (tmp_path / "fig3_17.png").stat().st_size > 10_000
    assert (tmp_path / "fig3_3-3_5.png").stat().st_size > 10_000
    assert "2/2 hold" in capsys.readouterr().out
    # two processes: the rows stay in the order asked for, whichever ended first
    assert report.index("### fig3.17 ") < report.index("### fig3.3-3.5 ")


def test_a_row_its_worker_cannot_run_differs_and_the_others_still_hold(tmp_path: Path):
    """A run registered only in this process: the spawned worker's registry lacks it, so its
    worker fails outside the run itself, and the report still gets that row, differing."""
    REGISTRY["zz-here-only"] = Run("zz-here-only", "only here", lambda out: Result("", "", "", True))
    try:
        rows = reproduce(tmp_path, ["fig3.15", "zz-here-only"], progress=False, workers=2)
    finally:
        del REGISTRY["zz-here-only"]
    (_, held), (_, lost) = rows
    assert held.holds and not lost.holds and "KeyError" in lost.measured
    assert "| only here |" in (tmp_path / "report.md").read_text()


def test_unknown_run_is_a_clear_error(tmp_path: Path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "nope", "--quiet"]) == 2
    assert "--only 'nope': no such run" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path), "--workers", "0", "--quiet"]) == 2
    assert "--workers 0: give 1 or more" in capsys.readouterr().err


@pytest.mark.slow
def test_full_reproduce_lists_every_row(tmp_path: Path):
    assert main(["reproduce", "--out", str(tmp_path), "--workers", "2", "--quiet"]) == 0
    report = (tmp_path / "report.md").read_text()
    for name in THESIS_RUNS:
        assert f"### {name} " in report
