"""Discovery entry point for LeRobot.

LeRobot's ``register_third_party_plugins()`` imports every installed distribution whose
name starts with ``lerobot_policy_`` by that exact name. This module exists only so that
the import finds something; it imports :mod:`lerobot_kadp`, which registers the ``kadp``
policy type with LeRobot's config registry.
"""

import lerobot_kadp  # noqa: F401  (imported for its registration side effect)
