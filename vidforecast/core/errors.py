"""One exception type for bad input: its message is one sentence naming the file and the problem."""

from __future__ import annotations

from pathlib import Path


def display_path(path: str | Path) -> str:
    """``path`` as printable text: a byte of its name that is not UTF-8 shows as ``\\xe9``, so the
    sentence prints on any terminal and in JSON (Python holds such a byte as a lone surrogate)."""
    text = str(path)
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a surrogate that is no escaped byte
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


class InputError(Exception):
    """Bad user input. ``str(err)`` is a complete sentence for the command line; ``path`` is the
    path as given (it opens the file), the sentence names it as :func:`display_path` prints it."""

    def __init__(self, path: str | Path | None, problem: str):
        self.path = None if path is None else str(path)
        self.problem = problem.rstrip(".")
        name = None if path is None else display_path(path)
        super().__init__(f"{name}: {self.problem}." if name else f"{self.problem}.")


def a_or_an(noun: str) -> str:
    """``noun`` after its indefinite article, chosen by its first letter: "an object", "a list"."""
    return f"{'an' if noun[:1].lower() in 'aeiou' else 'a'} {noun}"
