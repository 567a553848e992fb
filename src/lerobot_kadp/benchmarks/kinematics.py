"""``kadp-bench kinematics``: FK throughput, IK latency, accuracy and safety figures.

Every speed figure is printed next to a reference measured in the same run on the same
inputs: MuJoCo's own per-configuration kinematics for FK, and a plain mink loop (one
FrameTask per node, ``solve_ik`` then ``integrate_inplace`` until the tolerance, as in
mink's examples) for IK.
"""

from __future__ import annotations

from pathlib import Path

import mink
import mujoco
import numpy as np
import torch

from lerobot_kadp.benchmarks.timing import summarize_ms, time_each, time_interleaved
from lerobot_kadp.kinematics import RobotKinematics, load_robot
from lerobot_kadp.kinematics.ik_mlp import IKMLP, evaluate_ik_mlp, train_ik_mlp
from lerobot_kadp.kinematics.model import NODE_SITE_PREFIX

TARGETS = {
    "warm_single_median_ms": 1.0,
    "chunk16_median_ms": 8.0,
    "warm_residual_mean_mm": 0.1,
    "cold_recovery_rate": 0.95,
}


class ReferenceMinkLoop:
    """mink as its examples use it: one position FrameTask per node, default settings."""

    def __init__(self, robot: RobotKinematics, tolerance: float, max_iterations: int) -> None:
        model = robot.kinematic_model.model
        self._configuration = mink.Configuration(model)
        self._tasks = [
            mink.FrameTask(NODE_SITE_PREFIX + name, "site", position_cost=1.0, orientation_cost=0.0)
            for name in robot.node_names
        ]
        self._limits = [mink.ConfigurationLimit(model)]
        self._site_ids = robot.kinematic_model.node_site_ids
        self._tolerance = tolerance
        self._max_iterations = max_iterations

    def solve(self, target: np.ndarray, q_init: np.ndarray) -> tuple[np.ndarray, float]:
        configuration = self._configuration
        configuration.update(q_init)
        for task, point in zip(self._tasks, target):
            task.set_target(mink.SE3.from_translation(point))
        for _ in range(self._max_iterations):
            error = np.linalg.norm(configuration.data.site_xpos[self._site_ids] - target, axis=1).mean()
            if error < self._tolerance:
                break
            velocity = mink.solve_ik(configuration, self._tasks, 1.0, "daqp", limits=self._limits)
            configuration.integrate_inplace(velocity, 1.0)
        error = np.linalg.norm(configuration.data.site_xpos[self._site_ids] - target, axis=1).mean()
        return configuration.q, float(error)


