"""The KADP policy: LeRobot's three files (configuration, modeling, processor) and what they use.

LeRobot finds the policy class and its processors by naming convention from the config's
module, so ``configuration_kadp``, ``modeling_kadp`` and ``processor_kadp`` sit side by side
here. The networks are in :mod:`lerobot_kadp.policy.networks`.
"""
