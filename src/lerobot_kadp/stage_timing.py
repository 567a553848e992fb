"""Wall time per named stage of a computation, for latency budgets (``kadp-bench rollout``).

The policy marks its stages (``with stage("denoiser"): ...``); a caller that wants the
figures wraps the call in :func:`recording` and reads the seconds per stage it collected.
Outside a recording a mark costs one context-variable read, so the marks stay in the code
that deployments run. Stages do not nest: each mark's time is its own.

Imports nothing of the project, so every layer (kinematics included) can mark its stages.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

ENCODER = "observation_encoder"
"""The observation encoder's call (point cloud, cameras, state) once per chunk."""
DENOISER = "denoiser"
"""The network's calls inside the sampling loop (one per DDIM step)."""
IK = "ik"
"""The whole-body IK solves (every denoising step's under kinematic constraints, and the final one)."""

STAGES: tuple[str, ...] = (ENCODER, DENOISER, IK)
"""Every stage the policy marks, in the order a chunk runs them."""

_RECORD: ContextVar[dict[str, float] | None] = ContextVar("kadp_stage_record", default=None)


@contextmanager
def stage(name: str) -> Iterator[None]:
    """Add the block's wall time to ``name`` in the active :func:`recording`, if any."""
    record = _RECORD.get()
    if record is None:
        yield
        return
    start = time.perf_counter()
    try:
        yield
    finally:
        record[name] = record.get(name, 0.0) + time.perf_counter() - start


@contextmanager
def recording() -> Iterator[dict[str, float]]:
    """Collect stage times of the block: yields the dict {stage: seconds} it fills."""
    record: dict[str, float] = {}
    token = _RECORD.set(record)
    try:
        yield record
    finally:
        _RECORD.reset(token)
