"""Input swap: which of its inputs (the arm state, each camera, the cloud) drives a policy's actions.

A policy can read several inputs and still act on one of them only; a camera policy that leans on
the wrist camera, whose view changes with the arm's own motion, can recognise which demonstration
it is in and replay it instead of reading where the task's objects are. This probe asks the
policy directly. For a pair of demonstrations (A, B) of a recording and a step t of both, it takes
the policy's *intent* on each: the joint command it would send ``--ahead`` steps later (from the
chunk it predicts at t) minus the arm's joints at t. Then it predicts again from A's observation
with one input taken from B's at the same step (B's arm state; B's frames of one camera; B's
cloud; or B's frames and cloud together, A's state kept) and scores the mixed intent by its
projection on the line from A's intent to B's:

    score = (intent_mixed - intent_A) . (intent_B - intent_A) / |intent_B - intent_A|^2

0: the policy acts as on A, the input taken from B did not matter; 1: it acts as on B, the input
decided the action. Each prediction starts from the same sampling noise, so a score is the
input's effect alone. The per-input median over pairs and steps is the probe's answer; a pair
whose two intents nearly agree (``intent_gap``) divides by a small number, which the median
tolerates.

    kadp-diagnose input-swap DATA_ROOT CHECKPOINT [CHECKPOINT ...] --pairs 2-17,3-10 --steps 5,15,25

Reads KADP checkpoints (their observation history from the recording) and any LeRobot policy
that observes one step (ACT).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_kadp.diagnostics.checkpoint_loading import load_as_lerobot_eval
from lerobot_kadp.diagnostics.closed_loop import parse_seeds
from lerobot_kadp.diagnostics.open_loop import recording_env_config, recording_settings
from lerobot_kadp.diagnostics.probe_record import write_probe_record

STATE = "state"
"""The score's name for the arm state taken from B."""

OBSERVATIONS = "observations"
"""The score's name for every observed input but the state (frames and cloud) taken from B."""

DEFAULT_AHEAD = 4
"""Steps ahead of t whose joint command is the intent: KADP's executed chunk (``n_action_steps``)."""


def parse_pairs(text: str) -> list[tuple[int, int]]:
    """'2-17,3-10' -> [(2, 17), (3, 10)]: pairs of two different episode indices.

    Raises:
        ValueError: a pair that is not two different non-negative integers joined by '-'.
    """
    pairs = []
    for item in text.split(","):
        parts = item.strip().split("-")
        if len(parts) != 2 or not all(part.isdigit() for part in parts) or parts[0] == parts[1]:
            raise ValueError(f"--pairs are 'a-b' episode indices of two different episodes, comma-separated "
                             f"(e.g. 2-17,3-10), got {item!r}")
        pairs.append((int(parts[0]), int(parts[1])))
    return pairs


def read_inputs(policy: Any) -> tuple[str, ...]:
    """The observation inputs besides the state that ``policy`` acts on: for KADP the cameras and the
    cloud it reads (a camera policy trained on a recording that also holds a cloud lists the cloud
    among its features but ignores it), for another LeRobot policy its image features."""
    from lerobot_kadp.feature_keys import POINTCLOUD_KEY

    config = policy.config
    if config.type == "kadp":
        return (*config.camera_keys, *((POINTCLOUD_KEY,) if config.uses_pointcloud else ()))
    return tuple(sorted(config.image_features))


def swap_score(mixed: np.ndarray, intent_a: np.ndarray, intent_b: np.ndarray) -> float:
    """Projection of ``mixed`` on the line from ``intent_a`` (0) to ``intent_b`` (1); NaN when they coincide."""
    gap = intent_b - intent_a
    squared = float(gap @ gap)
    return float((mixed - intent_a) @ gap / squared) if squared > 0 else float("nan")


