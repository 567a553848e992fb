"""A small dataset in the layout ``lerobot-record`` writes for an ``so101_follower`` with two cameras.

Nothing about the layout is written by hand: the robot is LeRobot's own SO follower, built
from its config with two OpenCV camera configs (constructing it opens no port and no camera),
and its ``observation_features`` / ``action_features`` go through the same LeRobot functions
``lerobot-record`` calls (LeRobot's default processors, ``aggregate_pipeline_dataset_features``,
``combine_feature_dicts``, ``LeRobotDataset.create`` with the defaults of
``DatasetRecordConfig``, ``build_dataset_frame``, ``add_frame``, ``save_episode``,
``VideoEncodingManager`` and ``finalize``). So the dataset has what a recording of a real
SO-101 has: ``robot_type`` as LeRobot names the follower (``so_follower`` in LeRobot 0.6),
``shoulder_pan.pos`` ... ``wrist_roll.pos`` in degrees and ``gripper.pos`` from 0 to 100 in
``observation.state`` and ``action``, and ``observation.images.front`` / ``.wrist`` as AV1 video.

What the robot would have read comes from the project's SO-101 simulator instead of hardware:
the scripted expert of ``SO101PickCube-v0`` drives the arm, the env reports its joints in the
same SO-101 convention (degrees, gripper 0-100) and renders its ``front`` and ``wrist``
cameras. The expert's commands are the actions, as a leader arm's positions are in a real
recording. Each frame is one 10 Hz control step of the simulator, stamped at the dataset's
``fps`` (lerobot-record's default, 30, unless asked otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

CAMERAS: tuple[str, ...] = ("front", "wrist")
"""The two OpenCV cameras of the recording, named as the SO-101 simulator's cameras are."""

TASK = "SO101PickCube-v0"
"""The simulated task that provides the arm's motion and the camera frames."""


@dataclass(frozen=True)
class RecordedDataset:
    """Where :func:`record_so101_two_camera_dataset` wrote its dataset, and what it holds.

    Attributes:
        root: the dataset's directory (``--dataset.root``).
        repo_id: its repository id (``--dataset.repo_id``).
        robot_type: the ``robot_type`` written into ``meta/info.json`` (LeRobot's follower name).
        fps: the dataset's frame rate.
        width / height: the size of every camera frame, in pixels.
        episodes / frames_per_episode: how many episodes of how many frames each.
        task: the task description every frame carries (``--dataset.single_task``).
    """

    root: Path
    repo_id: str
    robot_type: str
    fps: int
    width: int
    height: int
    episodes: int
    frames_per_episode: int
    task: str


