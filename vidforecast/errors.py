"""One exception type for bad input: its message is one sentence naming the file and the problem."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input. ``str(err)`` is a complete sentence for the command line."""

    def __init__(self, path: str | Path | None, problem: str):
        self.path = None if path is None else str(path)
        self.problem = problem.rstrip(".")
        super().__init__(f"{self.path}: {self.problem}." if self.path else f"{self.problem}.")
