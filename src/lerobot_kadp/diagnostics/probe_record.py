"""The JSON record a probe writes with ``--output``: its command line, the project's commit, its figures."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def write_probe_record(output: Path, probe: str, argv: list[str] | None, fields: dict[str, Any]) -> None:
    """Write ``{"command", "commit", **fields}`` to ``output`` atomically (its folder made if missing).

    ``probe`` is the probe's name (``demo-fit``), ``argv`` the arguments its ``main`` was given
    (None: the process's own), so that the command reads as a user would type it.
    """
    from lerobot_kadp.data.safe_files import write_text_atomically
    from lerobot_kadp.experiments.grid import project_commit

    arguments = argv if argv is not None else sys.argv[1:]
    record = {"command": " ".join([f"kadp-diagnose {probe}", *arguments]), "commit": project_commit(), **fields}
    output.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomically(output, json.dumps(record, indent=2))
