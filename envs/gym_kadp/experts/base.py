"""The expert interface and the loop that runs an expert for one episode."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from gym_kadp.experts.planner import ArmPlanner

GRIPPER_OPEN_COMMAND = 0.0
GRIPPER_CLOSE_COMMAND = 1.0

ACTION_NOISE_CORRELATION = 0.8
"""Step-to-step correlation of the noise :func:`run_episode` injects into the executed
actions (an AR(1) process; 0.8 at 10 Hz decays over about half a second), so that the arm
wanders off the plan for several steps, as a policy's drift does, instead of jittering."""

_ACTION_NOISE_STREAM = 0x0A57
"""Mixed with the episode's seed into the noise generator's seed: the same episode seed
gives the same noise, independent of the scene's randomisation."""


class ScriptedExpert:
    """Plans a whole episode from the task's true initial state, then replays it.

    Subclasses implement :meth:`plan`, returning joint targets (T, 7) and gripper
    commands (T,); :meth:`act` then returns one action per step and holds the last one.
    """

    revision: ClassVar[int] = 1
    """Bumped whenever the plan changes what a demonstration shows, so that kadp-collect does
    not top up a recording of the old plan with episodes of the new one."""

    def __init__(self, planner: ArmPlanner | None = None) -> None:
        self.planner = planner or ArmPlanner()
        self._actions = np.zeros((0, 8), dtype=np.float32)
        self._step = 0

    def plan(self, env) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def reset(self, env) -> None:
        joints, gripper = self.plan(env.unwrapped)
        self._actions = np.column_stack([joints, gripper]).astype(np.float32)
        self._step = 0

    @property
    def remaining_steps(self) -> int:
        """Planned actions not yet returned."""
        return max(0, len(self._actions) - self._step)

    def act(self, observation: dict) -> np.ndarray:
        action = self._actions[min(self._step, len(self._actions) - 1)]
        self._step += 1
        return action.copy()


@dataclass
class Segment:
    """Helper to build plans: append joint paths with a constant gripper command."""

    joints: list[np.ndarray] = field(default_factory=list)
    gripper: list[float] = field(default_factory=list)

    def add(self, path: np.ndarray, gripper: float) -> np.ndarray:
        path = np.atleast_2d(path)
        self.joints.extend(path)
        self.gripper.extend([gripper] * len(path))
        return path[-1]

    def hold(self, q: np.ndarray, steps: int, gripper: float) -> np.ndarray:
        return self.add(np.repeat(q[None], steps, axis=0), gripper)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.joints), np.asarray(self.gripper)


@dataclass
class EpisodeRecord:
    observations: list[dict]
    actions: list[np.ndarray]
    success: bool
    infos: list[dict]


class ActionNoise:
    """Temporally correlated Gaussian noise on the arm joints of an action (gripper untouched).

    Each joint's noise is an AR(1) process with stationary standard deviation ``std`` (rad)
    and step correlation :data:`ACTION_NOISE_CORRELATION`; the noised targets are clipped to
    the joint limits ``lower`` / ``upper``. Seeded by the episode's seed (same seed, same noise).
    """

    def __init__(self, std: float, lower: np.ndarray, upper: np.ndarray, seed: int) -> None:
        if not (np.isfinite(std) and std >= 0.0):
            raise ValueError(f"action noise must be a finite standard deviation >= 0 (rad), got {std}")
        self.std = float(std)
        self.lower, self.upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
        self._rng = np.random.default_rng([_ACTION_NOISE_STREAM, int(seed)])
        self._state = self._rng.normal(0.0, self.std, len(self.lower))

    def __call__(self, action: np.ndarray) -> np.ndarray:
        """``action`` with the current noise added to its arm joints; advances the process."""
        joints = len(self.lower)
        noised = np.array(action, dtype=np.float64)
        noised[:joints] = np.clip(noised[:joints] + self._state, self.lower, self.upper)
        rho = ACTION_NOISE_CORRELATION
        self._state = rho * self._state + np.sqrt(1.0 - rho**2) * self._rng.normal(0.0, self.std, joints)
        return noised


def run_episode(
    env,
    expert: ScriptedExpert,
    seed: int,
    on_step: Callable[[dict, np.ndarray], None] | None = None,
    finish_plan: bool = False,
    action_noise: float = 0.0,
) -> EpisodeRecord:
    """Run one episode to success or the step limit; observations precede their actions.

    With ``finish_plan``, an episode that succeeds goes on until the expert's plan ends
    (or the step limit): recorded demonstrations then show what follows success (the
    cube lifted well clear of the threshold, the hand retracting), instead of teaching a
    policy to stop right at the edge of the success criterion.

    ``action_noise`` > 0 (rad) executes each action with :class:`ActionNoise` on its arm
    joints while the record keeps the expert's own action (noise injection in the manner
    of DART): the observations then show states off the plan, each labelled with the
    plan's next targets, which lead back to it. ``on_step`` sees the expert's action.
    """
    observation, info = env.reset(seed=seed)
    expert.reset(env)
    noise = None
    if action_noise > 0.0:
        controller = env.unwrapped.controller
        noise = ActionNoise(action_noise, controller.lower, controller.upper, seed)
    observations, actions, infos = [], [], []
    success = False
    while True:
        action = expert.act(observation)
        observations.append(observation)
        actions.append(action)
        if on_step is not None:
            on_step(observation, action)
        observation, _, terminated, truncated, info = env.step(action if noise is None else noise(action))
        infos.append(info)
        success = success or bool(info["is_success"])
        if truncated or (terminated and not finish_plan) or (success and expert.remaining_steps == 0):
            break
    return EpisodeRecord(observations, actions, success, infos)
