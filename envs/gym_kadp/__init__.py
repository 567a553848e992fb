"""gym_kadp: whole-arm MuJoCo Panda tasks with point-cloud observations.

Importing the package registers ``gym_kadp/<Task>-v0`` with gymnasium.
"""

from __future__ import annotations

import os

# Headless rendering needs EGL; it must be chosen before MuJoCo is imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from gymnasium.envs.registration import register, registry

TASKS: dict[str, tuple[str, int]] = {
    "PickCube-v0": ("gym_kadp.tasks.pick_cube:PickCubeEnv", 100),
    "OpenDoor-v0": ("gym_kadp.tasks.open_door:OpenDoorEnv", 150),
    "PutCubeInCabinet-v0": ("gym_kadp.tasks.cabinet:PutCubeInCabinetEnv", 200),
    "PushButtonElbow-v0": ("gym_kadp.tasks.button_elbow:PushButtonElbowEnv", 120),
    "KitchenMicrowave-v0": ("gym_kadp.tasks.kitchen:KitchenMicrowaveEnv", 200),
    "KitchenHingeCabinet-v0": ("gym_kadp.tasks.kitchen:KitchenHingeCabinetEnv", 200),
    "KitchenSlideCabinet-v0": ("gym_kadp.tasks.kitchen:KitchenSlideCabinetEnv", 200),
    "SO101PickCube-v0": ("gym_kadp.tasks.so101_pick_cube:SO101PickCubeEnv", 80),
    "SO101PushButtonElbow-v0": ("gym_kadp.tasks.so101_push_button_elbow:SO101PushButtonElbowEnv", 60),
}
"""Task name -> (entry point, step limit at 10 Hz)."""

TASK_ROBOTS: dict[str, str] = {
    "SO101PickCube-v0": "so101",
    "SO101PushButtonElbow-v0": "so101",
    "KitchenMicrowave-v0": "panda_kitchen",
    "KitchenHingeCabinet-v0": "panda_kitchen",
    "KitchenSlideCabinet-v0": "panda_kitchen",
}
"""The robot description of each task that is not the plain Panda (the kitchen's Panda has
FrankaKitchen's tighter joint-6 bound)."""


def task_robot(task: str) -> str:
    """The registered robot description ``task`` runs (``panda`` unless :data:`TASK_ROBOTS` says otherwise)."""
    return TASK_ROBOTS.get(task, "panda")


def _register_all() -> None:
    for task, (entry_point, max_steps) in TASKS.items():
        env_id = f"gym_kadp/{task}"
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)


_register_all()
