"""Configuration of the Kinematics-Aware Diffusion Policy (KADP).

Registering the class under the policy type ``kadp`` is what makes
``lerobot-train --policy.type=kadp`` resolve; LeRobot then finds ``KADPPolicy`` in
``modeling_kadp`` and ``make_kadp_pre_post_processors`` in ``processor_kadp`` by naming
convention. Defaults follow Sections IV and V-A of the paper (T_o=2, T_a=8, T_e=4, 100
training / 10 DDIM steps, sample prediction, AdamW 1e-4 / 1e-6); the network sizes come
from a ``preset`` (``cpu`` fits a 2-core laptop, ``paper`` assumes a GPU).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim.schedulers import DiffuserSchedulerConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_kadp.errors import SettingError
from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.policy.networks.image_encoder import IMAGE_TOKENS, RGB_CHANNELS, TRUNK_STAGES, ImageEncoderSettings
from lerobot_kadp.policy.optimizer import KADPAdamWConfig
from lerobot_kadp.kinematics.registry import (
    get_description,
    known_node_sets,
    known_robots,
    register_description,
    robot_for_dataset_type,
)

logger = logging.getLogger(__name__)

POLICY_TYPE = "kadp"

ACTION_SPACES = ("node", "joint", "ee", "erj")
FORWARD_MAPS = ("exact", "mlp")
DEFAULT_ROBOT = "panda"
"""The arm of a config that names none, when no dataset names one either."""
ROBOT_SETTINGS = ("nodes", "gripper_max_opening", "workspace_low", "workspace_high", "kinematic_constraints")
"""Settings whose unset value the arm's description decides."""
OBSERVATIONS = ("auto", "pointcloud", "cameras", "both")
"""What the policy conditions on; ``auto`` takes what the dataset has (both when it has both)."""
CAMERA_OBSERVATIONS = ("cameras", "both")
"""The :data:`OBSERVATIONS` that insist on camera frames."""
CAMERA_PREFIX = f"{OBS_IMAGES}."
"""Camera ``<name>`` is the feature ``observation.images.<name>``."""
DEFAULT_CAMERA_DROPOUT = 0.5
"""Camera dropout of a policy that reads two or more cameras and sets none: each camera hidden
from half the training samples, so that the policy cannot act on one view alone (the evidence
is in ``docs/results/cameras_and_lerobot_policies.md``)."""
SHARED_ROBOT_TYPES: dict[str, str] = {"so_follower": "so101_follower"}
"""``robot_type`` values LeRobot writes for more than one arm -> the robot type of the built-in arm
they are read as. LeRobot 0.6 drives ``--robot.type=so100_follower`` and ``so101_follower`` with one
class, whose name ``so_follower`` is what ``lerobot-record`` writes; the SO-101 is the built-in arm
of the two (an SO-100 is described in a file: ``--policy.robot_file``)."""

# Sizes per preset: (encoder hidden dims, encoder output dim, U-Net down dims, points the
# encoder reads; 0 = every point of the cloud). On a CPU the per-point MLP dominates a
# training step (about 0.2 s for 2 x 1024 points at batch 16, 0.03 s for 2 x 256).
PRESETS: dict[str, tuple[tuple[int, ...], int, tuple[int, ...], int]] = {
    "cpu": ((64, 128, 256), 64, (64, 128, 256), 256),
    "paper": ((64, 128, 256), 128, (256, 512, 1024), 0),
}

PRESET_INFERENCE_STEPS: dict[str, int] = {"cpu": 3, "paper": 10}
"""DDIM steps per chunk per preset when ``num_inference_steps`` is unset. The ``cpu`` preset's 3
held success on PushButtonElbow-v0 and PickCube-v0 at 10, 5 and 3 steps alike (docs/results/latency.md)
for a third of the denoising; the ``paper`` preset keeps the paper's 10."""


def _default_normalization() -> dict[str, NormalizationMode]:
    """Camera frames by the dataset's per-channel mean and std; everything else unchanged.

    KADP normalises its own features: point cloud and nodes share ONE isotropic workspace
    map and joints are scaled by their limits; dataset min/max statistics per feature would
    give the point cloud and the nodes different coordinates and break the consistent 3D
    frame the method rests on. Camera frames (LeRobot gives them as float in [0, 1]) are
    normalised as LeRobot's own image policies do, by LeRobot's normaliser with the
    dataset's statistics, which the checkpoint's preprocessor keeps.
    """
    return {
        "VISUAL": NormalizationMode.MEAN_STD,
        "STATE": NormalizationMode.IDENTITY,
        "ENV": NormalizationMode.IDENTITY,
        "ACTION": NormalizationMode.IDENTITY,
    }


DEFAULT_CONTROL_FPS = 10.0
"""Commands per second of a policy trained on no dataset that says its rate: gym_kadp's 10 Hz."""

MAX_RECORDED_TASKS = 64
"""Most task descriptions a checkpoint records (see :meth:`KADPConfig.remember_training_data`)."""


