"""The project's own promises: the README's commands are what CI runs, and the code is ruff-clean."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", quick)


def test_readme_has_exactly_two_quick_start_commands_and_ci_runs_the_test_one():
    cmds = readme_commands()
    assert len(cmds) == 2
    install_run, tests = cmds
    assert "swarmlink" in install_run and "pytest" in tests
    assert tests in (ROOT / ".ci" / "run").read_text()


def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(ruff).exists():
        pytest.fail("ruff is part of the test extra and must be installed")
    out = subprocess.run([ruff, "check", "--no-cache", str(ROOT)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-3000:]


def _console_scripts() -> dict[str, str]:
    text = (ROOT / "pyproject.toml").read_text()
    block = text.split("[project.scripts]", 1)[1].split("\n[", 1)[0]
    return dict(re.findall(r'^([\w-]+) = "([\w.:]+)"$', block, flags=re.M))


@pytest.mark.parametrize("script", sorted(_console_scripts()))
def test_every_console_script_starts(script: str):
    """Each entry point imports and answers --help (a moved module would break it silently)."""
    exe = Path(sys.executable).with_name(script)
    assert exe.exists(), f"{script} is not installed in this venv; pip install -e . again"
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "usage:" in out.stdout, out.stderr[-2000:]


@pytest.mark.parametrize("module", ["swarmlink", "swarmlink.parts.vehicle", "swarmlink.parts.radio",
                                    "swarmlink.parts.agent", "swarmlink.parts.hub",
                                    "swarmlink.parts.radio.host"])
def test_every_python_m_entry_starts(module: str):
    out = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and "usage:" in out.stdout, out.stderr[-2000:]