def _fk_figures(robot: RobotKinematics, batch: int, repeats: int) -> dict:
    q = torch.as_tensor(robot.random_configurations(batch, seed=10), dtype=torch.float32)
    robot.fk(q)  # warm-up: builds the cached chain
    torch_times = time_each(robot.fk, [(q,)] * repeats)
    model = robot.kinematic_model.model
    data = mujoco.MjData(model)
    q_np = q.numpy().astype(np.float64)

    def mujoco_loop(configs: np.ndarray) -> None:
        for row in configs:
            data.qpos[:] = row
            mujoco.mj_kinematics(model, data)

    mujoco_times = time_each(mujoco_loop, [(q_np,)] * max(1, repeats // 4))
    figures = {
        "batch": batch,
        "torch_cpu_configs_per_s": batch / float(np.median(torch_times)),
        "mujoco_loop_configs_per_s": batch / float(np.median(mujoco_times)),
    }
    figures["ratio_vs_mujoco_loop"] = figures["torch_cpu_configs_per_s"] / figures["mujoco_loop_configs_per_s"]
    if torch.cuda.is_available():
        q_cuda = q.cuda()
        robot.fk(q_cuda)

        def cuda_fk(x: torch.Tensor) -> None:
            robot.fk(x)
            torch.cuda.synchronize()

        figures["torch_cuda_configs_per_s"] = batch / float(np.median(time_each(cuda_fk, [(q_cuda,)] * repeats)))
    return figures


def _warm_targets(robot: RobotKinematics, count: int, noise: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    start = robot.random_configurations(count, margin=0.05, seed=seed)
    goal = np.clip(start + rng.normal(0.0, noise, start.shape), robot.lower, robot.upper)
    targets = robot.fk(torch.as_tensor(goal)).numpy()
    return start, targets


def _ik_figures(robot: RobotKinematics, samples: int, chunks: int, tolerance: float) -> dict:
    start, targets = _warm_targets(robot, samples, noise=0.05, seed=20)
    solver = robot.ik_solver
    solver.solve(targets[:5], start[:5])  # warm-up
    reference = ReferenceMinkLoop(robot, tolerance, solver.options.max_iterations)
    warm_results = [solver.solve(t, q) for t, q in zip(targets, start)]
    warm_residual = np.array([float(r.residual) for r in warm_results])
    warm_iterations = np.array([int(r.iterations) for r in warm_results])
    reference_residual = np.array([reference.solve(t, q)[1] for t, q in zip(targets, start)])
    warm_times, reference_times = time_interleaved(
        solver.solve, reference.solve, list(zip(targets, start))
    )

    truth = robot.random_configurations(samples, margin=0.05, seed=21)
    cold_targets = robot.fk(torch.as_tensor(truth)).numpy()
    cold_results = [solver.solve(t) for t in cold_targets]
    cold_times = time_each(solver.solve, [(t,) for t in cold_targets])
    cold_q = np.stack([r.q for r in cold_results])
    recovered = np.max(np.abs(cold_q - truth), axis=-1) < 1e-2

    chunk_start, chunk_targets = _chunk_targets(robot, chunks, frames=16, seed=22)
    chunk_times = time_each(
        lambda t, q: solver.solve(t, q, chain=True), list(zip(chunk_targets, chunk_start))
    )
    chunk_residual = np.concatenate(
        [solver.solve(t, q, chain=True).residual for t, q in zip(chunk_targets, chunk_start)]
    )

    batch_figures = _batch_figures(robot, chunks)
    warm = summarize_ms(warm_times)
    ref = summarize_ms(reference_times)
    return {
        "samples": samples,
        "tolerance_m": tolerance,
        "warm_single": {
            **warm,
            "residual_mean_mm": float(warm_residual.mean() * 1e3),
            "residual_max_mm": float(warm_residual.max() * 1e3),
            "iterations_median": float(np.median(warm_iterations)),
        },
        "reference_mink_loop": {**ref, "residual_mean_mm": float(reference_residual.mean() * 1e3)},
        "warm_speedup_vs_reference": ref["median_ms"] / warm["median_ms"],
        "cold_single": {
            **summarize_ms(cold_times),
            "recovery_rate": float(recovered.mean()),
            "residual_mean_mm": float(np.mean([float(r.residual) for r in cold_results]) * 1e3),
        },
        "chunk16": {
            **summarize_ms(chunk_times),
            "chunks": chunks,
            "residual_mean_mm": float(chunk_residual.mean() * 1e3),
        },
        "batch": batch_figures,
    }


def _batch_figures(robot: RobotKinematics, repeats: int, envs: int = 8, frames: int = 16) -> dict:
    """One warm-started call for ``envs`` chunks of ``frames`` targets (a vector env's denoising
    step) against the same targets solved by mink one at a time, interleaved."""
    solver = robot.ik_solver
    start, targets = _chunk_targets(robot, envs, frames, seed=23)
    flat_targets = targets.reshape(-1, robot.num_nodes, 3)
    flat_start = np.repeat(start, frames, axis=0)

    def batched() -> None:
        solver.solve(flat_targets, flat_start)

    def one_by_one() -> None:
        for target, q in zip(flat_targets, flat_start):
            solver.solve_one(target, q)

    batched_times, loop_times = time_interleaved(batched, one_by_one, [()] * max(3, repeats // 5))
    batched_ms, loop_ms = summarize_ms(batched_times), summarize_ms(loop_times)
    return {
        "targets": int(len(flat_targets)),
        "batched": batched_ms,
        "mink_one_by_one": loop_ms,
        "speedup": loop_ms["median_ms"] / batched_ms["median_ms"],
    }


def _chunk_targets(robot: RobotKinematics, chunks: int, frames: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 16-frame trajectories (as an action chunk is) and the joints they start from."""
    rng = np.random.default_rng(seed)
    start = robot.random_configurations(chunks, margin=0.1, seed=seed)
    velocity = rng.normal(0.0, 0.02, start.shape)
    steps = np.arange(1, frames + 1)[None, :, None]
    trajectory = np.clip(start[:, None, :] + steps * velocity[:, None, :], robot.lower, robot.upper)
    return start, robot.fk(torch.as_tensor(trajectory)).numpy()


def _safety_figures(robot: RobotKinematics, count: int, seed: int) -> dict:
    """Limits and finiteness of every answer over reachable, noisy and unreachable targets."""
    rng = np.random.default_rng(seed)
    third = count // 3
    reachable = robot.fk(torch.as_tensor(robot.random_configurations(third, seed=seed))).numpy()
    noisy = reachable + rng.normal(0.0, 0.02, reachable.shape)
    unreachable = rng.uniform([-2.0, -2.0, -1.0], [2.0, 2.0, 2.5], size=(count - 2 * third, robot.num_nodes, 3))
    targets = np.concatenate([reachable, noisy, unreachable])
    starts = robot.random_configurations(len(targets), seed=seed + 1)
    result = robot.ik(targets, starts)
    cold = robot.ik(unreachable[: max(1, count // 50)])
    q = np.concatenate([result.q, cold.q])
    return {
        "targets": int(len(q)),
        "limit_violations": int(np.sum(np.any((q < robot.lower) | (q > robot.upper), axis=-1))),
        "non_finite": int(np.sum(~np.all(np.isfinite(q), axis=-1))),
    }


def _ik_mlp_figures(robot: RobotKinematics, ik_mlp_path: Path | None, train_steps: int) -> dict:
    if ik_mlp_path is not None:
        module = IKMLP.load(ik_mlp_path)
        source = str(ik_mlp_path)
        seconds = None
    else:
        module, _, seconds = train_ik_mlp(robot, steps=train_steps, progress=False)
        source = f"trained here for {train_steps} steps"
    accuracy = evaluate_ik_mlp(module, robot)
    return {"source": source, "train_seconds": seconds, **accuracy.__dict__}


def run_kinematics_benchmark(
    robot_name: str = "panda",
    nodes: str = "node8",
    samples: int = 300,
    chunks: int = 50,
    safety_targets: int = 10_000,
    fk_batch: int = 4096,
    ik_mlp_path: Path | None = None,
    ik_mlp_steps: int = 3000,
) -> dict:
    """All figures of ``kadp-bench kinematics`` as one JSON-ready dict."""
    torch.set_grad_enabled(False)
    robot = load_robot(robot_name, nodes)
    tolerance = robot.ik_solver.options.tolerance
    figures = {
        "robot": robot_name,
        "nodes": nodes,
        "torch_threads": torch.get_num_threads(),
        "fk": _fk_figures(robot, fk_batch, repeats=20),
        "ik": _ik_figures(robot, samples, chunks, tolerance),
        "safety": _safety_figures(robot, safety_targets, seed=30),
    }
    torch.set_grad_enabled(True)
    figures["ik_mlp"] = _ik_mlp_figures(robot, ik_mlp_path, ik_mlp_steps)
    ik = figures["ik"]
    figures["targets"] = {
        "warm_single_median_ms<=1.0": ik["warm_single"]["median_ms"] <= TARGETS["warm_single_median_ms"],
        "chunk16_median_ms<=8": ik["chunk16"]["median_ms"] <= TARGETS["chunk16_median_ms"],
        "warm_residual_mean_mm<=0.1": ik["warm_single"]["residual_mean_mm"] <= TARGETS["warm_residual_mean_mm"],
        "cold_recovery>=0.95": ik["cold_single"]["recovery_rate"] >= TARGETS["cold_recovery_rate"],
        "no_limit_violation_or_non_finite": figures["safety"]["limit_violations"] == 0
        and figures["safety"]["non_finite"] == 0,
        "at_least_as_fast_as_reference": ik["warm_speedup_vs_reference"] >= 1.0,
    }
    return figures


def format_kinematics_table(figures: dict) -> str:
    """A readable table of the figures."""
    fk, ik, safety, mlp = figures["fk"], figures["ik"], figures["safety"], figures["ik_mlp"]
    rows = [
        ("FK torch CPU (configs/s)", f"{fk['torch_cpu_configs_per_s']:,.0f}", f"batch {fk['batch']}"),
        ("FK MuJoCo loop reference (configs/s)", f"{fk['mujoco_loop_configs_per_s']:,.0f}",
         f"ratio {fk['ratio_vs_mujoco_loop']:.2f}x"),
    ]
    if "torch_cuda_configs_per_s" in fk:
        rows.append(("FK torch CUDA (configs/s)", f"{fk['torch_cuda_configs_per_s']:,.0f}", ""))
    warm, ref, cold, chunk = ik["warm_single"], ik["reference_mink_loop"], ik["cold_single"], ik["chunk16"]
    rows += [
        ("IK warm single, median / p95 (ms)", f"{warm['median_ms']:.3f} / {warm['p95_ms']:.3f}",
         f"residual {warm['residual_mean_mm']:.4f} mm, {warm['iterations_median']:.0f} it"),
        ("IK reference mink loop, median / p95 (ms)", f"{ref['median_ms']:.3f} / {ref['p95_ms']:.3f}",
         f"residual {ref['residual_mean_mm']:.4f} mm; ours {ik['warm_speedup_vs_reference']:.2f}x faster"),
        ("IK cold single, median / p95 (ms)", f"{cold['median_ms']:.3f} / {cold['p95_ms']:.3f}",
         f"recovery {cold['recovery_rate']:.1%} (1e-2 rad)"),
        ("IK chunk of 16 frames, median / p95 (ms)", f"{chunk['median_ms']:.3f} / {chunk['p95_ms']:.3f}",
         f"residual {chunk['residual_mean_mm']:.4f} mm"),
        ("IK batch of 8 chunks x 16 frames, one call (ms)", f"{ik['batch']['batched']['median_ms']:.2f}",
         f"mink one target at a time {ik['batch']['mink_one_by_one']['median_ms']:.2f} ms; "
         f"{ik['batch']['speedup']:.1f}x faster"),
        ("IK safety over random targets", f"{safety['targets']}",
         f"{safety['limit_violations']} limit violations, {safety['non_finite']} non-finite"),
        ("IK-MLP joint error mean / p95 (rad)", f"{mlp['joint_mae_rad']:.4f} / {mlp['joint_p95_rad']:.4f}",
         mlp["source"]),
        ("IK-MLP node error mean / p95 (mm)", f"{mlp['node_error_mm']:.2f} / {mlp['node_error_p95_mm']:.2f}", ""),
    ]
    width = max(len(r[0]) for r in rows)
    value_width = max(len(r[1]) for r in rows)
    lines = [f"kadp-bench kinematics: robot={figures['robot']} nodes={figures['nodes']} "
             f"torch threads={figures['torch_threads']}"]
    lines += [f"  {name:<{width}}  {value:>{value_width}}  {note}" for name, value, note in rows]
    lines.append("  targets: " + ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in figures["targets"].items()))
    return "\n".join(lines)
