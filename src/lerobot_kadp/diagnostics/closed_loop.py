"""Closed-loop probe of a checkpoint: where its grasp lands and whether it keeps hold.

The smallest experiments behind ``docs/notes/put_cube_in_cabinet_diagnosis.md`` and
``open_door_diagnosis.md``. The policy and its processors are loaded as lerobot-eval loads
them and run on the given seeds; per episode the probe prints

* when the policy first commands the gripper closed, where the gripper site is then and
  where the task's object is (PutCubeInCabinet: the cube at reset; OpenDoor: the handle);
* OpenDoor only: the largest hinge angle and the steps during which both fingers touched
  the handle, so a grasp that slips mid-swing shows;
* the kitchen tasks: the handle's distance from the gripper site at the grasp (the expert
  holds it 30 mm in front of the bar), the largest value the door's joint reached and when,
  the steps the robot touched the kitchen beyond the door, and the steps joint 6 sat on
  FrankaKitchen's bound, so a grasp that misses the bar shows apart from a pull that stalls;
  and, to tell a grip that slips from a pull that goes astray, the steps both fingers touched
  the door, the robot-kitchen contacts by body pair with the first step of each, and how far
  the wrist (link 7) strayed from the expert's own wrist path on the same seed;
* PutCubeInCabinet only: the phase an episode got to (``missed``: the cube never left the
  table; ``lifted``: carried but never inside the cabinet's opening; ``inside``: inside but not
  placed in the back half), the highest the cube rose and where it ended;

and at the end, for PutCubeInCabinet, the slope of grasp position against cube position
per axis (1: the grasp follows the cube; 0: it ignores it). ``--finger-stiffness`` replays
the same checkpoint with another grip (N/m of the finger servos), to tell a grasp that
slips from a pull that goes astray.

    kadp-diagnose closed-loop CHECKPOINT_DIR --task OpenDoor-v0 --seeds 1000-1009
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
import torch

from lerobot_kadp.diagnostics.checkpoint_loading import load_as_lerobot_eval

FINGERS = ("panda0_leftfinger", "panda0_rightfinger")
KITCHEN_TASKS = {"KitchenMicrowave-v0": "microhandle_site", "KitchenHingeCabinet-v0": "hinge_site2",
                 "KitchenSlideCabinet-v0": "slide_site"}
"""The kitchen tasks and the handle site their expert grasps."""


def parse_seeds(text: str) -> list[int]:
    """``1000-1009`` or ``0,3,1002`` -> the seeds; ValueError names the expected forms."""
    try:
        if "-" in text:
            first, last = (int(part) for part in text.split("-"))
            if last < first:
                raise ValueError
            return list(range(first, last + 1))
        return [int(part) for part in text.split(",")]
    except ValueError:
        raise ValueError(f"seeds are 'first-last' (first <= last) or 'a,b,c', e.g. 1000-1019; got {text!r}") from None


def load(checkpoint: str, task: str, num_points: int):
    """Policy and the four processors, exactly as lerobot-eval builds them."""
    from lerobot_kadp.envs.configs import KADPEnvConfig

    return load_as_lerobot_eval(checkpoint, KADPEnvConfig(task=task, num_points=num_points))


WRIST_BODY = "panda0_link7"


def expert_wrist_path(env, task_name: str, seed: int) -> np.ndarray:
    """The wrist positions (world, m) of the task's expert on ``seed``, step by step.

    The expert as the code has it now: compare only checkpoints trained on its demonstrations."""
    from gym_kadp.experts.registry import make_expert

    task = env.unwrapped
    expert = make_expert(task_name)
    observation, _ = env.reset(seed=seed)
    expert.reset(task)
    wrist = task.model.body(WRIST_BODY).id
    path = []
    for _ in range(task.max_episode_steps):
        observation, _, terminated, truncated, _ = env.step(expert.act(observation))
        path.append(task.data.xpos[wrist].copy())
        if terminated or truncated:
            break
    return np.asarray(path)


def robot_scene_contacts(task) -> set[tuple[str, str]]:
    """(robot body, kitchen body) pairs in contact now, the manipulated door excepted."""
    model, data, pairs = task.model, task.data, set()
    for contact in data.contact[: data.ncon]:
        g1, g2 = contact.geom1, contact.geom2
        if task.robot_geom[g1] == task.robot_geom[g2]:
            continue
        robot, other = (g1, g2) if task.robot_geom[g1] else (g2, g1)
        name = model.body(model.geom_bodyid[other]).name
        if name not in task.manipulated_bodies:
            pairs.add((model.body(model.geom_bodyid[robot]).name, name))
    return pairs


def door_held(task) -> bool:
    """Both fingers touch the manipulated door (its handle is part of it)."""
    model, data = task.model, task.data
    touching = set()
    door = {model.body(name).id for name in task.manipulated_bodies}
    for contact in data.contact[: data.ncon]:
        bodies = {int(model.geom_bodyid[contact.geom1]), int(model.geom_bodyid[contact.geom2])}
        if bodies & door:
            touching |= {model.body(b).name for b in bodies}
    return all(finger in touching for finger in FINGERS)


def cabinet_phase(task, success: bool, highest: float, deepest: float) -> str:
    """How far a PutCubeInCabinet episode got: missed / lifted / inside / placed."""
    if success:
        return "placed"
    if deepest >= task.cabinet.front_x:
        return "inside"
    return "lifted" if highest > 0.05 else "missed"


def main(argv: list[str] | None = None) -> None:
    """Run the probe on ``argv``'s checkpoint and seeds, printing one JSON line per episode and a summary.

    One function on purpose: the per-step bookkeeping of the three task families sits side by
    side so that a row's fields can be traced to the step that set them.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", help="a pretrained_model folder")
    parser.add_argument("--task", choices=["PutCubeInCabinet-v0", "OpenDoor-v0", *KITCHEN_TASKS], required=True)
    parser.add_argument("--seeds", default="1000-1009")
    parser.add_argument("--num-points", type=int, default=256)
    parser.add_argument("--finger-stiffness", type=float, default=None)
    parser.add_argument("--object-point-share", type=float, default=None,
                        help="the cloud's share on the object the checkpoint was trained with (default: the task's)")
    args = parser.parse_args(argv)

    import gym_kadp  # noqa: F401
    from lerobot.envs.utils import preprocess_observation

    policy, pre, post, env_pre = load(args.checkpoint, args.task, args.num_points)
    env_kwargs = {} if args.object_point_share is None else {"object_point_share": args.object_point_share}
    env = gym.make(f"gym_kadp/{args.task}", num_points=args.num_points, **env_kwargs)
    task = env.unwrapped
    if args.finger_stiffness is not None:
        task.set_finger_stiffness(args.finger_stiffness)
    site = task.model.site("end_effector").id
    door = args.task == "OpenDoor-v0"
    kitchen = args.task in KITCHEN_TASKS
    rows = []
    for seed in parse_seeds(args.seeds):
        reference = expert_wrist_path(env, args.task, seed) if kitchen else None
        observation, _ = env.reset(seed=seed)
        policy.reset()
        first_contact: dict[tuple[str, str], int] = {}
        held, wrist_off = [], []
        target = task.cube_position.copy() if not (door or kitchen) else None
        row = {"seed": seed, "success": False}
        door_max, door_max_step, bound_steps = -np.inf, 0, 0
        held_steps, largest = [], 0.0
        highest, deepest = 0.0, -np.inf
        for step in range(task.max_episode_steps):
            batch = {k: (v[None] if isinstance(v, np.ndarray) else v) for k, v in observation.items()}
            with torch.no_grad():
                action = post(policy.select_action(pre(env_pre(preprocess_observation(batch))))).numpy()[0]
            if kitchen and "grasp_step" not in row and action[-1] > 0.5 and step > 3:
                handle = task.data.site_xpos[task.model.site(KITCHEN_TASKS[args.task]).id]
                row.update(grasp_step=step,
                           handle_distance_mm=round(float(np.linalg.norm(task.data.site_xpos[site] - handle)) * 1000))
            elif "grasp_step" not in row and action[-1] > 0.5 and step > 3:
                grasp = task.data.site_xpos[site].copy()
                target = task.handle_position.copy() if door else target
                row.update(grasp_step=step, site_mm=np.round(grasp * 1000).tolist(),
                           site_minus_object_mm=np.round((grasp - target) * 1000).tolist())
                if not door:
                    row["cube_mm"] = np.round(target * 1000).tolist()
            observation, _, terminated, truncated, info = env.step(action)
            if kitchen:
                value = float(np.abs(task.task_state).max())
                if value > door_max:
                    door_max, door_max_step = value, step
                bound_steps += int(task.joint_positions[5] <= task.joint_lower[5] + 1e-3)
                for pair in robot_scene_contacts(task):
                    first_contact.setdefault(pair, step)
                if door_held(task):
                    held.append(step)
                wrist = task.data.xpos[task.model.body(WRIST_BODY).id]
                wrist_off.append(float(np.linalg.norm(reference - wrist, axis=1).min()))
            elif not door:
                cube_now = task.cube_position
                highest, deepest = max(highest, float(cube_now[2])), max(deepest, float(cube_now[0]))
            if door:
                largest = max(largest, task.hinge_angle)
                if all(task.body_contact("door_handle", finger) for finger in FINGERS):
                    held_steps.append(step)
            if terminated or truncated:
                row["success"] = bool(info["is_success"])
                break
        if kitchen:
            row.update(door_max=round(door_max, 3), door_max_step=door_max_step, steps=step + 1,
                       robot_scene_contact_steps=int(info["robot_scene_contact_steps"]), joint6_on_bound_steps=bound_steps,
                       door_held_steps=[held[0], held[-1], len(held)] if held else None,
                       first_contacts={f"{a}-{b}": at for (a, b), at in sorted(first_contact.items(), key=lambda kv: kv[1])},
                       wrist_off_expert_path_mm_max=round(1000 * max(wrist_off)),
                       wrist_off_expert_path_mm_at_step=int(np.argmax(wrist_off)))
        elif not door:
            row.update(phase=cabinet_phase(task, row["success"], highest, deepest),
                       cube_max_height_mm=round(highest * 1000), cube_end_mm=np.round(task.cube_position * 1000).tolist())
        if door:
            row.update(max_hinge_deg=round(float(np.rad2deg(largest)), 1),
                       held_steps=[held_steps[0], held_steps[-1], len(held_steps)] if held_steps else None)
        rows.append(row)
        print(json.dumps(row), flush=True)
    summary = {"episodes": len(rows), "successes": sum(r["success"] for r in rows)}
    if not door and not kitchen:
        phases = [r["phase"] for r in rows]
        summary["phases"] = {name: phases.count(name) for name in ("missed", "lifted", "inside", "placed")}
    grasped = [r for r in rows if "cube_mm" in r]
    if len(grasped) > 2:
        cube, grasp = np.array([r["cube_mm"] for r in grasped]), np.array([r["site_mm"] for r in grasped])
        for axis, name in enumerate("xy"):
            summary[f"grasp_vs_cube_slope_{name}"] = round(float(np.polyfit(cube[:, axis], grasp[:, axis], 1)[0]), 2)
            summary[f"grasp_miss_mm_{name}"] = round(float(np.abs(grasp[:, axis] - cube[:, axis]).mean()), 1)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
