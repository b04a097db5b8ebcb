"""Output files of a command, checked before the work starts and written independently at the end.

:meth:`Outputs.add` checks a path when the command starts (its folder exists or is
created, the file can be created or overwritten, no two outputs share a path) and
raises :class:`~cimpc_drake.cli_args.UsageError` naming the option otherwise, so a bad
``--record``/``--plot``/``--json``/``--out`` costs nothing. :meth:`Outputs.write` writes one
output; a failure is remembered (and reported on stderr naming the option) and the
other outputs are still written.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path

from .cli_args import UsageError

__all__ = ["check_output_path", "Outputs"]


def check_output_path(option: str, path: str) -> Path:
    """Check that ``path`` can be written without writing it; create its parent folder if needed.

    Raises UsageError(option, ...) when it cannot be written. An existing file is left untouched.
    """
    if not str(path).strip():
        raise UsageError(option, "the path is empty")
    p = Path(path).expanduser()
    if p.is_dir():
        raise UsageError(option, f"{path} is a folder, expected a file path")
    parent = p.parent if str(p.parent) else Path(".")
    for folder in (parent, *parent.parents):  # the nearest existing ancestor must be a folder
        if folder.exists():
            if not folder.is_dir():
                raise UsageError(option, f"{folder} is a file, not a folder (in {path})")
            break
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(option, f"cannot create the folder {parent}: {exc.strerror or exc}") from None
    if not parent.is_dir():
        raise UsageError(option, f"{parent} is not a folder")
    if p.exists():
        if not os.access(p, os.W_OK):
            raise UsageError(option, f"{path} exists and is not writable")
        return p
    try:  # create and remove a probe at the path itself: the truth about permissions and read-only mounts
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except OSError as exc:
        raise UsageError(option, f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(p)
    return p


class Outputs:
    """The output files of one command, by option name (``"--json"`` -> path)."""

    def __init__(self, prog: str = "cimpc"):
        self.prog = prog
        self.paths: dict[str, Path] = {}
        self.failures: dict[str, str] = {}  # option -> reason
        self.written: dict[str, Path] = {}

    def add(self, option: str, path: str | None) -> Path | None:
        """Check and register ``path`` for ``option`` (None: the option is not used)."""
        if path is None:
            return None
        p = check_output_path(option, path)
        for other, q in self.paths.items():
            if os.path.abspath(q) == os.path.abspath(p):
                raise UsageError(option, f"{path} is also the path of {other}")
        self.paths[option] = p
        return p

    def __contains__(self, option: str) -> bool:
        return option in self.paths

    def write(self, option: str, writer: Callable[[Path], None]) -> bool:
        """Run ``writer(path)`` for ``option``; on failure report it on stderr, remember it and return False."""
        if option not in self.paths:
            return False
        path = self.paths[option]
        try:
            writer(path)
        except Exception as exc:  # noqa: BLE001 - any failure of one output must not lose the others
            reason = f"{type(exc).__name__}: {exc}"
            self.failures[option] = reason
            print(f"{self.prog}: error: could not write {option} {path}: {' '.join(reason.split())}",
                  file=sys.stderr, flush=True)
            return False
        self.written[option] = path
        return True

    def print_stdout(self, text: str) -> bool:
        """Print ``text`` on stdout; a closed pipe (``cimpc run ... | head``) is a failure of the
        output ``stdout`` (the files are still written) and stdout is then discarded."""
        try:
            print(text, flush=True)
        except OSError as exc:  # BrokenPipeError and friends
            self.failures["stdout"] = f"{type(exc).__name__}: {exc}"
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes at exit
                os.close(devnull)
            except (OSError, ValueError):
                pass
            print(f"{self.prog}: error: could not write the summary to stdout: {exc}", file=sys.stderr, flush=True)
            return False
        return True

    def write_text(self, option: str, text: str) -> bool:
        """Write ``text`` to the path of ``option`` (flushed and closed before returning)."""

        def writer(path: Path) -> None:
            with open(path, "w") as fh:
                fh.write(text)

        return self.write(option, writer)
