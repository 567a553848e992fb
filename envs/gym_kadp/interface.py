"""What every gym_kadp environment shares, whatever simulator it wraps.

The observation and action spaces, and the accounting of contacts between the robot and
the scene, are one contract for our own Panda tasks and for the FrankaKitchen wrappers,
so they are built in one place.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

OBS_TYPES = ("pointcloud", "pointcloud_pixels", "pixels")
"""``pointcloud``: joints and the cloud; ``pointcloud_pixels``: and camera frames; ``pixels``:
joints and camera frames, no cloud (what an RGB-only robot setup observes)."""


def observes_pointcloud(obs_type: str) -> bool:
    return obs_type in ("pointcloud", "pointcloud_pixels")


def observes_pixels(obs_type: str) -> bool:
    return obs_type in ("pointcloud_pixels", "pixels")


class DescribedTask:
    """The task in words, under both names LeRobot's evaluation asks a sub-env for.

    ``rollout()`` reads ``task_description`` and, before that, checks that ``task`` exists
    too; in an async vector env a missing attribute is an error in the worker, which
    shuts it down, so both must be there.
    """

    task_description: str = ""

    @property
    def task(self) -> str:
        return self.task_description


def action_space(
    lower: np.ndarray, upper: np.ndarray, gripper_low: float = 0.0, gripper_high: float = 1.0
) -> spaces.Box:
    """Absolute joint targets inside the limits, then a gripper command in [gripper_low, gripper_high]."""
    return spaces.Box(
        low=np.append(lower, gripper_low).astype(np.float32),
        high=np.append(upper, gripper_high).astype(np.float32),
        dtype=np.float32,
    )


def observation_space(
    num_joints: int, num_points: int, obs_type: str, pixel_cameras: tuple[str, ...], image_size: tuple[int, int]
) -> spaces.Dict:
    """``agent_pos`` (joints + gripper opening), and ``pointcloud`` and / or ``pixels`` as ``obs_type`` says."""
    if obs_type not in OBS_TYPES:
        raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
    observation = {"agent_pos": spaces.Box(-np.inf, np.inf, shape=(num_joints + 1,), dtype=np.float32)}
    if observes_pointcloud(obs_type):
        observation["pointcloud"] = spaces.Box(-np.inf, np.inf, shape=(num_points, 3), dtype=np.float32)
    if observes_pixels(obs_type):
        width, height = image_size
        observation["pixels"] = spaces.Dict(
            {name: spaces.Box(0, 255, shape=(height, width, 3), dtype=np.uint8) for name in pixel_cameras}
        )
    return spaces.Dict(observation)


def assemble_observation(
    joints: np.ndarray,
    gripper_opening: float,
    pointcloud: np.ndarray | None,
    render: Callable[[str], np.ndarray] | None,
    pixel_cameras: tuple[str, ...],
) -> dict[str, Any]:
    """The observation dict of :func:`observation_space`; ``pointcloud`` / ``render`` None: none of it."""
    observation: dict[str, Any] = {"agent_pos": np.append(joints, gripper_opening).astype(np.float32)}
    if pointcloud is not None:
        observation["pointcloud"] = pointcloud
    if render is not None:
        observation["pixels"] = {name: render(name) for name in pixel_cameras}
    return observation


class LazyRenderer:
    """One ``mujoco.Renderer``, created on the first frame asked for and freed by ``close``.

    Most runs never render (point clouds need no GL), so the EGL context is only made
    when pixels or videos are requested; closing it explicitly avoids EGL errors at exit.
    """

    def __init__(self, model: mujoco.MjModel, image_size: tuple[int, int]) -> None:
        self._model = model
        self.image_size = image_size
        self._renderer: mujoco.Renderer | None = None

    def _ready(self) -> mujoco.Renderer:
        if self._renderer is None:
            width, height = self.image_size
            self._renderer = mujoco.Renderer(self._model, height=height, width=width)
        return self._renderer

    def frame(self, data: mujoco.MjData, camera: str | mujoco.MjvCamera) -> np.ndarray:
        renderer = self._ready()
        renderer.update_scene(data, camera=camera)
        return renderer.render().copy()

    def posed_frame(self, data: mujoco.MjData, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """A frame from a camera at a world pose, for models whose cameras cannot be edited.

        ``rotation``'s columns are the camera's axes in the world (MuJoCo's convention: it looks
        along -z, +y up), so the camera may roll, as a free camera cannot; the field of view is
        the model's free-camera ``vis.global_.fovy``.
        """
        renderer = self._ready()
        free = mujoco.MjvCamera()
        free.type = mujoco.mjtCamera.mjCAMERA_FREE
        renderer.update_scene(data, camera=free)
        for eye in renderer.scene.camera:  # both eyes: a mono frame averages them
            eye.pos[:] = position
            eye.forward[:] = -rotation[:, 2]
            eye.up[:] = rotation[:, 1]
        return renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def subtree_bodies(model: mujoco.MjModel, root: int) -> set[int]:
    """Ids of ``root`` and every body below it."""
    bodies = set()
    for body in range(model.nbody):
        walker = body
        while walker > 0 and walker != root:
            walker = int(model.body_parentid[walker])
        if walker == root:
            bodies.add(body)
    return bodies


class ContactMonitor:
    """Contacts between the robot and the scene, per step and summed over an episode.

    Two counts: the arm without the hand (the whole-arm failure mode: an elbow on a
    cabinet top), and the whole robot. Contacts with the bodies a task is meant to touch
    (``manipulated_bodies``) are not scene contacts.
    """

    def __init__(self, model: mujoco.MjModel, robot_base: str, hand_bodies: tuple[str, ...],
                 manipulated_bodies: tuple[str, ...]) -> None:
        robot = subtree_bodies(model, model.body(robot_base).id)
        hand = {model.body(name).id for name in hand_bodies}
        self.robot_geom = np.isin(model.geom_bodyid, list(robot))
        self.arm_geom = np.isin(model.geom_bodyid, list(robot - hand))
        manipulated = [model.body(name).id for name in manipulated_bodies]
        self.manipulated_geom = np.isin(model.geom_bodyid, manipulated)
        self._steps = {"arm": 0, "robot_scene": 0}

    def reset(self) -> None:
        self._steps = {"arm": 0, "robot_scene": 0}

    def counts(self, data: mujoco.MjData) -> dict[str, int]:
        arm = robot_scene = 0
        for contact in data.contact[: data.ncon]:
            g1, g2 = contact.geom1, contact.geom2
            if self.robot_geom[g1] == self.robot_geom[g2]:
                continue
            other, robot = (g2, g1) if self.robot_geom[g1] else (g1, g2)
            if self.manipulated_geom[other]:
                continue
            robot_scene += 1
            arm += int(self.arm_geom[robot])
        return {"arm": arm, "robot_scene": robot_scene}

    def info(self, data: mujoco.MjData) -> dict[str, int]:
        """This step's counts and the number of steps with contact so far (updates the sums)."""
        counts = self.counts(data)
        for key, value in counts.items():
            self._steps[key] += int(value > 0)
        return {
            "arm_scene_contacts": counts["arm"],
            "robot_scene_contacts": counts["robot_scene"],
            "arm_scene_contact_steps": self._steps["arm"],
            "robot_scene_contact_steps": self._steps["robot_scene"],
        }


