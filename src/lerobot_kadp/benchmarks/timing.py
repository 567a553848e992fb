"""Small helpers to time calls and summarise noisy timings by median and p95."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np


def time_each(function: Callable[..., Any], calls: Iterable[tuple]) -> np.ndarray:
    """Seconds taken by ``function(*args)`` for each ``args`` in ``calls``."""
    durations = []
    for args in calls:
        start = time.perf_counter()
        function(*args)
        durations.append(time.perf_counter() - start)
    return np.asarray(durations)


def summarize_ms(durations: np.ndarray) -> dict[str, float]:
    """Median and 95th percentile in milliseconds (machines here are noisy: no means)."""
    return {
        "median_ms": float(np.median(durations) * 1e3),
        "p95_ms": float(np.percentile(durations, 95) * 1e3),
    }


def time_interleaved(
    candidate: Callable[..., Any], reference: Callable[..., Any], calls: list[tuple]
) -> tuple[np.ndarray, np.ndarray]:
    """Seconds per call of both functions on the same inputs, alternating call by call.

    Alternating (and swapping which goes first) exposes both to the same machine noise,
    so that their ratio means something on a shared, noisy machine.
    """
    first, second = [], []
    for index, args in enumerate(calls):
        order = ((candidate, first), (reference, second))
        for function, sink in order if index % 2 == 0 else order[::-1]:
            start = time.perf_counter()
            function(*args)
            sink.append(time.perf_counter() - start)
    return np.asarray(first), np.asarray(second)
