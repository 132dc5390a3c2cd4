"""The package's exception types: bad input (and its special case, a frame without the object) and Ctrl-C."""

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


class ObjectNotVisible(LiftDataError):
    """The frame shows no object to track: empty masks, a blank or textureless frame, nothing
    segmented. Fatal on the first frame; on a later one the tracker marks the frame lost."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) during a run, with where it stopped; the CLI prints it as one line."""
