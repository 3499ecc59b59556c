"""One exception tree for the whole package.

Every message names where the problem is (file, field, index) and the offending value, so the CLI
can print it as one line.
"""

from __future__ import annotations

from typing import Any


class VinesprayError(Exception):
    """Base class of every error vinespray raises on purpose."""


def squash(text: object) -> str:
    """``text`` on one line: runs of whitespace (newlines too) become one space."""
    return " ".join(str(text).split())


def one_line(exc: BaseException) -> str:
    """``Type: message`` of ``exc`` on one line (the message alone for a VinesprayError)."""
    text = squash(exc)
    return text if isinstance(exc, VinesprayError) else f"{type(exc).__name__}: {text}"


class RowError(VinesprayError):
    """A row description is malformed (file, segment, field, index and value are named)."""


class ConfigError(VinesprayError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


class FeasibilityError(VinesprayError):
    """The robot cannot do this row (foliage out of reach, ...), decided before the run."""


class SolverError(VinesprayError):
    """A QP solve failed. ``problem`` keeps the failing problem's data for inspection."""

    def __init__(self, message: str, *, problem: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.problem: dict[str, Any] = dict(problem or {})


class SafetyStop(VinesprayError):
    """Raised by code that must not continue once the controller has stopped safely."""


class MessageError(VinesprayError, ValueError):
    """A message from outside (a ROS topic, an HTTP request body) is malformed or out of range."""
