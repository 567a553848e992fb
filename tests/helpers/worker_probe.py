"""A DataLoader collate function that reports, from inside a worker, how its dataset copy reads.

Kept apart from the test modules on purpose: a spawned worker imports this module to unpickle
the function, and it must not import ``lerobot_policy_kadp`` (which would install the
in-memory reading by itself and hide whether the dataset's unpickling did).
"""

from __future__ import annotations

import sys

import torch
from torch.utils.data import default_collate, get_worker_info

from lerobot_kadp.data.lerobot06_in_memory_patch import reads_from_memory


def collate_reporting_the_worker(samples: list[dict]) -> dict:
    """The default batch, plus whether the worker's dataset read from memory and whether the plugin was imported."""
    dataset = get_worker_info().dataset
    return {
        "batch": default_collate(samples),
        "reads_from_memory": torch.tensor(reads_from_memory(dataset._ensure_reader())),
        "plugin_imported": torch.tensor("lerobot_policy_kadp" in sys.modules),
    }
