"""The kinds of failure quadcbf reports, and the exit code the command line gives each.

Every error a user can cause is one of three kinds, whatever module raises it:

- ``InputError`` (a ``ValueError``): input refused before anything runs: a scenario or spec file, a
  trajectory CSV, an option. Exit code 2. ``scenarios.validation.ScenarioError`` is one.
- ``RunError`` (a ``RuntimeError``): the work itself failed: a flight diverged, its numbers are not
  finite. Exit code 1. ``simulation.runner.FlightDivergedError`` is one.
- ``OutputError`` (an ``OSError``): a result could not be written (disk full, permission, path too
  long). Exit code 1, and the message names the file: ``path: reason``.

A command interrupted with Ctrl-C exits with 130 (128 + SIGINT, the shell's convention). The command
line maps exceptions to codes with :func:`exit_code`, so a new command or a new error class that
derives from one of these gets the right code without code of its own. Messages are printed on one
line: :func:`one_line` escapes newlines and other control characters a file name or a scenario
name may carry.
"""

from __future__ import annotations

import os

EXIT_OK = 0
EXIT_FAILURE = 1
"""A failure while flying or while writing results."""
EXIT_BAD_INPUT = 2
"""Bad input or options, refused before anything runs (click uses 2 for its usage errors too)."""
EXIT_INTERRUPTED = 130
"""Interrupted (Ctrl-C, SIGINT): 128 + 2."""


class InputError(ValueError):
    """Input refused before anything runs (exit code 2)."""


class RunError(RuntimeError):
    """The work failed while running: a diverged flight, non-finite results (exit code 1)."""


class OutputError(OSError):
    """Writing ``path`` failed for ``reason`` (exit code 1); ``str()`` is ``"path: reason"``.

    ``errno`` is the operating system's error number when there was one (ENOSPC for a full disk)."""

    def __init__(self, path: str | os.PathLike, reason: str, errno_: int | None = None) -> None:
        super().__init__(errno_, reason, str(path))
        self.path, self.reason = str(path), reason

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"

    def __reduce__(self) -> tuple:
        """Pickled as its own arguments (OSError's would be (errno, reason, path), in another order): a worker
        process's OutputError reaches the parent as it was raised."""
        return type(self), (self.path, self.reason, self.errno)


def os_reason(exc: OSError) -> str:
    """The operating system's words for an OSError ("No space left on device"), without the path."""
    if exc.strerror:
        return exc.strerror
    if exc.errno:
        return os.strerror(exc.errno)
    return str(exc) or type(exc).__name__


def one_line(text: str) -> str:
    """``text`` with every character that would break or hide a line escaped (``\\n``, ``\\x00``,
    ``\\u2028``, ...), so a message stays one line whatever names it quotes."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() or c == " " else c.encode("unicode_escape").decode("ascii") for c in text)


def exit_code(exc: BaseException) -> int | None:
    """The exit code for an exception the command line reports in one line, or None for a bug."""
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, InputError):
        return EXIT_BAD_INPUT
    if isinstance(exc, (RunError, OSError)):
        return EXIT_FAILURE
    return None
