"""One way out of every command: vsform's errors as one-line messages and exit codes.

Exit codes (docs/outputs.md): 0 success; 1 a run that did not do what was asked (a failed simulation or
launch, a tuning without a feasible candidate, out of memory); 2 bad input (a scenario, an option, a path
that cannot be written); 130 interrupted. ``vsform --debug`` shows the traceback instead. Every command of
:mod:`vsform.cli` (and :mod:`vsform.cli.tune`) runs its body through :func:`guarded`.
"""

from __future__ import annotations

from collections.abc import Callable

import typer
from rich.console import Console
from rich.markup import escape

from vsform.cli.files import os_error_text
from vsform.errors import ScenarioError, SimulationError, VsformError
from vsform.runtime.launch import LaunchFailedError

console = Console(stderr=True)
out_console = Console(markup=False)  # it prints user text (names, paths, keys): no rich markup in it
STATE = {"debug": False}
"""``--debug`` of the root command (set by its callback)."""

INTERRUPTED = "interrupted; nothing half-written was left behind"
OUT_OF_MEMORY = ("out of memory: the run is too large for this machine (fewer output times -- a larger "
                 "output_step or a shorter duration -- or fewer robots)")


def say(text: str, style: str = "") -> None:
    """One message on stderr: ``STYLE: text`` (user text is escaped)."""
    head = {"warning": "[yellow]warning:[/yellow] ", "error": "[red]error:[/red] ", "note": "note: "}.get(style, "")
    console.print(head + escape(text), highlight=False, soft_wrap=True)


def _failure(exc: BaseException) -> tuple[str, str, int]:
    """(message head, text, exit code) of a failure a command body raised."""
    if isinstance(exc, LaunchFailedError):  # a deployment that did not complete as asked: kept in a *.failed folder
        return "launch failed:", str(exc), 1
    if isinstance(exc, ScenarioError):
        return "error:", str(exc), 2
    if isinstance(exc, SimulationError):
        return "simulation failed:", str(exc), 1
    if isinstance(exc, VsformError):
        return "error:", str(exc), 2
    if isinstance(exc, OSError):  # an output path that cannot be written (under a file, read-only, a directory...)
        return "error:", os_error_text(exc), 2
    return "error:", OUT_OF_MEMORY, 1  # MemoryError


def guarded(func: Callable[[], int], *, interrupted: str = INTERRUPTED) -> None:
    """Run a command body, mapping vsform errors to one-line messages and exit codes.

    ``interrupted``: what Ctrl-C (or SIGTERM, where the body turns it into an interrupt) prints.
    """
    try:
        code = func()
    except (VsformError, OSError, MemoryError) as exc:
        if STATE["debug"]:
            raise
        head, text, status = _failure(exc)
        console.print(f"[red]{head}[/red] {escape(text)}", highlight=False, soft_wrap=not isinstance(exc, MemoryError))
        raise typer.Exit(status) from None
    except KeyboardInterrupt as exc:
        # an interrupt that says what it kept (a sweep: its signal, the runs done, that it resumes) says it
        text = str(exc) if exc.args and str(exc).strip() else interrupted
        console.print(escape(text), highlight=False, soft_wrap=True)
        raise typer.Exit(130) from None
    raise typer.Exit(code)
