"""Progress bars for the long commands: tqdm on a terminal, silent otherwise.

* :func:`progress_enabled` / :func:`progress_bar`: a tqdm bar on stderr when stderr is
  a terminal and ``quiet`` is False, else a disabled (silent) one — for any loop
  (benchmarks, ``cimpc experiment``, reference generation).
* :class:`SimulationProgress`: a Drake ``Simulator`` monitor drawing a bar of simulated
  time with the real-time factor, the solve-time p95 so far and the ETA; it also ends
  the run cleanly (``EventStatus.ReachedTermination``) once a stop is requested.
* :class:`StopOnSigint`: while active, Ctrl-C requests that stop instead of raising
  ``KeyboardInterrupt`` in the middle of a step (a second Ctrl-C still raises).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Sequence

import numpy as np

__all__ = ["progress_enabled", "progress_bar", "SimulationProgress", "StopOnSigint"]


def progress_enabled(quiet: bool = False, stream=None) -> bool:
    """True when a bar should be drawn: not ``quiet`` and ``stream`` (default stderr) is a terminal."""
    if quiet:
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or replaced streams
        return False


def progress_bar(iterable=None, *, total=None, desc: str | None = None, unit: str = "it", quiet: bool = False,
                 **kwargs):
    """A ``tqdm`` bar on stderr, disabled unless :func:`progress_enabled` (``quiet``).

    Use it like tqdm: ``for job in progress_bar(jobs, desc="sweep", unit="run", quiet=args.quiet): ...``
    or as a context manager with ``bar.update(n)``.
    """
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                disable=not progress_enabled(quiet), **kwargs)


class SimulationProgress:
    """A ``Simulator`` monitor: progress of simulated time towards ``duration`` and stop requests.

    Args:
        duration: simulated seconds of the run (the bar's total).
        solve_times: a live sequence of controller solve times in seconds (e.g. the
            controller's ``solve_times`` list); its p95 so far is shown. None: not shown.
        desc: the bar's label.
        quiet: no bar (it is also off when stderr is not a terminal).
        interval: minimum wall-clock seconds between bar refreshes.
        leave: keep the finished bar on the terminal (False: erase it, e.g. inside a loop of runs).

    Pass it as ``Simulator.set_monitor(progress)`` (or ``run_scenario(..., monitor=progress)``);
    :meth:`request_stop` makes the next step end the run with ``ReachedTermination``.
    """

    def __init__(self, duration: float, *, solve_times: Sequence[float] | None = None, desc: str | None = None,
                 quiet: bool = False, interval: float = 0.25, leave: bool = True):
        duration = float(duration)
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be positive and finite, got {duration!r}")
        self.duration = duration
        self.solve_times = solve_times
        self.interval = float(interval)
        self.stop_reason: str | None = None
        self.last_time = 0.0
        self._t_wall0: float | None = None
        self._t_sim0 = 0.0
        self._last_refresh = -np.inf
        self._bar = progress_bar(total=duration, desc=desc, unit="s", quiet=quiet, leave=leave,
                                 bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s simulated "
                                            "[{elapsed}<{remaining}{postfix}]")
        self.enabled = not self._bar.disable

    def request_stop(self, reason: str) -> None:
        """End the run after the current step (the first reason given is kept)."""
        if self.stop_reason is None:
            self.stop_reason = str(reason)

    def postfix(self, t: float) -> str:
        """The bar's statistics at simulated time ``t``: real-time factor and solve p95 so far."""
        parts = []
        if self._t_wall0 is not None:
            wall = time.perf_counter() - self._t_wall0
            if wall > 0:
                parts.append(f"RTF {(t - self._t_sim0) / wall:.2f}x")
        if self.solve_times is not None and len(self.solve_times):
            parts.append(f"solve p95 {1e3 * np.percentile(np.asarray(self.solve_times, dtype=float), 95):.1f} ms")
        return ", ".join(parts)

    def __call__(self, context):
        from pydrake.systems.framework import EventStatus

        t = float(context.get_time())
        self.last_time = t
        now = time.perf_counter()
        if self._t_wall0 is None:
            self._t_wall0, self._t_sim0 = now, t
        if self.enabled and (now - self._last_refresh >= self.interval or t >= self.duration):
            self._last_refresh = now
            self._bar.set_postfix_str(self.postfix(t), refresh=False)
            self._bar.update(min(t, self.duration) - self._bar.n)
        if self.stop_reason is not None:
            return EventStatus.ReachedTermination(None, self.stop_reason)
        return EventStatus.DidNothing()

    def close(self) -> None:
        """Draw the final state of the bar and release the terminal line."""
        if self.enabled:
            self._bar.set_postfix_str(self.postfix(self.last_time), refresh=False)
            self._bar.update(min(self.last_time, self.duration) - self._bar.n)
        self._bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class StopOnSigint:
    """Context manager: the first SIGINT (Ctrl-C) calls ``target.request_stop(...)``; a second one
    restores the previous handler and raises ``KeyboardInterrupt``. Outside the main thread it
    does nothing (Python delivers signals to the main thread only)."""

    def __init__(self, target: SimulationProgress):
        self.target = target
        self.count = 0
        self._previous = None

    def _handle(self, signum, frame):
        self.count += 1
        if self.count > 1:
            signal.signal(signal.SIGINT, self._previous or signal.default_int_handler)
            raise KeyboardInterrupt
        self.target.request_stop("interrupted (SIGINT)")

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
        return False
