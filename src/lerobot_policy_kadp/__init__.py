"""Discovery entry point for LeRobot.

LeRobot's ``register_third_party_plugins()`` imports every installed distribution whose
name starts with ``lerobot_policy_`` by that exact name. Importing this module registers
the ``kadp`` policy type, the ``kadp`` env type, the ``kadp_sim`` robot type, the
``kadp_expert`` teleoperator type and KADP's processor steps with LeRobot's registries;
:mod:`lerobot_kadp` itself stays free of LeRobot, so its kinematics core and ``gym_kadp``
can be used without it.

It also lets small tabular datasets (KADP's point-cloud recordings) be read from memory in
lerobot-train: see :mod:`lerobot_kadp.data.lerobot06_in_memory_patch` for why and for the safeguards;
and, by importing :mod:`lerobot_kadp`, it says LeRobot's video decoder choice once per process
(PyAV where torchcodec cannot load), in one line instead of LeRobot's repeated tracebacks: see
:mod:`lerobot_kadp.data.video_decoder_choice`.
"""

from lerobot_kadp.policy import processor_kadp  # noqa: F401  (registers the processor steps)
from lerobot_kadp.policy import depth_pointcloud  # noqa: F401  (registers kadp_depth_to_pointcloud)
from lerobot_kadp.robots.kadp_sim import kadp_sim  # noqa: F401  (registers the kadp_sim robot type)
from lerobot_kadp.teleoperators.kadp_expert import kadp_expert  # noqa: F401  (registers the kadp_expert teleoperator type)
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.envs.configs import KADPEnvConfig
from lerobot_kadp.data.lerobot06_in_memory_patch import install as _install_in_memory_reading

_install_in_memory_reading()

__all__ = ["KADPConfig", "KADPEnvConfig"]
