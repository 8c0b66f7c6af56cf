"""Every chapter-5 row of `swarmlink reproduce` runs, holds, and leaves its pictures."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmlink.reproduce import REGISTRY, Result, ch5

CH5_ROWS = [name for name, r in REGISTRY.items() if r.func.__module__ == ch5.__name__]


def test_every_required_row_is_registered() -> None:
    assert set(CH5_ROWS) == {
        "sec5.1-rt", "sec5.1-capacity", "fig5.3", "fig5.4", "fig5.5", "fig5.8",
        "sec5.2-direct", "table5.3-static", "table5.3-moving",
    }


@pytest.mark.parametrize("name", CH5_ROWS)
def test_row_holds_and_draws(name: str, tmp_path: Path) -> None:
    res = REGISTRY[name].func(tmp_path)
    assert isinstance(res, Result)
    assert res.holds is True, f"{name}: {res.measured} ({res.tolerance})"
    assert res.figures, f"{name} draws no figure"
    for fig in res.figures:
        png = tmp_path / fig
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "because" in res.tolerance  # a tolerance always carries its reason
