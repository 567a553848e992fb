"""Does the env or robot a checkpoint is deployed on give what it was trained on?

A KADP checkpoint knows what it was trained for: the point count of its clouds and its
cameras (``input_features`` in config.json), its arm (``robot`` and the state width) and, for
one trained by lerobot-train, the dataset's task descriptions and robot type
(``trained_tasks``, ``trained_robot_type``). ``lerobot-eval`` and ``lerobot-rollout`` hand the
policy whatever the env or robot gives; a 64-point checkpoint reads 128-point clouds, a
PickCube checkpoint runs on PushButtonElbow, without a word. :class:`DeploymentCheck` looks at
the observations the policy is asked to act on, before any action is produced, and

* refuses (:class:`DeploymentMismatchError`, a ``ValueError``) a point count that is not
  exactly the trained one, a missing or differently sized camera, a state of another width
  than the arm's, or a missing cloud; each message names the trained value, the given one
  and the flag that fixes it. Depth images without a cloud mean a robot (``kadp_sim`` or a
  real arm) and a checkpoint without the depth-to-cloud step: the message gives the
  ``kadp-add-depth-step`` command that writes a copy with it;
* warns, once per task, when the observation's task description is none of the trained
  ones, and goes on: a policy that reads no text runs its trained skill anyway, and the
  user may mean it.

The shapes are checked once per new set of observation shapes (a tuple of the keys and
shapes is built per call, nothing else); the task per call is a set lookup.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from torch import Tensor

from lerobot.utils.constants import OBS_IMAGES, OBS_STATE

from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.policy.feature_conversion import CLOUD_FEATURES_KEY

logger = logging.getLogger(__name__)

CAMERA_PREFIX = f"{OBS_IMAGES}."
TASK_KEY = "task"
"""The batch key of the task description(s): lerobot-eval writes the env's, lerobot-rollout ``--task``."""
DEPTH_STEP_COMMAND = "kadp-add-depth-step"
DEPTH_STEP_NAME = "kadp_depth_to_pointcloud"
_MAX_REMEMBERED_SHAPES = 64


class DeploymentMismatchError(ValueError):
    """The env or robot does not give what the checkpoint was trained on; the message names both values."""


def _shape(value: Any) -> tuple[int, ...] | None:
    shape = getattr(value, "shape", None)
    return None if shape is None else tuple(int(v) for v in shape)


def _is_depth_image(key: str, shape: tuple[int, ...] | None) -> bool:
    """A depth image or mask as robots give them: ``<camera>_depth`` / ``_mask``, or one channel."""
    if not key.startswith(CAMERA_PREFIX):
        return False
    name = key[len(CAMERA_PREFIX):]
    if "depth" in name:
        return True
    if shape is None or len(shape) < 3:
        return shape is not None and len(shape) == 2
    return 1 in (shape[-1], shape[-3])


SIMULATED_TASK_LOOKUPS: list[Callable[[Sequence[str]], list[str]]] = []
"""Functions from task descriptions to the simulated robot tasks that have them, registered by
the robot types that simulate tasks (``kadp_sim`` registers one when it is imported), so that a
missing-depth-step message can name ``--robot.task``; the policy itself imports no simulator."""


def _scene_tasks_for(descriptions: Sequence[str]) -> list[str]:
    """The simulated tasks whose description is one of ``descriptions``; [] if unknown."""
    found: list[str] = []
    for lookup in SIMULATED_TASK_LOOKUPS:
        try:
            found += [task for task in lookup(descriptions) if task not in found]
        except Exception:  # noqa: BLE001 - only a hint inside an error message
            continue
    return found


