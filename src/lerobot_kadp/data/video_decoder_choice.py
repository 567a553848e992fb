"""Say LeRobot's video decoder choice once per process, not with ~20 tracebacks (LeRobot 0.6).

Why this exists: LeRobot 0.6 picks its video decoder in
``lerobot.utils.import_utils.get_safe_default_video_backend``, which tries to import torchcodec
on every call (each dataset config and each dataset makes one). Where torchcodec is installed
but FFmpeg's shared libraries are not, every try fails after loading FFmpeg 8, 7, 6, 5 and 4 in
turn, and LeRobot logs the five tracebacks in one warning each time before it falls back to
PyAV: about 20 tracebacks at every ``lerobot-train`` start, for a choice that cannot change
within the process. The tries themselves are cheap (about 10 ms each).

What it does: :func:`install` (called when LeRobot's plugin discovery imports
``lerobot_policy_kadp``) adds a logging filter to LeRobot's selection logger. The first
fallback warning is reworded to one line (the cause's first sentence and the decoder used,
PyAV); the repeats are dropped; other records pass. LeRobot's selection runs unchanged, so the
decoder is the one it picks (PyAV here, torchcodec where it loads, which logs nothing), and an
explicit ``--dataset.video_backend`` works as before. Nothing of torchcodec or of LeRobot is
patched: hiding torchcodec from imports would also hide it from Hugging Face ``datasets``,
whose torch formatter imports ``torchcodec.decoders`` whenever ``torchcodec`` is in
``sys.modules``.
"""

from __future__ import annotations

import logging

SELECTION_LOGGER = "lerobot.utils.import_utils"
"""The logger of LeRobot's ``get_safe_default_video_backend``."""

FALLBACK_MARKER = "falling back to 'pyav'"
"""Lower-case text common to LeRobot 0.6's two fallback warnings (installed but unloadable, not installed)."""

UNLOADABLE_MARKER = "cannot be loaded"
"""Lower-case text of LeRobot's warning for a torchcodec that is installed but does not load."""


def decoder_notice(lerobot_message: str) -> str:
    """The one line that replaces LeRobot's fallback warning ``lerobot_message``."""
    if UNLOADABLE_MARKER in lerobot_message.lower():
        cause = (lerobot_message.strip().splitlines() or [""])[0].split(". ")[0].rstrip(".:")
        return (
            f"Video frames are decoded with PyAV: torchcodec is installed but cannot load here ({cause}; it needs "
            "FFmpeg's shared libraries, versions 4-8). Said once per process by lerobot_kadp."
        )
    return "Video frames are decoded with PyAV: torchcodec is not installed here. Said once per process by lerobot_kadp."


class OneDecoderNotice(logging.Filter):
    """Lets LeRobot's first "falling back to 'pyav'" record through as :func:`decoder_notice`, drops the rest."""

    def __init__(self) -> None:
        super().__init__()
        self.said = False

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if FALLBACK_MARKER not in message.lower():
            return True
        if self.said:
            return False
        self.said = True
        record.msg, record.args, record.exc_info, record.exc_text = decoder_notice(message), None, None, None
        return True


def install() -> OneDecoderNotice:
    """Add :class:`OneDecoderNotice` to LeRobot's selection logger (once per process); returns it."""
    selection_logger = logging.getLogger(SELECTION_LOGGER)
    for existing in selection_logger.filters:
        if isinstance(existing, OneDecoderNotice):
            return existing
    notice = OneDecoderNotice()
    selection_logger.addFilter(notice)
    return notice
