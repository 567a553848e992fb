"""Which scripted expert solves which task; imported lazily so one broken task cannot
stop the others from recording."""

from __future__ import annotations

import importlib

from gym_kadp.experts.base import ScriptedExpert

EXPERTS: dict[str, str] = {
    "PickCube-v0": "gym_kadp.experts.pick_cube:PickCubeExpert",
    "OpenDoor-v0": "gym_kadp.experts.open_door:OpenDoorExpert",
    "PutCubeInCabinet-v0": "gym_kadp.experts.cabinet:PutCubeInCabinetExpert",
    "PushButtonElbow-v0": "gym_kadp.experts.button_elbow:PushButtonElbowExpert",
    "KitchenMicrowave-v0": "gym_kadp.experts.kitchen:KitchenMicrowaveExpert",
    "KitchenHingeCabinet-v0": "gym_kadp.experts.kitchen:KitchenHingeCabinetExpert",
    "KitchenSlideCabinet-v0": "gym_kadp.experts.kitchen:KitchenSlideCabinetExpert",
    "SO101PickCube-v0": "gym_kadp.experts.so101_pick_cube:SO101PickCubeExpert",
    "SO101PushButtonElbow-v0": "gym_kadp.experts.so101_push_button_elbow:SO101PushButtonElbowExpert",
}


def make_expert(task: str) -> ScriptedExpert:
    """A fresh expert for ``task``; ValueError lists the tasks that have one."""
    if task not in EXPERTS:
        raise ValueError(f"No scripted expert for task {task!r}; experts exist for {sorted(EXPERTS)}")
    module_name, class_name = EXPERTS[task].split(":")
    return getattr(importlib.import_module(module_name), class_name)()
