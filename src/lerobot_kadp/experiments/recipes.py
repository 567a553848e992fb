"""Per-task training recipes, the paper's variants, and the paper's real-robot figures.

One place for what ``kadp-quickstart --task <Task>`` trains by default and for what the
comparison harness (``kadp-experiment``) runs, so that one command reproduces each cell.
The recipes are sized for 2 CPU cores (at most an hour of training per run); each one's
docstring line says where its figures come from (``docs/results/``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from gym_kadp.scene import WRIST_CAMERA


@dataclass(frozen=True)
class TaskRecipe:
    """How one task's demonstrations are recorded and its policy trained and evaluated.

    Attributes:
        episodes: expert demonstrations (seeds from 0 on; evaluation seeds start at 1000).
        steps: lerobot-train steps (batch ``batch_size``).
        learning_rate: peak of the cosine schedule.
        num_points: points per recorded and observed point cloud.
        batch_size: training batch.
        eval_episodes: lerobot-eval episodes (seeds 1000 on, which no demonstration used).
        placement: PickCube's placement protocol (``demo5`` / ``demo13`` record the paper's
            5 or 13 positions and evaluation uses its 25-position grid ``eval25``).
        object_point_share: the cloud's share on the manipulated objects, for recording,
            training and evaluation alike (None: the task's default).
        workspace: (low, high) corners of the box whose one map normalises the point cloud
            and the nodes alike (None: the arm's whole reach). A box around the task makes a
            centimetre a larger part of the loss: PutCubeInCabinet's grasp lands 2.8 mm from
            the cube's centre instead of 8-13 mm (``put_cube_in_cabinet_diagnosis.md``, 9).
        inference_steps: DDIM steps per chunk the policy is trained to sample with (None: the
            preset's). The tasks whose published rows were measured at 10 steps and not
            re-measured at the ``cpu`` preset's 3 keep 10, so that the recipe reproduces its row.
        camera_steps, camera_batch_size: the training budget of a policy that reads camera
            frames, in place of ``steps`` and ``batch_size``. A ResNet-18 over two 96 x 96
            cameras costs 1-2 s per step of batch 8 on one CPU core, so 3000 steps of 8 keep such
            a run within 90 minutes there; every camera cell in ``docs/results/`` was trained so.
        fixed_camera: the fixed view the camera variants record beside the wrist camera (see
            :func:`recorded_cameras`): one that sees the task's objects at the start of an
            episode, as a user would mount it. ``front`` unless the scene hides them from it or
            shows them too small to read at 96 x 96.
    """

    episodes: int = 20
    steps: int = 4000
    learning_rate: float = 1e-3
    num_points: int = 256
    batch_size: int = 16
    eval_episodes: int = 50
    placement: str | None = None
    object_point_share: float | None = None
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    inference_steps: int | None = None
    camera_steps: int = 3000
    camera_batch_size: int = 8
    fixed_camera: str = "front"

    def training_budget(self, reads_cameras: bool) -> tuple[int, int]:
        """(steps, batch size) the recipe trains with: its camera budget when the policy reads frames."""
        return (self.camera_steps, self.camera_batch_size) if reads_cameras else (self.steps, self.batch_size)

    def policy_flags(self) -> list[str]:
        """lerobot-train / lerobot-eval policy flags the recipe sets beyond the defaults."""
        flags = [] if self.inference_steps is None else [f"--policy.num_inference_steps={self.inference_steps}"]
        if self.workspace is None:
            return flags
        low, high = (",".join(f"{v:g}" for v in corner) for corner in self.workspace)
        return [*flags, f"--policy.workspace_low=[{low}]", f"--policy.workspace_high=[{high}]"]

    def as_dict(self) -> dict:
        return asdict(self)


PUBLISHED_INFERENCE_STEPS = 10
"""DDIM steps the published rows of the tasks not re-measured at the ``cpu`` preset's 3 were made with."""

RECIPES: dict[str, TaskRecipe] = {
    "PickCube-v0": TaskRecipe(eval_episodes=20),
    "PickCube5-v0": TaskRecipe(episodes=5, placement="demo5", eval_episodes=25, inference_steps=PUBLISHED_INFERENCE_STEPS),
    "PickCube13-v0": TaskRecipe(episodes=13, placement="demo13", eval_episodes=25,
                                inference_steps=PUBLISHED_INFERENCE_STEPS),
    "PushButtonElbow-v0": TaskRecipe(),
    "OpenDoor-v0": TaskRecipe(inference_steps=PUBLISHED_INFERENCE_STEPS),
    # The cabinet hides the cube from the front camera and the overview shows it small: the
    # task's workspace camera sees the cube and the opening from nearer.
    "PutCubeInCabinet-v0": TaskRecipe(steps=6000, workspace=((0.2, -0.35, -0.1), (0.9, 0.35, 0.6)),
                                      inference_steps=PUBLISHED_INFERENCE_STEPS, fixed_camera="workspace"),
    "KitchenMicrowave-v0": TaskRecipe(inference_steps=PUBLISHED_INFERENCE_STEPS),
    "KitchenHingeCabinet-v0": TaskRecipe(inference_steps=PUBLISHED_INFERENCE_STEPS),
    "KitchenSlideCabinet-v0": TaskRecipe(inference_steps=PUBLISHED_INFERENCE_STEPS),
    # The SO-101's front camera shows the cube a few pixels wide: the workspace camera frames
    # the table the arm reaches.
    "SO101PickCube-v0": TaskRecipe(fixed_camera="workspace"),
    "SO101PushButtonElbow-v0": TaskRecipe(fixed_camera="workspace"),
}
"""Recipe per experiment task. ``PickCube5-v0`` / ``PickCube13-v0`` are PickCube-v0 under the
paper's 5- and 13-demonstration protocols (see :func:`env_task`)."""


def env_task(task: str) -> str:
    """The gym_kadp task an experiment task runs on (the PickCube protocols are PickCube-v0)."""
    return "PickCube-v0" if task.startswith("PickCube") else task


def recipe_for(task: str) -> TaskRecipe:
    """The recipe of ``task``; ValueError lists the tasks that have one."""
    if task not in RECIPES:
        raise ValueError(f"no recipe for task {task!r}; recipes exist for {sorted(RECIPES)}")
    return RECIPES[task]


FIXED_CAMERA_FIELD = "{fixed_camera}"
"""Placeholder in a variant's flags for the task's :attr:`TaskRecipe.fixed_camera`
(:func:`variant_flags` fills it in)."""

_LEROBOT_DIFFUSION = ("--policy.type=diffusion", "--policy.down_dims=[64,128,256]")

VARIANTS: dict[str, tuple[str, ...]] = {
    "KADP": (),
    "DP3-Joint": ("--policy.action_space=joint",),
    "DP3-EE": ("--policy.action_space=ee",),
    "DP3-ERJ": ("--policy.action_space=erj",),
    "KADP w/o KC": ("--policy.kinematic_constraints=false",),
    "KADP node5": ("--policy.nodes=node5",),
    "KADP node3": ("--policy.nodes=node3",),
    "KADP-RGB": ("--policy.observation=cameras", "--policy.image_camera_dropout=0"),
    "KADP-RGB-Front": ("--policy.observation=cameras", f"--policy.cameras=[{FIXED_CAMERA_FIELD}]"),
    "KADP-RGB-Dropout": ("--policy.observation=cameras", "--policy.image_camera_dropout=0.5"),
    "KADP-RGB-Front-StateDropout": ("--policy.observation=cameras", f"--policy.cameras=[{FIXED_CAMERA_FIELD}]",
                                    "--policy.state_dropout=0.5"),
    "Joint-RGB": ("--policy.action_space=joint", "--policy.observation=cameras", "--policy.image_camera_dropout=0"),
    "Joint-RGB-Front": ("--policy.action_space=joint", "--policy.observation=cameras",
                        f"--policy.cameras=[{FIXED_CAMERA_FIELD}]"),
    "LeRobot-ACT": ("--policy.type=act", "--policy.chunk_size=20", "--policy.n_action_steps=10"),
    "LeRobot-Diffusion": _LEROBOT_DIFFUSION,
    "LeRobot-Diffusion-16-8": (*_LEROBOT_DIFFUSION, "--policy.horizon=16", "--policy.n_action_steps=8"),
}
"""The paper's method, its baselines and its ablations, KADP and the joint baseline on cameras
alone (``KADP-RGB`` and ``Joint-RGB``: both recorded cameras, without camera dropout, as their
cells were trained before a two-camera policy dropped cameras by default; ``KADP-RGB-Front``:
KADP reading the fixed camera of the two recorded, the front one but where the recipe names
another; ``KADP-RGB-Dropout``: both cameras, each hidden from half the training samples, the
default of a two-camera policy; ``KADP-RGB-Front-StateDropout``: the fixed camera, the arm state
hidden from half the training samples; ``Joint-RGB-Front``: the joint baseline on the fixed camera),
and LeRobot's own ``act`` and ``diffusion``, as lerobot-train policy flags.

LeRobot's policies keep their published defaults except where they do not fit these tasks or
machines: ACT predicts 20 steps (2 s at 10 Hz, as its 100 steps are 2 s at ALOHA's 50 Hz) and
executes 10; Diffusion's U-Net is (64, 128, 256), the size of KADP's ``cpu`` preset, since its
default (512, 1024, 2048; 278 M parameters) takes 11 s per step on one CPU thread; it keeps
LeRobot 0.6's chunk (64 predicted steps, 32 executed); ``LeRobot-Diffusion-16-8`` has the
original Diffusion Policy's chunk for 10 Hz tasks instead (16 predicted, 8 executed). Both vision
backbones start from random weights (none can be downloaded here)."""

def recorded_cameras(task: str) -> tuple[str, str]:
    """The cameras the camera variants record and read on ``task``: its recipe's fixed view and
    the one on the hand, as LeRobot users mount them (96 x 96 pixels each)."""
    return (recipe_for(task).fixed_camera, WRIST_CAMERA)


def variant_flags(variant: str, task: str) -> list[str]:
    """The lerobot-train policy flags of ``variant`` on ``task`` (its fixed camera filled in)."""
    fixed_camera = recipe_for(task).fixed_camera
    return [flag.replace(FIXED_CAMERA_FIELD, fixed_camera) for flag in VARIANTS[variant]]

CAMERA_VARIANTS = frozenset({"KADP-RGB", "KADP-RGB-Front", "KADP-RGB-Dropout", "KADP-RGB-Front-StateDropout", "Joint-RGB", "Joint-RGB-Front", "LeRobot-ACT", "LeRobot-Diffusion", "LeRobot-Diffusion-16-8"})
"""Variants trained on demonstrations recorded with :func:`recorded_cameras` (and the cloud, the same
episodes as the point-cloud variants'); their cells share ``<task>/data_cameras``."""

PAPER_REAL_ROBOT: dict[str, dict[str, tuple[int, int]]] = {
    "PickCube5-v0": {"DP3-EE": (13, 25), "DP3-Joint": (6, 25), "KADP": (15, 25)},
    "PickCube13-v0": {"DP3-EE": (19, 25), "DP3-Joint": (10, 25), "KADP": (22, 25)},
    "OpenDoor-v0": {"DP3-EE": (8, 10), "DP3-Joint": (6, 10), "KADP": (8, 10)},
    "PutCubeInCabinet-v0": {"DP3-EE": (1, 10), "DP3-Joint": (7, 10), "KADP": (9, 10)},
    "PushButtonElbow-v0": {"DP3-EE": (0, 10), "DP3-Joint": (10, 10), "KADP": (10, 10)},
}
"""The paper's Table II (real Franka Panda): successes / trials per task and method."""


def variant_slug(variant: str) -> str:
    """A folder-safe name: ``KADP w/o KC`` -> ``kadp_wo_kc``."""
    return variant.lower().replace("w/o", "wo").replace(" ", "_").replace("-", "_").replace("/", "")
