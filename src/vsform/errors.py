"""Exceptions raised by vsform.

Every user-facing error derives from :class:`VsformError`, so the command line can turn it into a
one-line message and an exit code instead of a traceback.
"""

from __future__ import annotations

import reprlib
from typing import Any

_REPR = reprlib.Repr()
_REPR.maxstring = 60
_REPR.maxother = 60
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = 6
_REPR.maxlevel = 3


def short_repr(value: Any) -> str:
    """A bounded repr of user input for messages (never the whole of a huge value)."""
    text = _REPR.repr(value)
    return text if len(text) <= 100 else text[:97] + "..."


class VsformError(Exception):
    """Base class of every error vsform raises on purpose."""


class ScenarioError(VsformError, ValueError):
    """Invalid input: a scenario file, a field of it, or an argument of a public function.

    The message names the file (when there is one), the field path, the rule and what was received.
    """


class ExpressionError(ScenarioError):
    """A mathematical expression given as text was rejected by the safe parser."""


class SimulationError(VsformError, RuntimeError):
    """The simulation failed: solver failure, a non-finite state, or a singular desired motion.

    Attributes
    ----------
    time : float or None
        Simulation time [s] at which the failure was detected.
    robot : int or None
        1-based number of the robot concerned, when one is.
    """

    def __init__(self, message: str, time: float | None = None, robot: int | None = None) -> None:
        super().__init__(message)
        self.time = time
        self.robot = robot


class CommunicationError(VsformError):
    """A message could not be sent, received or decoded."""


class DamagedFileError(ScenarioError):
    """A file vsform wrote (``result.nc``, ``summary.json``...) cannot be read as written: truncated,
    overwritten, bit-flipped, or failing its checksum. Exit status 2, like any bad input.

    The message is one line: the file, then what is wrong with it (never a parser's traceback).

    Attributes
    ----------
    path : str
        The file, as the user named it.
    reason : str
        What is wrong, in words.
    """

    def __init__(self, path: Any, reason: str) -> None:
        self.path = str(path)
        self.reason = " ".join(str(reason).split())  # one line: a parser's multi-line text folded
        super().__init__(f"{self.path}: damaged file: {self.reason}")


class OutputBusyError(ScenarioError):
    """Another vsform process is writing the same output directory (its lock is held). Exit status 2."""


class ExtensionNotice(UserWarning):
    """A user's law or plant runs on a slower path than the paper's (the compiled closed loop runs only the
    laws it compiled): said once, in one line, so a result never silently mixes two laws."""
