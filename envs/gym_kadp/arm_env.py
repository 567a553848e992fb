"""The base of every gym_kadp env, whoever builds its MuJoCo model.

Our own Panda tasks compile their scene (:class:`gym_kadp.base.PandaTaskEnv`); the kitchen
tasks wrap FrankaKitchen's model (:class:`gym_kadp.tasks.kitchen.KitchenTaskEnv`). Both
answer the same interface, so what follows from a built model lives here once: the mode
checks, observations, rendering, the robot-scene contact accounting and the end of a step.

A subclass's ``__init__`` sets ``model``, ``data``, ``obs_type``, ``render_mode``,
``pointcloud_sensor``, ``pixel_cameras``, ``contacts`` (a
:class:`~gym_kadp.interface.ContactMonitor`), ``episode_log`` and ``_renderer``, and it
implements ``reset``, ``step`` (ending with :meth:`_end_step`), :attr:`joint_positions`,
:attr:`gripper_opening` and :meth:`_render_camera`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from gym_kadp.interface import OBS_TYPES, DescribedTask, assemble_observation, observes_pixels, observes_pointcloud

CONTROL_PERIOD = 0.1
"""Seconds between actions (10 Hz) on every task."""


class ArmTaskEnv(DescribedTask, gym.Env):
    """What every gym_kadp task env shares once its model is built (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / CONTROL_PERIOD))}
    manipulated_bodies: tuple[str, ...] = ()
    """Bodies the robot is meant to touch; contacts with them are not scene contacts."""
    max_episode_steps: int = 100

    @staticmethod
    def check_modes(obs_type: str, render_mode: str | None) -> None:
        """ValueError naming what is accepted, before anything is built."""
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")

    # ------------------------------------------------------------------ robot state
    @property
    def joint_positions(self) -> np.ndarray:
        raise NotImplementedError

    @property
    def gripper_opening(self) -> float:
        """Distance between the fingers (metres): 0 closed."""
        raise NotImplementedError

    # ------------------------------------------------------------------ observation and frames
    def _observation(self) -> dict[str, Any]:
        render = self._render_camera if observes_pixels(self.obs_type) else None
        cloud = self.pointcloud_sensor(self.data) if observes_pointcloud(self.obs_type) else None
        return assemble_observation(self.joint_positions, self.gripper_opening, cloud, render, self.pixel_cameras)

    def _render_camera(self, camera: str) -> np.ndarray:
        raise NotImplementedError

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self._render_camera(self.pixel_cameras[0])

    def close(self) -> None:
        """Writes the last episode's log line and frees the GL context; call it (LeRobot's CLIs
        do) or teardown prints EGL errors."""
        self.episode_log.flush()
        self._renderer.close()

    # ------------------------------------------------------------------ contacts and steps
    @property
    def robot_geom(self) -> np.ndarray:
        """Mask over geoms: True for the robot's."""
        return self.contacts.robot_geom

    @property
    def arm_geom(self) -> np.ndarray:
        """Mask over geoms: True for the robot's, except the hand's and fingers'."""
        return self.contacts.arm_geom

    def contact_counts(self) -> dict[str, int]:
        """Contacts now between the arm (no hand) / the whole robot and the scene."""
        return self.contacts.counts(self.data)

    def _task_info(self) -> dict[str, Any]:
        """Task-specific entries of ``info`` (none by default)."""
        return {}

    def _info(self, success: bool) -> dict[str, Any]:
        return {"is_success": bool(success), **self._task_info(), **self.contacts.info(self.data)}

    def _begin_episode(self, seed: int | None, start: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
        """The gym reset's answer once the scene is in its start state: the controller starts
        from the arm's ``start`` joints, step and contact counts restart, the log opens ``seed``."""
        self.controller.reset(start)
        self._steps = 0
        self.contacts.reset()
        self.episode_log.start(seed)
        return self._observation(), self._info(success=False)

    def _end_step(self, success: bool) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """The gym step's answer once the physics has moved: success ends the episode."""
        info = self._info(success)
        self.episode_log.step(info)
        return self._observation(), float(success), bool(success), False, info
