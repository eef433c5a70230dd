"""The exception hierarchy of bt_manip: one root, specific subclasses.

Configuration problems (robot files, scenes, trees, goals) are raised at load time with the
file, line, column and key of each problem. Planning and execution failures are *not*
exceptions: they are data (result codes) returned by services and behaviours.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from difflib import get_close_matches


class BtManipError(Exception):
    """Root of every error bt_manip raises on purpose."""


@dataclass(frozen=True)
class Problem:
    """One located problem in an input file.

    Attributes:
        file: The file's path as the user gave it.
        line: 1-based line, or 0 when unknown.
        column: 1-based column, or 0 when unknown.
        path: Where in the document, e.g. ``objects[2].size``; empty for the whole file.
        message: What is wrong and what was expected.
    """

    file: str
    line: int
    column: int
    path: str
    message: str

    def __str__(self) -> str:
        loc = self.file
        if self.line:
            loc += f":{self.line}"
            if self.column:
                loc += f":{self.column}"
        where = f" {self.path}:" if self.path else ""
        return f"{loc}:{where} {self.message}"


class InputError(BtManipError):
    """Bad input in a file: carries every problem found, each located."""

    def __init__(self, problems: Sequence[Problem]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


class ConfigError(InputError):
    """A robot configuration file is invalid."""


class SceneError(InputError):
    """A scene file is invalid."""


class GoalError(InputError):
    """A goal file is invalid."""


class TreeError(InputError):
    """A tree file is invalid."""


class ServiceError(BtManipError):
    """A backend service was misused or misconfigured (not a planning failure)."""


def suggest(name: str, choices: Iterable[str]) -> str:
    """A ``" (did you mean 'x'?)"`` suffix for the closest choice, or an empty string."""
    close = get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def choices_text(choices: Iterable[str]) -> str:
    """The valid choices, sorted and quoted, for an error message."""
    return ", ".join(f"'{c}'" for c in sorted(str(c) for c in choices))
