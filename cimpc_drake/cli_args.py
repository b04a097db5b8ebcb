"""Argument plumbing of the ``cimpc`` command line: one-line usage errors and checked argument types.

Exit codes of every ``cimpc`` command (:data:`EXIT_OK` ...): 0 success, 1 ran but failed its
success criterion, 2 usage error (a bad argument; one line on stderr naming it), 3 internal
error (or an output that could not be written), 130 interrupted (Ctrl-C).
A command raises :class:`UsageError` for a bad argument found after parsing (an unknown
name, an unreadable config) and ``cimpc``'s ``main`` turns it into exit code 2.
"""

from __future__ import annotations

import argparse
import math
import sys

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "UsageError",
           "CliParser", "positive_float", "positive_int", "seed_int", "choice_of"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class UsageError(Exception):
    """A bad command-line argument: ``argument`` names it (e.g. ``"--duration"``), ``message`` says why."""

    def __init__(self, argument: str | None, message: str):
        self.argument, self.message = argument, message
        super().__init__(f"argument {argument}: {message}" if argument else message)


class CliParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are a single stderr line (``prog: error: ...``), exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        """Exit with EXIT_USAGE and a one-line message pointing to ``--help``."""
        first = " ".join(str(message).split())
        self.exit(EXIT_USAGE, f"{self.prog}: error: {first} (see {self.prog} --help)\n")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def seed_int(text: str) -> int:
    """argparse type: a random seed, an integer in [0, 2**32)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"expected a seed in [0, 2**32), got {text!r}")
    return value


def choice_of(argument: str, value: str, known, what: str = "name") -> str:
    """``value`` if it is in ``known``, else a :class:`UsageError` on ``argument`` listing the known ones."""
    known = list(known)
    if value not in known:
        raise UsageError(argument, f"unknown {what} {value!r}; known: {', '.join(known)}")
    return value


def print_error(prog: str, message: str) -> None:
    """One line on stderr: ``prog: error: message``."""
    print(f"{prog}: error: {' '.join(str(message).split())}", file=sys.stderr, flush=True)