@dataclass
class DeploymentCheck:
    """What a checkpoint was trained on, checked against the observations it is asked to act on.

    Attributes:
        robot: the arm's name (``panda``, ``so101``, ...).
        num_joints: its joints; the state is these and the gripper opening.
        cloud_points: points of the trained clouds, or None for a policy that reads no cloud.
        cameras: {``observation.images.<name>``: trained (3, H, W)} of the cameras read.
        n_obs_steps: observation steps per prediction (named in the frame shape error).
        trained_tasks: the dataset's task descriptions, or None (unknown: not checked).
        trained_robot_type: the dataset's ``robot_type``, or None.
        checkpoint: where the checkpoint was loaded from, when known (for the commands in the messages).
    """

    robot: str
    num_joints: int
    cloud_points: int | None
    cameras: dict[str, tuple[int, ...]] = field(default_factory=dict)
    n_obs_steps: int = 2
    trained_tasks: tuple[str, ...] | None = None
    trained_robot_type: str | None = None
    checkpoint: str | None = None
    _accepted: set = field(default_factory=set, init=False, repr=False)
    _accepted_tasks: set = field(default_factory=set, init=False, repr=False)

    @classmethod
    def from_config(cls, config) -> DeploymentCheck:
        """The check of a :class:`~lerobot_kadp.policy.configuration_kadp.KADPConfig` (features already set)."""
        inputs = config.input_features or {}
        cloud = inputs.get(POINTCLOUD_KEY)
        return cls(
            robot=config.robot,
            num_joints=config.num_joints,
            cloud_points=int(cloud.shape[0]) if config.uses_pointcloud and cloud is not None else None,
            cameras={key: tuple(int(v) for v in inputs[key].shape) for key in config.camera_keys},
            n_obs_steps=config.n_obs_steps,
            trained_tasks=tuple(config.trained_tasks) if config.trained_tasks else None,
            trained_robot_type=config.trained_robot_type,
            checkpoint=str(config.pretrained_path) if config.pretrained_path else None,
        )

    def __call__(self, batch: Mapping[str, Any]) -> None:
        """Check ``batch`` (an observation, raw or preprocessed); raises :class:`DeploymentMismatchError`."""
        signature = tuple((key, value.shape) for key, value in batch.items() if isinstance(value, Tensor))
        if signature not in self._accepted:
            self.check_observation(batch)
            if len(self._accepted) >= _MAX_REMEMBERED_SHAPES:
                self._accepted.clear()
            self._accepted.add(signature)
        tasks = batch.get(TASK_KEY)
        if tasks and self.trained_tasks is not None:
            self.check_task(tasks)

    # ------------------------------------------------------------------ the checks
    def check_observation(self, batch: Mapping[str, Any]) -> None:
        """The arm (state width), the cloud (present, its exact point count) and the cameras."""
        state = _shape(batch.get(OBS_STATE))
        if state is not None and len(state) >= 1 and state[-1] != self.num_joints + 1:
            raise DeploymentMismatchError(self._arm_message(state))
        if self.cloud_points is not None:
            cloud = _shape(batch.get(POINTCLOUD_KEY))
            # The cloud features without the cloud: the policy's own stacked history, already checked.
            if cloud is None and CLOUD_FEATURES_KEY not in batch:
                raise DeploymentMismatchError(self._missing_cloud_message(batch))
            if cloud is not None and len(cloud) >= 2 and cloud[-1] == 3 and cloud[-2] != self.cloud_points:
                raise DeploymentMismatchError(self._point_count_message(cloud[-2]))
        missing = [key for key in self.cameras if key not in batch]
        if missing:
            raise DeploymentMismatchError(self._missing_cameras_message(missing, batch))
        for key, expected in self.cameras.items():
            frames = _shape(batch[key])
            if frames is not None and len(frames) >= 3 and frames[-3:] != expected:
                raise DeploymentMismatchError(self._frame_size_message(key, expected, frames[-3:]))

    def check_task(self, tasks: Any) -> None:
        """Warn, once per task, about a task description that is none of the trained ones."""
        for task in [tasks] if isinstance(tasks, str) else tasks:
            if not isinstance(task, str) or not task or task in self._accepted_tasks:
                continue
            self._accepted_tasks.add(task)
            if task not in self.trained_tasks:
                trained = self.trained_tasks[0] if len(self.trained_tasks) == 1 else list(self.trained_tasks)
                logger.warning(
                    "KADP: this checkpoint was trained on the task %r, but the env or robot asks for %r. KADP reads "
                    "no task text, so it runs the skill it was trained for; going on. (lerobot-eval: check "
                    "--env.task; lerobot-rollout: --task names the task, it does not change what the policy does.)",
                    trained, task,
                )

    # ------------------------------------------------------------------ the messages
    def _checkpoint_or_placeholder(self) -> str:
        return self.checkpoint or "<the checkpoint folder>"

    def _arm_message(self, state: tuple[int, ...]) -> str:
        recorded = f", recorded on robot type {self.trained_robot_type!r}" if self.trained_robot_type else ""
        return (
            f"this checkpoint drives the arm {self.robot!r} ({self.num_joints} joints + gripper = "
            f"{self.num_joints + 1} values of '{OBS_STATE}'{recorded}), but the env or robot gives "
            f"'{OBS_STATE}' with {state[-1]} values (shape {state}): it is another arm. Deploy the checkpoint on "
            f"a {self.robot!r} (lerobot-eval: an --env.task of that arm; lerobot-rollout: a --robot.type of it), "
            f"or train one for this arm"
        )

    def _point_count_message(self, given: int) -> str:
        return (
            f"this checkpoint was trained on clouds of {self.cloud_points} points ('{POINTCLOUD_KEY}' "
            f"({self.cloud_points}, 3) in its config.json), but the env or robot gives clouds of {given} points; "
            f"the count must be the trained one exactly. lerobot-eval: pass --env.num_points={self.cloud_points} "
            f"(not {given}); a robot: rebuild the depth step with {DEPTH_STEP_COMMAND}, which takes the "
            f"checkpoint's count"
        )

    def _depth_step_commands(self) -> str:
        checkpoint = self._checkpoint_or_placeholder()
        output = f"{checkpoint.rstrip('/')}_depth" if self.checkpoint else "<new folder>"
        tasks = _scene_tasks_for(self.trained_tasks) if self.trained_tasks else []
        task = tasks[0] if len(tasks) == 1 else "<the gym_kadp task, e.g. PickCube-v0>"
        return (
            f"  kadp_sim:   {DEPTH_STEP_COMMAND} --policy_path={checkpoint} --output_dir={output} "
            f"--robot.task={task} (and the --robot.cameras=... you give lerobot-rollout)\n"
            f"  a real arm: {DEPTH_STEP_COMMAND} --policy_path={checkpoint} --output_dir={output} "
            f"--cameras_file=<cameras.json> --crop_low='[x,y,z]' --crop_high='[x,y,z]' --max_depth=<metres>\n"
            f"then run the copy: lerobot-rollout --policy.path={output} ..."
        )

    def _missing_cloud_message(self, batch: Mapping[str, Any]) -> str:
        depth = sorted(key for key, value in batch.items() if _is_depth_image(key, _shape(value)))
        wanted = f"point clouds ('{POINTCLOUD_KEY}' ({self.cloud_points}, 3))"
        if depth:
            return (
                f"this checkpoint reads {wanted}, but the observation has depth images {depth} and no cloud: "
                f"the checkpoint ({self._checkpoint_or_placeholder()}) lacks the depth-to-cloud step "
                f"({DEPTH_STEP_NAME}) that builds the cloud from a robot's depth images in its preprocessor. "
                f"Write a copy that has it:\n{self._depth_step_commands()}"
            )
        return (
            f"this checkpoint reads {wanted}, but the observation has none (keys {sorted(batch)}). lerobot-eval: "
            f"an env that gives clouds (--env.obs_type=pointcloud or pointcloud_pixels, "
            f"--env.num_points={self.cloud_points}); a robot with depth cameras: a copy of the checkpoint with "
            f"the depth-to-cloud step:\n{self._depth_step_commands()}"
        )

    def _missing_cameras_message(self, missing: list[str], batch: Mapping[str, Any]) -> str:
        given = sorted(key for key in batch if key.startswith(CAMERA_PREFIX))
        names = ",".join(key[len(CAMERA_PREFIX):] for key in self.cameras)
        return (
            f"KADPPolicy needs '{missing[0]}' in the batch: this checkpoint reads the cameras {list(self.cameras)}, "
            f"but the observation's camera keys are {given} ({missing} missing). lerobot-eval: "
            f"--env.obs_type=pixels (or pointcloud_pixels) "
            f"--env.pixel_cameras='[{names}]'; lerobot-rollout: cameras of those names on the robot, or "
            f"--rename_map='{{\"{CAMERA_PREFIX}<given>\": \"{missing[0]}\"}}'"
        )

    def _frame_size_message(self, key: str, expected: tuple[int, ...], given: tuple[int, ...]) -> str:
        return (
            f"'{key}' must be (B, {self.n_obs_steps}, *{expected}) or (B, *{expected}) camera frames, the "
            f"(channels, height, width) it was trained on, got frames of {given} from the env or robot. lerobot-eval: "
            f"--env.image_height={expected[1]} --env.image_width={expected[2]}; "
            f"a robot: set the camera to {expected[2]} x {expected[1]} pixels"
        )
