"""Timing laws of the scripted experts: how far along a path the arm is after each control step.

Every law gives the share of the path covered after each of ``steps`` steps, from 0
(exclusive) to 1 (inclusive), starting and ending at rest.
"""

from __future__ import annotations

import numpy as np

MINIMUM_JERK_PEAK_SPEED = 1.875
"""A minimum-jerk profile's peak speed, as a multiple of its average speed."""


def minimum_jerk_fractions(steps: int) -> np.ndarray:
    """Minimum-jerk progress from 0 (exclusive) to 1 (inclusive) in ``steps`` steps."""
    t = np.arange(1, steps + 1) / steps
    return 10 * t**3 - 15 * t**4 + 6 * t**5


def minimum_jerk(q_from: np.ndarray, q_to: np.ndarray, steps: int) -> np.ndarray:
    """``steps`` joint targets from q_from (exclusive) to q_to (inclusive), min-jerk timed."""
    return q_from + minimum_jerk_fractions(steps)[:, None] * (q_to - q_from)


def ramped_fractions(steps: int, ramp_steps: int) -> np.ndarray:
    """Progress from 0 (exclusive) to 1 (inclusive) in ``steps`` steps whose speed ramps up
    linearly over ``ramp_steps``, holds, and ramps down over the last ``ramp_steps``.

    A minimum-jerk profile covers under 1% of its distance in its first tenth: at the
    start of a pull the arm looks as still as while it waited, and a policy that sees it
    still cannot tell waiting from leaving; it can wait for good. Here the arm is visibly
    on its way after a few steps. Its peak speed, ``steps / (steps - ramp_steps)`` times
    the average, stays below a minimum-jerk profile's 1.875 times for ``ramp_steps`` up to
    nearly half the steps.
    """
    k = np.arange(1, steps + 1)
    speed = np.minimum(1.0, np.minimum(k / ramp_steps, (steps - k + 1) / ramp_steps))
    return np.cumsum(speed) / speed.sum()


def smooth_trapezoid(steps: int, ramp_steps: int) -> np.ndarray:
    """Share of a path covered after each of ``steps`` control steps, starting and ending at rest.

    The speed rises along a smoothstep (zero acceleration at both ends of the ramp) over
    ``ramp_steps`` steps, cruises, and falls the same way. Unlike one min-jerk law over a long
    path, whose first and last tenth barely move, the arm is under way within a few steps:
    a policy watching it can tell it is leaving.
    """
    ramp = min(ramp_steps, steps // 2)
    tau = np.arange(1, steps + 1, dtype=float)
    if ramp == 0:
        return tau / steps

    def rising(t: np.ndarray) -> np.ndarray:  # path covered (in cruise-speed steps) t steps into a ramp
        x = np.clip(t / ramp, 0.0, 1.0)
        return ramp * (x**3 - x**4 / 2) + np.maximum(t - ramp, 0.0)

    total = steps - ramp
    covered = np.where(tau <= steps / 2, rising(tau), total - rising(steps - tau))
    return covered / total
