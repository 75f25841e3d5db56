"""Per-component wall-clock timers for races, ``lmrace profile`` and ``timing.csv``.

One timing path for every caller::

    t0 = timers.start()
    ...                      # the work under measurement
    timers.stop("scan", t0)

or ``with timers.section("scan"): ...`` where a context manager reads better. When timing is
off the caller holds :data:`NULL_TIMERS`, whose ``start`` returns 0 and whose ``stop`` does
nothing: two cheap calls, no branches in the caller.

Samples are kept per name in nanoseconds. :meth:`Timers.mark` and :meth:`Timers.since` cut
the samples of one lap out of a run's timers.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict
from collections.abc import Iterator, Mapping

import numpy as np

TIMING_COLUMNS = ("component", "calls", "median_us", "p95_us", "p99_us", "mean_us")
"""Columns of every ``timing.csv``."""
NS_PER_US = 1e3
"""Nanoseconds per microsecond."""

PROFILE_WARMUP = 1
"""Untimed laps ``lmrace profile`` races before the timed one, so that it times the
planner in steady state (:func:`lmrace.core.experiment.profile_into`)."""


class Timers:
    """Collects wall-clock durations (``perf_counter_ns``) per named component."""

    enabled = True

    def __init__(self) -> None:
        self._samples: dict[str, list[int]] = defaultdict(list)

    def start(self) -> int:
        """The current ``perf_counter_ns`` (the argument of :meth:`stop`)."""
        return time.perf_counter_ns()

    def stop(self, name: str, start_ns: int) -> None:
        """Record the time since ``start_ns`` under ``name``."""
        self._samples[name].append(time.perf_counter_ns() - start_ns)

    @contextlib.contextmanager
    def section(self, name: str) -> Iterator[None]:
        """Time the body of the ``with`` block under ``name``."""
        start = time.perf_counter_ns()
        try:
            yield
        finally:
            self._samples[name].append(time.perf_counter_ns() - start)

    def add(self, name: str, ns: int) -> None:
        """Record one duration of ``ns`` nanoseconds under ``name``."""
        self._samples[name].append(int(ns))

    def samples_us(self, name: str) -> np.ndarray:
        """All durations of ``name`` in microseconds, shape (calls,)."""
        return np.asarray(self._samples.get(name, []), dtype=float) / NS_PER_US

    def names(self) -> list[str]:
        """Component names in first-recorded order."""
        return list(self._samples)

    def mark(self) -> dict[str, int]:
        """How many samples each component holds now (pass to :meth:`since`)."""
        return {name: len(values) for name, values in self._samples.items()}

    def since(self, mark: Mapping[str, int]) -> dict[str, np.ndarray]:
        """Durations (us) recorded after ``mark``, per component that has any."""
        out = {}
        for name, values in self._samples.items():
            new = values[mark.get(name, 0) :]
            if new:
                out[name] = np.asarray(new, dtype=float) / NS_PER_US
        return out

    def summary(self) -> list[dict[str, float | int | str]]:
        """One row per component with the :data:`TIMING_COLUMNS`."""
        return [summary_row(name, self.samples_us(name)) for name in self._samples]


def summary_row(name: str, us: np.ndarray) -> dict[str, float | int | str]:
    """The :data:`TIMING_COLUMNS` row of one component's samples (us)."""
    return {
        "component": name,
        "calls": int(us.size),
        "median_us": float(np.median(us)),
        "p95_us": float(np.percentile(us, 95)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(us.mean()),
    }


class NullTimers(Timers):
    """Timers that record nothing (timing switched off)."""

    enabled = False
    _NULL = contextlib.nullcontext()

    def start(self) -> int:
        return 0

    def stop(self, name: str, start_ns: int) -> None:
        return None

    def section(self, name: str) -> contextlib.AbstractContextManager[None]:  # type: ignore[override]
        return self._NULL

    def add(self, name: str, ns: int) -> None:
        return None


NULL_TIMERS = NullTimers()
"""The shared timers that record nothing."""
