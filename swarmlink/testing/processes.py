"""Child processes for a test: each up once its ready line is read, all stopped at close."""

from __future__ import annotations

from pathlib import Path

from swarmlink.run.children import STARTUP_S, Child, python_module


class Processes:
    """Real child processes whose stderr goes to ``log_dir``; :meth:`close` stops them all."""

    def __init__(self, log_dir: Path):
        self.log_dir = Path(log_dir)
        self.started: list[Child] = []

    def start(self, name: str, argv: list[str], startup_s: float = STARTUP_S,
              env: dict[str, str] | None = None) -> Child:
        """``argv`` as a child named ``name``, returned once it has announced itself; ``env``
        its environment (None: this process's)."""
        child = Child(name, argv, self.log_dir / f"{name}-{len(self.started)}.log", startup_s, env)
        self.started.append(child)
        return child

    def module(self, name: str, module: str, *args: object,
               env: dict[str, str] | None = None) -> Child:
        """``python -m module args...`` in this interpreter."""
        return self.start(name, python_module(module, *args), env=env)

    def close(self) -> None:
        """SIGTERM to every child still running (last started first), SIGKILL if it lingers."""
        for child in reversed(self.started):
            child.stop()