def record_so101_two_camera_dataset(
    root: Path,
    repo_id: str = "local/so101_record",
    *,
    episodes: int = 2,
    frames_per_episode: int = 20,
    width: int = 64,
    height: int = 48,
    fps: int | None = None,
    first_seed: int = 0,
) -> RecordedDataset:
    """Record ``episodes`` episodes of ``frames_per_episode`` frames into ``root`` as lerobot-record would.

    Args:
        root: a directory that must not exist yet (LeRobot creates it); the follower's (empty)
            calibration directory is made beside it, ``<root>_calibration``, not in the user's cache.
        repo_id: the dataset's id, used as given (lerobot-record's ``--dataset.no_stamp=true``).
        episodes / frames_per_episode: at least 1 each, and no more frames than the task's step
            limit; the expert's plan is cut where the episode ends (the cube need not be lifted).
        width / height: the cameras' frame size in pixels, as ``--robot.cameras`` gives it (64 x 48
            is what the tests use; KADP's image encoder needs 33 or more a side after its crop).
        fps: the dataset's frame rate; None takes lerobot-record's default.
        first_seed: the simulator seed of the first episode (the next ones count up).

    Returns:
        What was written (see :class:`RecordedDataset`); the dataset is finalized and readable
        with ``LeRobotDataset(repo_id, root=root)``.

    Raises:
        ValueError: too few episodes or frames, or more frames than the task's step limit.
        ImportError: LeRobot's Feetech motor SDK is missing (``pip install 'lerobot[feetech]'``),
            without which LeRobot cannot build the SO follower, as on a real recording machine.
    """
    import gymnasium as gym
    from lerobot.cameras.opencv import OpenCVCameraConfig
    from lerobot.configs.dataset import DatasetRecordConfig
    from lerobot.datasets import (
        LeRobotDataset,
        VideoEncodingManager,
        aggregate_pipeline_dataset_features,
        create_initial_features,
    )
    from lerobot.processor import make_default_processors
    from lerobot.robots import make_robot_from_config
    from lerobot.robots.so_follower import SO101FollowerConfig
    from lerobot.utils.constants import ACTION, OBS_STR
    from lerobot.utils.feature_utils import build_dataset_frame, combine_feature_dicts

    import gym_kadp  # noqa: F401  (registers the tasks)
    from gym_kadp.experts.registry import make_expert

    if episodes < 1 or frames_per_episode < 1:
        raise ValueError(f"episodes and frames_per_episode must be >= 1, got {episodes} and {frames_per_episode}")
    step_limit = gym.spec(f"gym_kadp/{TASK}").max_episode_steps
    if step_limit is not None and frames_per_episode > step_limit:
        raise ValueError(f"{TASK} episodes end after {step_limit} steps; got frames_per_episode={frames_per_episode}")
    record = DatasetRecordConfig(
        repo_id=repo_id, single_task=_task_description(),
        root=root, num_episodes=episodes, push_to_hub=False, no_stamp=True,
    )
    if fps is not None:
        record.fps = int(fps)
    root = Path(root)
    # The follower as lerobot-record's --robot.type=so101_follower --robot.cameras=... builds it;
    # its calibration directory is kept beside the dataset instead of the user's cache.
    robot_config = SO101FollowerConfig(
        port="/dev/null", id="kadp_layout_test", calibration_dir=root.parent / f"{root.name}_calibration",
        cameras={
            name: OpenCVCameraConfig(index_or_path=index, width=width, height=height, fps=record.fps)
            for index, name in enumerate(CAMERAS)
        },
    )
    robot = make_robot_from_config(robot_config)
    teleop_action_processor, _robot_action_processor, robot_observation_processor = make_default_processors()
    features = combine_feature_dicts(
        aggregate_pipeline_dataset_features(
            pipeline=teleop_action_processor,
            initial_features=create_initial_features(action=robot.action_features),
            use_videos=record.video,
        ),
        aggregate_pipeline_dataset_features(
            pipeline=robot_observation_processor,
            initial_features=create_initial_features(observation=robot.observation_features),
            use_videos=record.video,
        ),
    )
    motor_keys = list(robot.action_features)
    dataset = LeRobotDataset.create(
        record.repo_id, record.fps, root=record.root, robot_type=robot.name, features=features,
        use_videos=record.video, image_writer_processes=record.num_image_writer_processes,
        image_writer_threads=record.num_image_writer_threads_per_camera * len(robot.cameras),
        batch_encoding_size=record.video_encoding_batch_size, rgb_encoder=record.rgb_encoder,
        depth_encoder=record.depth_encoder, encoder_threads=record.encoder_threads,
        streaming_encoding=record.streaming_encoding, encoder_queue_maxsize=record.encoder_queue_maxsize,
    )
    env = None
    try:  # finalized whatever happens, as lerobot-record does
        env = gym.make(
            f"gym_kadp/{TASK}", obs_type="pixels", num_points=16, pixel_cameras=CAMERAS, image_size=(width, height),
        )
        expert = make_expert(TASK)
        with VideoEncodingManager(dataset):
            for episode in range(episodes):
                observation, _ = env.reset(seed=first_seed + episode)
                expert.reset(env)
                for _ in range(frames_per_episode):
                    command = expert.act(observation)
                    # What the SO follower's get_observation() and a leader's get_action() return.
                    raw_observation = {key: float(v) for key, v in zip(motor_keys, observation["agent_pos"])}
                    raw_observation.update({name: observation["pixels"][name] for name in CAMERAS})
                    raw_action = {key: float(v) for key, v in zip(motor_keys, command)}
                    observation_frame = build_dataset_frame(
                        dataset.features, robot_observation_processor(raw_observation), prefix=OBS_STR
                    )
                    action_frame = build_dataset_frame(
                        dataset.features, teleop_action_processor((raw_action, raw_observation)), prefix=ACTION
                    )
                    dataset.add_frame({**observation_frame, **action_frame, "task": record.single_task})
                    observation, *_ = env.step(command)
                dataset.save_episode()
    finally:
        if env is not None:
            env.close()
        dataset.finalize()
    return RecordedDataset(
        root=root, repo_id=record.repo_id, robot_type=robot.name, fps=record.fps, width=width, height=height,
        episodes=episodes, frames_per_episode=frames_per_episode, task=record.single_task,
    )


def _task_description() -> str:
    """The simulated task's own description, as a user would type it into ``--dataset.single_task``."""
    from gym_kadp.tasks.so101_pick_cube import SO101PickCubeEnv

    return SO101PickCubeEnv.task_description


