"""The package's one exception type for bad input."""

from __future__ import annotations

from pathlib import Path


class LiftDataError(ValueError):
    """Raised for input the package cannot use: missing or malformed files, wrong shapes or counts.

    The message always names the offending path (when there is one) and what is wrong with it.
    """

    def __init__(self, problem: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        self.problem = problem
        super().__init__(problem if path is None else f"{path}: {problem}")


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) during a run, with where it stopped; the CLI prints it as one line."""