class EpisodeLog:
    """One JSON line per finished episode (seed, steps, success, contact counts), appended to a file.

    LeRobot's evaluation keeps success and reward per episode but drops the rest of
    ``info``, and the contacts are the paper's failure mode for an end-effector policy
    (the arm's body hitting the cabinet). An episode's line is written when the next
    episode starts or the env closes, so vector-env autoresets and async workers need no
    help: each line is one short append. Episodes that never stepped are not written.
    """

    def __init__(self, path: str | None) -> None:
        self.path = path
        self._seed: int | None = None
        self._steps = 0
        self._success = False
        self._max_arm_contacts = 0
        self._last_info: dict[str, Any] = {}

    def start(self, seed: int | None) -> None:
        self.flush()
        self._seed, self._steps, self._success, self._max_arm_contacts, self._last_info = seed, 0, False, 0, {}

    def step(self, info: dict[str, Any]) -> None:
        self._steps += 1
        self._success = self._success or bool(info.get("is_success", False))
        self._max_arm_contacts = max(self._max_arm_contacts, int(info.get("arm_scene_contacts", 0)))
        self._last_info = info

    def flush(self) -> None:
        if self.path is None or self._steps == 0:
            return
        line = {
            "seed": self._seed,
            "steps": self._steps,
            "success": self._success,
            "arm_scene_contact_steps": int(self._last_info.get("arm_scene_contact_steps", 0)),
            "robot_scene_contact_steps": int(self._last_info.get("robot_scene_contact_steps", 0)),
            "max_arm_scene_contacts": self._max_arm_contacts,
        }
        with open(self.path, "a", encoding="utf-8") as stream:
            stream.write(json.dumps(line) + "\n")
        self._steps = 0
