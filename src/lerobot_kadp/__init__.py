"""lerobot-kadp: the Kinematics-Aware Diffusion Policy (KADP) as a LeRobot plugin.

Importing this package loads nothing heavy: the kinematics core
(:mod:`lerobot_kadp.kinematics`) and the task suite (``gym_kadp``) work without LeRobot.
The ``kadp`` policy and env types are registered with LeRobot by the discovery module
:mod:`lerobot_policy_kadp` (LeRobot's CLIs import it) and by the modules LeRobot's
factory imports by name (``configuration_kadp``, ``modeling_kadp``, ``processor_kadp``).
"""

import os

from lerobot_kadp.data.video_decoder_choice import install as _say_video_decoder_once

# Headless rendering (eval videos) needs EGL; it must be chosen before MuJoCo is imported.
os.environ.setdefault("MUJOCO_GL", "egl")

# LeRobot's video decoder choice is said once per process, in one line, by every entry point
# of the project (LeRobot's CLIs through the plugin, kadp-* directly); it imports only logging.
_say_video_decoder_once()

__version__ = "0.1.0"

__all__ = ["__version__"]