def _task_descriptions(tasks: Any) -> tuple[str, ...] | None:
    """The task descriptions of a dataset's ``tasks`` (LeRobot's table indexed by them, a dict
    of index -> description, or a list), sorted; None when unknown or too many."""
    if tasks is None:
        return None
    if hasattr(tasks, "index") and not isinstance(tasks, (list, tuple)):  # LeRobot 0.6: a DataFrame
        names = list(tasks.index)
    elif isinstance(tasks, dict):
        names = list(tasks.values())
    else:
        names = list(tasks)
    names = sorted({str(name) for name in names if name is not None and str(name)})
    if not names or len(names) > MAX_RECORDED_TASKS:
        return None
    return tuple(names)


@PreTrainedConfig.register_subclass(POLICY_TYPE)
@dataclass
class KADPConfig(PreTrainedConfig):
    """Settings of a KADP policy.

    Args:
        robot: name of the arm description the node features are computed for: a
            built-in arm (``panda``, ``panda_kitchen``: the Panda within FrankaKitchen's joint
            bounds, ``so101``) or the one ``robot_file`` describes. Unset, the arm the
            training dataset was recorded on (its ``robot_type``, when it names a known arm:
            kadp-collect writes the task's), else ``panda``: the kitchen's recordings differ
            from the Panda's only in joint 6's bound, which no feature shape reveals.
        nodes: node set on the arm body that represents state and action; unset, the
            arm's default (the Panda's ``node8``, the paper's default, whose ablations are
            ``node5`` and ``node3``; the SO-101's ``node6``).
        robot_file: a JSON file describing an arm that is not built in (model file,
            joints, frozen joints, gripper frame, node sets; see README "Adding an arm").
            It is read once and embedded in ``robot_description``, then cleared, so the
            checkpoint carries the arm and needs no file on the machine that loads it.
        robot_description: the embedded description (written by the config itself from
            ``robot_file``; a checkpoint's copy is what ``from_pretrained`` rebuilds).
        n_obs_steps: observation history length T_o.
        horizon: action prediction horizon T_a (divisible by 2 ** (len(down_dims) - 1)).
        n_action_steps: actions executed per prediction T_e (<= horizon - n_obs_steps + 1).
        action_space: the robot's state and action representation, the only thing the
            paper's baselines change: ``node`` (KADP: 3D node trajectories), ``joint``
            (DP3-Joint: limit-normalised joints), ``ee`` (DP3-EE: gripper position and 6D
            rotation, mink IK to joints) or ``erj`` (DP3-ERJ, after Mazzaglia et al.: the
            ``ee`` pose plus the redundant joint ``redundant_joint``, held fixed by the IK).
        redundant_joint: for ``erj``, the number (1-based) of the joint carried next to the
            pose. Default 1, the Panda's base joint: with the gripper pose given, the arm
            keeps one degree of self-motion (the elbow swinging about the shoulder-wrist
            line), and fixing joint 1 picks one point on it.
        kinematic_constraints: node space only; noise in joint space mapped through FK
            (Section IV-B). False is the paper's "w/o KC" ablation: plain node diffusion.
            Unset, it is on for node sets that determine the configuration (``node8``) and
            off for the others (``node5``, ``node3``: the paper's protocol); True with
            those is refused, because their IK has no unique answer.
        forward_map: F_ik(A_0) used by the constrained forward process during training:
            ``exact`` takes the dataset's own action joints (A_0 = FK(q) exactly), ``mlp``
            the paper's frozen IK-MLP, fitted on the first training step and stored in the
            checkpoint (``ik_mlp_*`` set its size and budget).
        ik_node_weights: optional per-node weights Lambda of the sampling IK (Eq. 3).
        intermediate_ik_iterations: cap on mink iterations of the IK in every denoising
            step but the last (0: no cap). Each step's iterate stays feasible whatever
            the cap; the last step, which the chunk lands on, is solved in full.
        traced_inference: run the U-Net's sampling calls from a TorchScript trace of the
            same network (same weights, same results): about 30% less time per denoising
            step on a CPU, where Python dispatch dominates at batch 1. False runs eagerly.
        workspace_low / workspace_high: the box the single isotropic affine map takes to
            about [-1, 1]; point cloud and nodes share it. Unset, the arm's own box.
        gripper_max_opening: the state's gripper opening when fully open (the Panda's
            finger distance, 0.08 m); the observed opening is scaled by it. Unset, the
            arm's own value.
        control_fps: rate at which commands are sent; with the arm's speed limits it sets
            the largest joint change per command. Unset, the training dataset's fps (the
            rate its actions were recorded at, e.g. 30 for ``lerobot-record``'s default),
            else :data:`DEFAULT_CONTROL_FPS` (gym_kadp's 10 Hz); saved resolved.
        preset: ``cpu`` or ``paper``; fills ``encoder_dims``, ``encoder_out_dim``,
            ``down_dims`` and ``encoder_points`` when those are left unset.
        encoder_points: the point cloud is thinned to this many points by farthest point
            sampling inside the policy before encoding (0: use every point). The ``cpu``
            preset reads 256 of the recorded cloud, the ``paper`` preset all of it.
        optimizer_lr_backbone: peak learning rate of the camera encoders' ResNet-18 trunks;
            unset, ``optimizer_lr`` like every other weight (the option ACT's config names
            the same way). The cosine schedule scales both rates alike.
        scheduler_name / scheduler_warmup_steps: learning-rate schedule over the run's
            ``--steps`` (a diffusers schedule name; DP3's cosine with 500 warm-up steps by
            default, ``constant`` for none).
        use_ema / ema_power / ema_max_decay: act with an exponential moving average of the
            trained weights (as Diffusion Policy and DP3 do), decay 1 - (1 + step) ** -power
            capped at ``ema_max_decay``; ``lerobot-train`` updates it after every step.
        ema_update_every: fold the weights into the average every this many steps, with
            the decay of all the steps in between (1: every step). Each fold is a pass over
            every weight, about 5% of a ``cpu`` preset training step on a CPU; the average
            spans hundreds of steps, so folding every 10 changes it very little.
        do_mask_loss_for_padding: drop padded action steps (``action_is_pad``) from the
            loss. Off by default: LeRobot pads by repeating the episode's last frame,
            which is a valid "hold still" target.
        num_train_timesteps / num_inference_steps / beta_schedule: DDPM training and DDIM
            sampling schedules; prediction is always the clean sample (DP3, Eq. 8). Unset,
            ``num_inference_steps`` is the preset's (:data:`PRESET_INFERENCE_STEPS`: 3 for
            ``cpu``, 10 for ``paper``); evaluation may change it (``--policy.num_inference_steps``).

    Observation (point cloud and / or RGB cameras; the nodes, the IK and the safety rule
    are the same whatever the policy sees):

        observation: ``auto`` (default) conditions on what the dataset has: its point
            cloud, its cameras, or both when it has both; ``pointcloud``, ``cameras`` or
            ``both`` insist on one (an error names what the dataset has instead). Each
            observation step gives one state token, one cloud token when a cloud is read,
            and each camera's tokens (one, or one per feature-map cell: ``image_tokens``).
        cameras: the names of the cameras read (``front`` for ``observation.images.front``),
            in token order; unset, every RGB camera of the dataset.
        image_resize_shape: (height, width) frames are resized to before cropping; unset,
            the recorded size.
        image_crop_ratio / image_crop_shape: frames are cropped to ``image_crop_shape``
            (height, width) or, when it is unset, to ``image_crop_ratio`` of the (resized)
            frame (0.9: 86 x 86 of 96 x 96); 1.0 crops nothing. The crop is random in
            training when ``image_crop_is_random``, centred at inference.
        image_use_group_norm: GroupNorm instead of the ResNet-18 trunk's BatchNorm.
        image_shared_encoder: one encoder reads every camera (True) or each camera has its
            own (False); cameras of different frame sizes need their own.
        image_keypoints: spatial-softmax keypoints per camera before the token projection.
        image_trunk_stages: residual stages of the ResNet-18 trunk kept: 4 (as published) or
            3 (no last stage: keypoints on a feature map twice as fine, a quarter of the weights).
        image_tokens: ``keypoints`` (one token per camera and step: its spatial-softmax
            keypoints, as LeRobot's diffusion policy reads images) or ``feature_map`` (one
            token per cell of the trunk's feature map, as ACT reads them: 36 per camera and
            step for 86 x 86 crops and a three-stage trunk).
        image_camera_dropout: probability that a training sample loses one camera's tokens (each
            camera drawn on its own), so that the policy cannot act on one camera alone; 0 draws
            nothing. Unset: ``DEFAULT_CAMERA_DROPOUT`` when the policy reads two or more cameras,
            0 when it reads one or none (:attr:`camera_dropout`). Inference always reads every camera.
        state_dropout: probability that a training sample loses its arm-state tokens (every
            observation step), so that the policy must keep reading its cloud or cameras rather
            than continue the demonstration its arm state recognises; 0 (the default) draws
            nothing. Inference always reads the state.

    What it was trained on (written at training time from the dataset; checked when the policy
    is deployed, see :mod:`lerobot_kadp.policy.deployment_checks`):

        trained_tasks: the training dataset's task descriptions (``Pick up the red cube and
            lift it.``); an env or robot asking for another task gets a warning, once. None
            (a checkpoint saved before the field existed, or made without a dataset): unknown,
            not checked.
        trained_robot_type: the training dataset's ``robot_type``, named in the arm mismatch error.
    """

    robot: str | None = None
    nodes: str | None = None
    robot_file: str | None = None
    robot_description: dict[str, Any] | None = None
    n_obs_steps: int = 2
    horizon: int = 8
    n_action_steps: int = 4

    action_space: str = "node"
    redundant_joint: int = 1
    kinematic_constraints: bool | None = None
    forward_map: str = "exact"
    ik_node_weights: list[float] | None = None
    intermediate_ik_iterations: int = 1
    traced_inference: bool = True
    ik_mlp_hidden_dim: int = 512
    ik_mlp_steps: int = 6000
    ik_mlp_batch_size: int = 1024

    workspace_low: tuple[float, float, float] | None = None
    workspace_high: tuple[float, float, float] | None = None
    gripper_max_opening: float | None = None
    control_fps: float | None = None

    preset: str = "cpu"
    encoder_dims: tuple[int, ...] | None = None
    encoder_out_dim: int | None = None
    down_dims: tuple[int, ...] | None = None
    encoder_points: int | None = None
    kernel_size: int = 5
    n_groups: int = 8
    attention_heads: int = 4

    # Observation: point cloud and / or RGB cameras (see the class docstring).
    observation: str = "auto"
    cameras: tuple[str, ...] | None = None
    image_resize_shape: tuple[int, int] | None = None
    image_crop_ratio: float = 0.9
    image_crop_shape: tuple[int, int] | None = None
    image_crop_is_random: bool = True
    image_use_group_norm: bool = True
    image_shared_encoder: bool = True
    image_keypoints: int = 32
    image_trunk_stages: int = 4
    image_tokens: str = "keypoints"
    image_camera_dropout: float | None = None
    state_dropout: float = 0.0

    # What it was trained on (see the class docstring); set from the dataset by KADPPolicy.
    trained_tasks: tuple[str, ...] | None = None
    trained_robot_type: str | None = None

    num_train_timesteps: int = 100
    num_inference_steps: int | None = None
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "sample"
    do_mask_loss_for_padding: bool = False
    use_ema: bool = True
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999
    ema_update_every: int = 10

    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=_default_normalization)

    optimizer_lr: float = 1e-4
    optimizer_lr_backbone: float | None = None
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 1e-6
    optimizer_grad_clip_norm: float = 10.0
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 500

    def __post_init__(self) -> None:
        """Fill what the arm and the preset decide, then refuse any bad value (``SettingError``
        naming the field and what it accepts) before anything is built."""
        super().__post_init__()
        self._settle_robot()
        self._check_diffusion_settings()
        self._settle_networks()
        self._check_inference_and_training_settings()
        self._check_image_settings()
        if self.trained_tasks is not None:
            self.trained_tasks = tuple(str(task) for task in self.trained_tasks)

    def _settle_robot(self) -> None:
        """The arm (a registered name, a JSON file or an embedded description) and what it decides
        when left unset: nodes, gripper opening, workspace box."""
        # Remembered (not saved) so that adopt_dataset_robot can redo what the arm decides.
        self._robot_left_unset = self.robot is None and not self.robot_file and not self.robot_description
        self._robot_settings_left_unset = tuple(name for name in ROBOT_SETTINGS if getattr(self, name) is None)
        self._resolve_robot_description()
        if self.robot is None:
            self.robot = DEFAULT_ROBOT
        if self.robot not in known_robots():
            raise SettingError(
                f"Unknown robot {self.robot!r}; known robots: {known_robots()} "
                "(describe another arm in a JSON file and pass --policy.robot_file=PATH)"
            )
        description = get_description(self.robot)
        if self.nodes is None:
            self.nodes = description.node_set_default
        if self.gripper_max_opening is None:
            self.gripper_max_opening = description.gripper_max_opening
        if self.workspace_low is None:
            self.workspace_low = tuple(description.workspace_low)
        if self.workspace_high is None:
            self.workspace_high = tuple(description.workspace_high)
        if self.nodes not in known_node_sets(self.robot):
            raise SettingError(
                f"Unknown node set {self.nodes!r} for robot {self.robot!r}; "
                f"known node sets: {known_node_sets(self.robot)}"
            )

    def _check_diffusion_settings(self) -> None:
        """Horizons, action space, redundant joint, kinematic constraints, forward map, prediction."""
        if self.n_obs_steps < 1:
            raise SettingError(f"n_obs_steps must be >= 1, got {self.n_obs_steps}")
        if self.horizon < self.n_obs_steps:
            raise SettingError(
                f"horizon must be >= n_obs_steps = {self.n_obs_steps} (the predicted chunk spans the "
                f"{self.n_obs_steps} observed steps, then those to execute), got {self.horizon}"
            )
        if not 1 <= self.n_action_steps <= self.horizon - self.n_obs_steps + 1:
            raise SettingError(
                f"n_action_steps must be in [1, horizon - n_obs_steps + 1 = "
                f"{self.horizon - self.n_obs_steps + 1}], got {self.n_action_steps}"
            )
        if self.action_space not in ACTION_SPACES:
            raise SettingError(f"action_space must be one of {ACTION_SPACES}, got {self.action_space!r}")
        if not 1 <= self.redundant_joint <= self.num_joints:
            raise SettingError(
                f"redundant_joint is a 1-based joint number in [1, {self.num_joints}], got {self.redundant_joint}"
            )
        determining = get_description(self.robot).determining_node_sets
        if self.kinematic_constraints is None:
            self.kinematic_constraints = self.nodes in determining
        elif self.kinematic_constraints and self.nodes not in determining and self.action_space == "node":
            raise SettingError(
                f"kinematic_constraints=True needs nodes that determine the arm's configuration "
                f"({list(determining)} for {self.robot!r}); {self.nodes!r} does not, so the IK at every "
                f"denoising step has no unique answer (the paper runs {self.nodes} without constraints). "
                f"Pass --policy.kinematic_constraints=false, or leave it unset for that default."
            )
        if self.forward_map not in FORWARD_MAPS:
            raise SettingError(f"forward_map must be one of {FORWARD_MAPS}, got {self.forward_map!r}")
        if self.prediction_type != "sample":
            raise SettingError(f"KADP predicts the clean sample (DP3); prediction_type must be 'sample', got {self.prediction_type!r}")

    def _settle_networks(self) -> None:
        """The preset's widths (and DDIM steps) where unset, then the U-Net's fit to the horizon and the workspace box."""
        if self.preset not in PRESETS:
            raise SettingError(f"preset must be one of {sorted(PRESETS)}, got {self.preset!r}")
        encoder_dims, encoder_out_dim, down_dims, encoder_points = PRESETS[self.preset]
        self.encoder_dims = tuple(self.encoder_dims or encoder_dims)
        self.encoder_out_dim = int(self.encoder_out_dim or encoder_out_dim)
        self.down_dims = tuple(self.down_dims or down_dims)
        self.encoder_points = int(encoder_points if self.encoder_points is None else self.encoder_points)
        if self.num_inference_steps is None:
            self.num_inference_steps = PRESET_INFERENCE_STEPS[self.preset]
        if self.encoder_points < 0:
            raise SettingError(f"encoder_points must be >= 0 (0: every point), got {self.encoder_points}")
        downsampling = 2 ** (len(self.down_dims) - 1)
        if self.horizon % downsampling:
            raise SettingError(
                f"horizon={self.horizon} must be divisible by 2 ** (len(down_dims) - 1) = {downsampling}"
            )
        if len(self.workspace_low) != 3 or len(self.workspace_high) != 3 or not all(
            h > lo for lo, h in zip(self.workspace_low, self.workspace_high)
        ):
            raise SettingError(
                f"workspace_low/high need 3 values each with low < high, got {self.workspace_low}, {self.workspace_high}"
            )

    def _check_inference_and_training_settings(self) -> None:
        """IK caps, weight average, command rate and DDIM steps."""
        if self.intermediate_ik_iterations < 0:
            raise SettingError(f"intermediate_ik_iterations must be >= 0 (0: no cap), got {self.intermediate_ik_iterations}")
        if self.ema_update_every < 1:
            raise SettingError(f"ema_update_every must be >= 1, got {self.ema_update_every}")
        if self.optimizer_lr_backbone is not None and not 0 < self.optimizer_lr_backbone < float("inf"):
            raise SettingError(
                f"optimizer_lr_backbone must be a learning rate > 0 (unset: optimizer_lr), got {self.optimizer_lr_backbone}"
            )
        if not 0.0 <= self.ema_max_decay < 1.0 or not self.ema_power > 0:
            raise SettingError(
                f"ema_max_decay must be in [0, 1) and ema_power > 0, got {self.ema_max_decay} and {self.ema_power}"
            )
        if self.control_fps is not None and not self.control_fps > 0:
            raise SettingError(f"control_fps must be > 0, got {self.control_fps}")
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise SettingError(
                f"num_inference_steps must be in [1, num_train_timesteps={self.num_train_timesteps}], "
                f"got {self.num_inference_steps}"
            )

    def _check_image_settings(self) -> None:
        """The observation choice and the image options, on their own (the dataset is checked later)."""
        if self.observation not in OBSERVATIONS:
            raise SettingError(f"observation must be one of {OBSERVATIONS}, got {self.observation!r}")
        if self.cameras is not None:
            self.cameras = tuple(self.cameras)
            if not self.cameras or not all(isinstance(name, str) and name and "." not in name for name in self.cameras):
                raise SettingError(
                    f"cameras must name one or more cameras, as in observation.images.<name> (e.g. [front,wrist]), "
                    f"got {self.cameras!r}"
                )
            if self.observation == "pointcloud":
                raise SettingError(f"cameras={list(self.cameras)} is given but observation='pointcloud' reads no camera")
        for name in ("image_resize_shape", "image_crop_shape"):
            value = getattr(self, name)
            if value is not None:
                if len(value) != 2 or not all(int(v) == v and v >= 1 for v in value):
                    raise SettingError(f"{name} must be (height, width) in pixels, both >= 1, got {value!r}")
                setattr(self, name, (int(value[0]), int(value[1])))
        if not 0.0 < self.image_crop_ratio <= 1.0:
            raise SettingError(f"image_crop_ratio must be in (0, 1] (1.0: no crop), got {self.image_crop_ratio}")
        if self.image_keypoints < 1:
            raise SettingError(f"image_keypoints must be >= 1, got {self.image_keypoints}")
        if self.image_trunk_stages not in TRUNK_STAGES:
            raise SettingError(f"image_trunk_stages must be one of {list(TRUNK_STAGES)}, got {self.image_trunk_stages}")
        if self.image_camera_dropout is not None and not 0.0 <= self.image_camera_dropout < 1.0:
            raise SettingError(f"image_camera_dropout must be a probability in [0, 1) (0: every camera always read), "
                               f"got {self.image_camera_dropout}")
        if not 0.0 <= self.state_dropout < 1.0:
            raise SettingError(f"state_dropout must be a probability in [0, 1) (0: the arm state always read), "
                               f"got {self.state_dropout}")
        if self.image_tokens not in IMAGE_TOKENS:
            raise SettingError(f"image_tokens must be one of {list(IMAGE_TOKENS)}, got {self.image_tokens!r}")

    def _resolve_robot_description(self) -> None:
        """Read ``robot_file`` into ``robot_description``, and make that description known by name."""
        from lerobot_kadp.kinematics.description_io import (
            DescriptionError,
            description_from_dict,
            description_to_dict,
            read_description_file,
        )

        try:
            if self.robot_file:
                description = read_description_file(self.robot_file)
                self.robot_description = description_to_dict(description)
                self.robot_file = None
            elif self.robot_description:
                description = description_from_dict(self.robot_description)
            else:
                return
            register_description(description)
        except (DescriptionError, ValueError, FileNotFoundError) as error:
            raise SettingError(f"robot description: {error}") from None
        self.robot = description.name

    def adopt_dataset_robot(self, robot_type: str | None) -> str | None:
        """Take the training dataset's arm when no arm was named; returns the arm adopted, or None.

        LeRobot builds the config from the command line before it opens the dataset, so
        the arm is settled here, when the policy is made from the dataset's metadata (before
        its preprocessor is made from this config). Settings the arm decides and the user
        left unset (nodes, workspace box, gripper opening, constraints) follow the new arm.
        A named arm is kept; a dataset of another known arm only gets a warning, since the
        shape checks catch arms that differ in their joints and nothing catches the rest.
        A ``robot_type`` LeRobot shares between arms (:data:`SHARED_ROBOT_TYPES`: the
        ``so_follower`` that ``lerobot-record`` writes for an SO-101) is read as the built-in arm
        it maps to, with a warning naming the assumption; the caller then checks the dataset's
        joint names against that arm's convention (:meth:`set_dataset_feature_metadata`).
        """
        target = robot_for_dataset_type(robot_type)
        shared = target is None and robot_type in SHARED_ROBOT_TYPES
        if shared:
            target = robot_for_dataset_type(SHARED_ROBOT_TYPES[robot_type])
        if target is None or target == self.robot:
            return None
        if not self._robot_left_unset:
            logger.warning(
                "KADP: the dataset was recorded on %r (robot_type %r) but the policy is set for %r", target,
                robot_type, self.robot,
            )
            return None
        if shared:
            logger.warning(
                "KADP: the dataset's robot_type %r names more than one arm in LeRobot; reading it as %r, the "
                "built-in arm %r (another arm: describe it in a file and pass --policy.robot_file=PATH)",
                robot_type, SHARED_ROBOT_TYPES[robot_type], target,
            )
        self.robot = target
        for name in self._robot_settings_left_unset:
            setattr(self, name, None)
        self.__post_init__()
        return target

    def remember_training_data(self, dataset_meta: Any) -> None:
        """Record the training dataset's task descriptions, robot type and, when no control rate
        was set, its fps as the rate commands are sent at (saved in config.json).

        ``dataset_meta`` is LeRobot's ``LeRobotDatasetMetadata`` (``tasks``: a table indexed by
        the task descriptions; ``robot_type``). A dataset of more than
        :data:`MAX_RECORDED_TASKS` tasks is a language-conditioned one, whose tasks no
        deployment check could judge: they are left unrecorded (None, not checked).
        """
        self.trained_tasks = _task_descriptions(getattr(dataset_meta, "tasks", None))
        fps = getattr(dataset_meta, "fps", None)
        if self.control_fps is None and fps:
            self.control_fps = float(fps)
        robot_type = getattr(dataset_meta, "robot_type", None)
        self.trained_robot_type = str(robot_type) if robot_type else None

    def set_dataset_feature_metadata(self, features: dict[str, dict]) -> None:
        """Check a dataset's feature names against the arm's convention (LeRobot calls this in training).

        An arm with a :class:`~lerobot_kadp.kinematics.convention.JointConvention` (the
        SO-101: ``shoulder_pan.pos`` ... in degrees, ``gripper.pos`` 0-100) reads datasets
        in that convention; a dataset whose ``observation.state`` or ``action`` names other
        joints, or the same in another order, would be converted wrongly, so it is refused.
        """
        convention = get_description(self.robot).convention
        if convention is None:
            return
        for key, expected in ((OBS_STATE, convention.state_names), (ACTION, convention.action_names)):
            names = (features.get(key) or {}).get("names")
            if isinstance(names, dict):  # LeRobot also writes {"motors": [...]}
                names = next(iter(names.values()), None)
            if names is not None and list(names) != list(expected):
                raise SettingError(
                    f"Dataset feature '{key}' names {list(names)}, but robot {self.robot!r} expects "
                    f"{list(expected)}, in this order (the names of its joint convention)"
                )

    def max_joint_step(self, velocity_limits) -> list[float]:
        """Largest joint change per command (rad): speed limit times one control period."""
        return [float(v) / self.command_rate for v in velocity_limits]

    @property
    def command_rate(self) -> float:
        """Commands per second: ``control_fps``, or :data:`DEFAULT_CONTROL_FPS` while it is unset."""
        return DEFAULT_CONTROL_FPS if self.control_fps is None else float(self.control_fps)

    @property
    def num_joints(self) -> int:
        return len(get_description(self.robot).joint_names)

    def get_optimizer_preset(self) -> KADPAdamWConfig:
        """The paper's AdamW, run by PyTorch's fused kernel where the device has one."""
        return KADPAdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    def validate_features(self) -> None:
        """Reject datasets / envs KADP cannot read, naming the key and the shape expected.

        KADP needs joint-space proprioception (``observation.state``: the arm's joints
        plus the gripper opening), joint-target actions (joints plus gripper command) and
        what ``observation`` asks for: a point cloud (``observation.pointcloud``: (P, 3) in
        the robot base frame) and / or RGB cameras (``observation.images.<name>``: (3, H, W)).
        """
        expected = self.num_joints + 1
        inputs = self.input_features or {}
        if OBS_STATE not in inputs:
            raise ValueError(
                f"KADP needs '{OBS_STATE}' ({self.num_joints} joints of {self.robot!r} + gripper opening = "
                f"{expected} values) among the input features; got {sorted(inputs)}"
            )
        state_shape = tuple(inputs[OBS_STATE].shape)
        if state_shape != (expected,):
            raise ValueError(
                f"'{OBS_STATE}' must have shape ({expected},) ({self.num_joints} joints of {self.robot!r} "
                f"+ gripper opening), got {state_shape}"
            )
        uses_cloud, camera_keys = self._observation_sources(inputs)
        if uses_cloud:
            cloud_shape = tuple(inputs[POINTCLOUD_KEY].shape)
            if len(cloud_shape) != 2 or cloud_shape[1] != 3:
                raise ValueError(f"'{POINTCLOUD_KEY}' must have shape (num_points, 3), got {cloud_shape}")
        if camera_keys:
            self.camera_encoder_settings()  # the frame geometry fits the crop (ValueError names both)
        elif self.optimizer_lr_backbone is not None:
            raise ValueError(
                f"optimizer_lr_backbone={self.optimizer_lr_backbone:g} sets the camera trunks' learning rate, but this "
                f"policy reads no camera; leave it unset (input features: {sorted(inputs)})"
            )
        elif self.image_camera_dropout:
            raise ValueError(
                f"image_camera_dropout={self.image_camera_dropout:g} drops camera tokens in training, but this "
                f"policy reads no camera; leave it at 0 (input features: {sorted(inputs)})"
            )
        outputs = self.output_features or {}
        if ACTION in outputs and tuple(outputs[ACTION].shape) != (expected,):
            raise ValueError(
                f"'{ACTION}' must have shape ({expected},) ({self.num_joints} joint targets + gripper "
                f"command), got {tuple(outputs[ACTION].shape)}"
            )

    # ------------------------------------------------------------------ observation
    @staticmethod
    def _rgb_cameras(inputs: dict[str, PolicyFeature]) -> dict[str, str]:
        """{camera name: feature key} of the RGB image features (channels first, 3 channels), in feature order."""
        return {
            key[len(CAMERA_PREFIX):]: key for key, feature in inputs.items()
            if key.startswith(CAMERA_PREFIX) and feature.type is FeatureType.VISUAL
            and len(feature.shape) == 3 and feature.shape[0] == RGB_CHANNELS
        }

    def _observation_sources(self, inputs: dict[str, PolicyFeature]) -> tuple[bool, tuple[str, ...]]:
        """(whether the point cloud is read, the camera keys read in token order) for these input features.

        Raises:
            ValueError: a named camera the features lack, or an ``observation`` they cannot
                give; the message names what was asked for and what the features hold.
        """
        has_cloud = POINTCLOUD_KEY in inputs
        available = self._rgb_cameras(inputs)
        has_features = f"the dataset's input features are {sorted(inputs)}"
        if self.cameras is not None:
            unknown = [name for name in self.cameras if name not in available]
            if unknown:
                other_images = sorted(set(k for k in inputs if k.startswith(CAMERA_PREFIX)) - set(available.values()))
                raise ValueError(
                    f"cameras {unknown} are not RGB cameras of the dataset: expected "
                    f"{[CAMERA_PREFIX + name for name in unknown]} with shape (3, H, W); its RGB cameras are "
                    f"{list(available)}" + (f" (not RGB: {other_images})" if other_images else "")
                )
            camera_keys = tuple(available[name] for name in self.cameras)
        else:
            camera_keys = tuple(available.values())
        choice = self.observation
        if choice == "auto":
            if not has_cloud and not camera_keys:
                raise ValueError(
                    f"KADP needs '{POINTCLOUD_KEY}' ((num_points, 3) in the robot base frame) or at least one RGB "
                    f"camera '{CAMERA_PREFIX}<name>' ((3, H, W)) among the input features; {has_features}"
                )
            return has_cloud, camera_keys
        if choice in ("pointcloud", "both") and not has_cloud:
            raise ValueError(
                f"observation={choice!r} needs '{POINTCLOUD_KEY}' ((num_points, 3) in the robot base frame) among the "
                f"input features; {has_features}" + (" (pass --policy.observation=cameras)" if camera_keys else "")
            )
        if choice in CAMERA_OBSERVATIONS and not camera_keys:
            raise ValueError(
                f"observation={choice!r} needs at least one RGB camera '{CAMERA_PREFIX}<name>' ((3, H, W)) among "
                f"the input features; {has_features}" + (" (pass --policy.observation=pointcloud)" if has_cloud else "")
            )
        return choice != "cameras", (() if choice == "pointcloud" else camera_keys)

    @property
    def uses_pointcloud(self) -> bool:
        """Whether the policy reads the point cloud (True until input features are set)."""
        if not self.input_features:
            return True
        return self._observation_sources(self.input_features)[0]

    @property
    def camera_keys(self) -> tuple[str, ...]:
        """The camera features the policy reads, in token order (none until input features are set)."""
        if not self.input_features:
            return ()
        return self._observation_sources(self.input_features)[1]

    @property
    def camera_dropout(self) -> float:
        """The camera dropout training applies: ``image_camera_dropout`` when set, else
        ``DEFAULT_CAMERA_DROPOUT`` for a policy reading two or more cameras and 0 otherwise."""
        if self.image_camera_dropout is not None:
            return self.image_camera_dropout
        return DEFAULT_CAMERA_DROPOUT if len(self.camera_keys) >= 2 else 0.0

    def crop_shape_for(self, resized: tuple[int, int]) -> tuple[int, int] | None:
        """The crop (height, width) of a frame of ``resized`` size: ``image_crop_shape``, else
        ``image_crop_ratio`` of it (None for a ratio of 1: no crop)."""
        if self.image_crop_shape is not None:
            return tuple(self.image_crop_shape)
        if self.image_crop_ratio >= 1.0:
            return None
        return (max(int(resized[0] * self.image_crop_ratio), 1), max(int(resized[1] * self.image_crop_ratio), 1))

    def camera_encoder_settings(self) -> tuple[ImageEncoderSettings, ...]:
        """The encoder settings of each camera read, in :attr:`camera_keys` order.

        Raises:
            ValueError: a crop larger than a camera's (resized) frame, or a shared encoder
                over cameras whose frames differ in size (naming the sizes).
        """
        inputs = self.input_features or {}
        settings = []
        for key in self.camera_keys:
            shape = tuple(int(v) for v in inputs[key].shape)
            resized = self.image_resize_shape or shape[1:]
            crop = self.crop_shape_for(resized)
            if crop is not None and (crop[0] > resized[0] or crop[1] > resized[1]):
                raise ValueError(
                    f"image_crop_shape {crop} must fit in the frames of '{key}' ((height, width) = {tuple(resized)}"
                    f"{' after image_resize_shape' if self.image_resize_shape else ''})"
                )
            settings.append(ImageEncoderSettings(
                image_shape=shape, resize_shape=self.image_resize_shape, crop_shape=crop,
                random_crop=self.image_crop_is_random, group_norm=self.image_use_group_norm,
                keypoints=self.image_keypoints, trunk_stages=self.image_trunk_stages, tokens=self.image_tokens,
            ))
        if self.image_shared_encoder and len({s.image_shape for s in settings}) > 1:
            shapes = {key: s.image_shape for key, s in zip(self.camera_keys, settings)}
            raise ValueError(
                f"one image encoder shared by the cameras needs frames of one shape, got {shapes}; "
                f"pass --policy.image_shared_encoder=false for one encoder per camera"
            )
        return tuple(settings)

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1 - self.n_obs_steps + self.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None