class IntentReader:
    """A loaded policy's intent at a step of a recording, from inputs taken from chosen episodes.

    Args:
        policy, pre, post, env_pre: as :func:`~lerobot_kadp.diagnostics.checkpoint_loading.load_as_lerobot_eval`.
        dataset: the recording (a ``LeRobotDataset``).
        ahead: the intent is the joint command this many steps after t (capped by the chunk).

    Raises:
        ValueError: a policy that observes several steps and is not KADP (its history is not
            built here), or one that reads an input the recording does not hold.
    """

    def __init__(self, policy: Any, pre: Any, post: Any, env_pre: Any, dataset: Any, ahead: int) -> None:
        from lerobot_kadp.policy.feature_conversion import ARM_FEATURES_KEY

        self.policy, self.pre, self.post, self.env_pre, self.dataset = policy, pre, post, env_pre, dataset
        self.ahead = ahead
        self.inputs = read_inputs(policy)
        missing = [key for key in self.inputs if key not in dataset.meta.features]
        if missing:
            raise ValueError(f"the policy reads {missing}, which the recording does not hold")
        steps = int(getattr(policy.config, "n_obs_steps", 1))
        if steps > 1 and policy.config.type != "kadp":
            raise ValueError(f"input-swap builds the observation history of KADP policies only; this "
                             f"{policy.config.type} policy observes {steps} steps (one-step policies, e.g. ACT, work)")
        self.history = steps
        self.stacked_keys = (ARM_FEATURES_KEY,) if policy.config.type == "kadp" else ()
        self.joints = int(dataset.meta.features["action"]["shape"][0]) - 1  # the last channel is the gripper
        self._frames: dict[int, dict[str, Any]] = {}  # each recorded frame decoded once

    def _frame(self, episode: int, step: int) -> dict[str, Any]:
        bounds = self.dataset.meta.episodes[episode]
        start, end = int(bounds["dataset_from_index"]), int(bounds["dataset_to_index"])
        index = min(start + max(step, 0), end - 1)
        if index not in self._frames:
            self._frames[index] = self.dataset[index]
        return self._frames[index]

    def episode_length(self, episode: int) -> int:
        bounds = self.dataset.meta.episodes[episode]
        return int(bounds["dataset_to_index"]) - int(bounds["dataset_from_index"])

    def intent(self, step: int, sources: dict[str, int]) -> np.ndarray:
        """Joint command ``ahead`` steps after ``step`` minus the joints at ``step``; ``sources`` maps
        ``state`` and each input key to the episode it is read from."""
        from lerobot.utils.constants import OBS_STATE

        processed = []
        for back in range(self.history - 1, -1, -1):
            state_frame = self._frame(sources[STATE], step - back)
            batch: dict[str, Any] = {OBS_STATE: state_frame[OBS_STATE][None].float()}
            for key in self.inputs:
                batch[key] = self._frame(sources[key], step - back)[key][None].float()
            batch["task"] = [str(state_frame.get("task", ""))]
            processed.append(self.pre(self.env_pre(batch)))
        keys = (OBS_STATE, *self.stacked_keys, *self.inputs)
        if self.history > 1:
            observation = {key: torch.stack([p[key] for p in processed], dim=1) for key in keys}
        else:
            observation = {key: processed[-1][key] for key in keys}
        self.policy.reset()
        torch.manual_seed(0)  # the same sampling noise for every mix
        with torch.no_grad():
            chunk = self.policy.predict_action_chunk(observation)
        command = self.post(chunk[:, min(self.ahead, chunk.shape[1]) - 1])[0, :self.joints]
        joints = self._frame(sources[STATE], step)[OBS_STATE][:self.joints]
        return (command.double() - joints.double()).numpy()


