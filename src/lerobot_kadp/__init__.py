"""lerobot-kadp: the Kinematics-Aware Diffusion Policy (KADP) as a LeRobot plugin.

Importing this package registers the ``kadp`` policy type with LeRobot's config
registry, which is all LeRobot's plugin discovery needs.
"""

from lerobot_kadp.configuration_kadp import KADPConfig

__version__ = "0.1.0"

__all__ = ["KADPConfig", "__version__"]
