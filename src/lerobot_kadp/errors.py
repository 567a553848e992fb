"""The error a bad configuration value raises.

LeRobot's CLIs parse ``--policy.*`` and ``--env.*`` with draccus, which catches a
``ValueError`` or ``TypeError`` raised while a config is built and replaces it with
"Couldn't instantiate class KADPConfig using the given arguments", dropping the message
that names the field and its choices. :class:`SettingError` is neither, so draccus shows
its message as it is.
"""

from __future__ import annotations


class SettingError(Exception):
    """A config field holds a value it cannot take; the message names the field and what it accepts."""
