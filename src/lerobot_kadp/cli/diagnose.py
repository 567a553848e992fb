"""``kadp-diagnose <probe> ...``: the project's diagnostic probes (``--help`` after a probe's name for its options).

    kadp-diagnose closed-loop CHECKPOINT --task OpenDoor-v0 --seeds 1000-1009
    kadp-diagnose compare-ik-solvers CHECKPOINT --task PutCubeInCabinet-v0 --seeds 1000-1001
    kadp-diagnose demo-fit DATA_ROOT CHECKPOINT [CHECKPOINT ...] --samples 160
    kadp-diagnose drift DATA_ROOT CHECKPOINT [CHECKPOINT ...] --seeds 0-4
    kadp-diagnose grasp-tolerance --task SO101PickCube-v0 --seeds 1000-1019 --offsets 0,0 8,0 0,5
    kadp-diagnose input-swap DATA_ROOT CHECKPOINT [CHECKPOINT ...] --pairs 2-17,3-10 --steps 5,15,25
    kadp-diagnose open-loop DATA_ROOT CHECKPOINT [CHECKPOINT ...] --episodes 0-4
    kadp-diagnose pose-space-round-trip DATA_ROOT --task PutCubeInCabinet-v0 --action-space ee
    kadp-diagnose push-button-phase-error CHECKPOINT DATA_ROOT --episodes 5
"""

from __future__ import annotations

import importlib
import sys

PROBES: dict[str, tuple[str, str]] = {
    "closed-loop": ("closed_loop", "where a checkpoint's grasp lands and whether it keeps hold"),
    "compare-ik-solvers": ("compare_ik_solvers", "batched warm-started IK vs mink one target at a time"),
    "demo-fit": ("demo_fit", "KADP checkpoints' training loss on the same recorded frames and noise"),
    "drift": ("drift", "how far checkpoints' closed-loop episodes stray from the expert's path"),
    "grasp-tolerance": ("grasp_tolerance", "how far off a cube task's expert may grasp before the pick fails"),
    "input-swap": ("input_swap", "which input (arm state, each camera, the cloud) decides checkpoints' actions"),
    "open-loop": ("open_loop", "checkpoints' actions along their demonstrations, recorded vs rendered frames"),
    "pose-space-round-trip": ("pose_space_round_trip", "demonstrations replayed through DP3-EE / DP3-ERJ's IK"),
    "push-button-phase-error": ("push_button_phase_error", "where a PushButtonElbow policy departs from its demos"),
}
"""Probe name -> (module in :mod:`lerobot_kadp.diagnostics`, what it tells)."""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in PROBES:
        listing = "\n".join(f"  {name:<26} {what}" for name, (_, what) in PROBES.items())
        stream = sys.stdout if argv and argv[0] in ("-h", "--help") else sys.stderr
        if argv and argv[0] not in ("-h", "--help"):
            print(f"kadp-diagnose: error: unknown probe {argv[0]!r}", file=stream)
        print(f"usage: kadp-diagnose <probe> [options]\n\nprobes:\n{listing}", file=stream)
        return 0 if stream is sys.stdout else 2
    name, rest = argv[0], argv[1:]
    module = importlib.import_module(f"lerobot_kadp.diagnostics.{PROBES[name][0]}")
    sys.argv = [f"kadp-diagnose {name}", *rest]  # argparse's usage line names the probe
    module.main(rest)
    return 0


if __name__ == "__main__":
    sys.exit(main())