def pair_row(reader: IntentReader, a: int, b: int, step: int) -> dict[str, Any]:
    """The scores of every input of one pair at one step (see the module docstring)."""
    everything = (STATE, *reader.inputs)
    intent_a = reader.intent(step, dict.fromkeys(everything, a))
    intent_b = reader.intent(step, dict.fromkeys(everything, b))
    mixes = {STATE: {**dict.fromkeys(everything, a), STATE: b}}
    mixes.update({key: {**dict.fromkeys(everything, a), key: b} for key in reader.inputs})
    if len(reader.inputs) > 1:
        mixes[OBSERVATIONS] = {**dict.fromkeys(reader.inputs, b), STATE: a}
    scores = {name: round(swap_score(reader.intent(step, mix), intent_a, intent_b), 3) for name, mix in mixes.items()}
    return {"a": a, "b": b, "step": step, "intent_gap": round(float(np.linalg.norm(intent_b - intent_a)), 5),
            "scores": scores}


def median_scores(rows: list[dict[str, Any]]) -> dict[str, float | None]:
    """Per input, the median score over the rows (NaNs, from pairs whose intents coincide, left out)."""
    names = rows[0]["scores"] if rows else {}
    medians = {}
    for name in names:
        values = [r["scores"][name] for r in rows if not np.isnan(r["scores"][name])]
        medians[name] = round(float(np.median(values)), 3) if values else None
    return medians


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("data_root", type=Path, help="a kadp-collect recording (LeRobotDataset folder)")
    parser.add_argument("checkpoints", type=Path, nargs="+", help="pretrained_model folders (KADP, or ACT)")
    parser.add_argument("--pairs", default="0-1", help="pairs of episode indices, 'a-b,c-d'")
    parser.add_argument("--steps", default="5,15,25", help="steps of the episodes, 'first-last' or 'a,b,c'")
    parser.add_argument("--ahead", type=int, default=DEFAULT_AHEAD,
                        help=f"the intent is the command this many steps on (default {DEFAULT_AHEAD})")
    parser.add_argument("--output", type=Path, default=None, help="also write the record as JSON here")
    args = parser.parse_args(argv)
    try:
        progress = recording_settings(args.data_root)
        pairs = parse_pairs(args.pairs)
    except ValueError as error:
        parser.error(str(error))
    try:
        steps = parse_seeds(args.steps)
    except ValueError:
        parser.error(f"--steps are episode steps, 'first-last' (first <= last) or 'a,b,c', e.g. 5,15,25; "
                     f"got {args.steps!r}")
    if args.ahead < 1:
        parser.error(f"--ahead must be >= 1 step, got {args.ahead}")
    episodes = len(progress["kept_seeds"])
    outside = sorted({e for pair in pairs for e in pair if e >= episodes})
    if outside:
        parser.error(f"--pairs name episodes {outside}; the recording holds episodes 0-{episodes - 1}")
    settings = progress["settings"]

    import gym_kadp  # noqa: F401
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    env_config = recording_env_config(settings)
    dataset = LeRobotDataset("local/input_swap", root=args.data_root)
    try:
        readers = {str(path): IntentReader(*load_as_lerobot_eval(path, env_config), dataset, args.ahead)
                   for path in args.checkpoints}
    except ValueError as error:
        parser.error(str(error))
    started = time.perf_counter()
    record: dict[str, Any] = {}
    for path, reader in readers.items():
        rows = []
        for a, b in pairs:
            last = min(reader.episode_length(a), reader.episode_length(b)) - 1
            for step in (s for s in steps if s <= last):
                rows.append(pair_row(reader, a, b, step))
                print(json.dumps({"checkpoint": path, **rows[-1]}), flush=True)
        record[path] = {"median_scores": median_scores(rows), "rows": rows}
        print(json.dumps({"checkpoint": path, "median_scores": record[path]["median_scores"]}), flush=True)
    if args.output is not None:
        write_probe_record(args.output, "input-swap", argv, {
            "data_root": str(args.data_root), "task": settings["task"], "ahead": args.ahead, "checkpoints": record,
            "wall_s": round(time.perf_counter() - started, 1),
        })


if __name__ == "__main__":
    main()
