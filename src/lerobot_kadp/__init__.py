"""lerobot-kadp: the Kinematics-Aware Diffusion Policy (KADP) as a LeRobot plugin.

Importing this package registers the ``kadp`` policy type and the ``kadp`` env type with
LeRobot's config registries, which is all LeRobot's plugin discovery needs.
"""

import os

# Headless rendering (eval videos) needs EGL; it must be chosen before MuJoCo is imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from lerobot_kadp.configuration_kadp import KADPConfig  # noqa: E402
from lerobot_kadp.env_config import KADPEnvConfig  # noqa: E402
from lerobot_kadp import processor_kadp  # noqa: E402,F401  (registers the output safety step)

__version__ = "0.1.0"

__all__ = ["KADPConfig", "KADPEnvConfig", "__version__"]
