"""The paper's per-chunk figures, gathered while a policy runs: IK error and inference time.

lerobot-eval aggregates only rewards and success, so the policy gathers these itself,
one record per predicted action chunk, and logs a summary when an evaluation ends.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

logger = logging.getLogger(__name__)


@dataclass
class ChunkMetrics:
    """Running record of predicted chunks.

    Two IK errors, one value each per generated chunk (per batch element), in mm; both
    empty for joint space, which needs no IK:

    Attributes:
        prediction_ik_error_mm: mean distance between the network's final predicted points
            and FK of the joints IK solved from them: the paper's IK error, how far the
            prediction is from anything the arm can do.
        command_ik_error_mm: the same between the points the chunk lands on and FK of the
            joints commanded. With kinematic constraints those points are FK of a
            configuration, so this is near 0 by construction; without, it equals the first.
        inference_s: seconds per ``predict_action_chunk`` call (a whole batch: with
            lerobot-eval's vectorised envs, one call serves every env).
    """

    prediction_ik_error_mm: list[float] = field(default_factory=list)
    command_ik_error_mm: list[float] = field(default_factory=list)
    inference_s: list[float] = field(default_factory=list)

    def record(
        self, seconds: float, prediction_ik_error_mm: ArrayLike | None = None, command_ik_error_mm: ArrayLike | None = None
    ) -> None:
        """One chunk: its time, and its IK errors (arrays or tensors, one value per batch element) if any."""
        self.inference_s.append(float(seconds))
        if prediction_ik_error_mm is not None:
            self.prediction_ik_error_mm.extend(float(x) for x in np.ravel(prediction_ik_error_mm))
        if command_ik_error_mm is not None:
            self.command_ik_error_mm.extend(float(x) for x in np.ravel(command_ik_error_mm))

    def __len__(self) -> int:
        return len(self.inference_s)

    def summary(self) -> dict[str, float | int | None]:
        """Medians for time (noisy machines), means and p95 for the IK errors (the paper's figure)."""
        times = np.asarray(self.inference_s, dtype=np.float64)
        figures: dict[str, float | int | None] = {"chunks": int(len(times))}
        for name in ("prediction_ik_error_mm", "command_ik_error_mm"):
            errors = np.asarray(getattr(self, name), dtype=np.float64)
            figures[f"{name}_mean"] = float(errors.mean()) if errors.size else None
            figures[f"{name}_p95"] = float(np.percentile(errors, 95)) if errors.size else None
        return {
            **figures,
            "inference_s_per_chunk_median": float(np.median(times)) if times.size else None,
            "inference_s_per_chunk_p95": float(np.percentile(times, 95)) if times.size else None,
        }

    def clear(self) -> None:
        self.prediction_ik_error_mm.clear()
        self.command_ik_error_mm.clear()
        self.inference_s.clear()

    def log_and_clear(self, policy_name: str) -> dict[str, float | int | None] | None:
        """Log the summary as one JSON line (easy to grep from lerobot-eval's output) and start over."""
        if not len(self):
            return None
        summary = self.summary()
        logger.info("%s chunk metrics: %s", policy_name, json.dumps(summary))
        self.clear()
        return summary
