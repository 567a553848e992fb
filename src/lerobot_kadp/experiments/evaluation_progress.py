"""An evaluation that a kill does not lose: what a ``lerobot-eval`` run finished, and the rest.

``lerobot-eval`` writes its ``eval_info.json`` only when every episode has run, so a process
killed after 45 of 50 episodes leaves nothing to read. The task env's episode log
(``--env.episode_log``, one JSON line per finished episode: seed, success, contacts) does
keep them. An evaluation here is therefore a sequence of *launches* of ``lerobot-eval`` on
contiguous seeds: the first on all of them; after a kill, the next on the seeds after the
longest run of logged ones, from the first seed on. :class:`EvaluationPlan` says what is
being evaluated (the policy's weights, the env flags, the seeds), and ``eval_progress.json``
records the plan of the evaluation in progress, so that only an evaluation of the same
weights, flags and seeds is continued.

The episodes of a continued evaluation are the same episodes (same seeds, so the same
scenes); the policy's sampling noise differs from an uninterrupted run's, as lerobot-eval
seeds torch with the launch's first episode seed.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from lerobot_kadp.data.safe_files import replace_atomically

EVAL_PROGRESS_FILE = "eval_progress.json"
"""``<output>/eval_progress.json``: the plan of the evaluation in progress and whether it finished."""

EVAL_INFO_FILE = "eval_info.json"
"""The file lerobot-eval writes in its ``--output_dir`` when every episode has run."""

WEIGHTS_FILE = "model.safetensors"
"""The policy weights inside a ``pretrained_model`` folder."""


@dataclass(frozen=True)
class EvaluationPlan:
    """What an evaluation evaluates: the weights (resolved folder, file size and modification
    time, so that a retrained policy in the same folder is another plan), the evaluation
    flags, and the episodes (seeds ``first_seed`` to ``first_seed + episodes - 1``)."""

    policy_folder: str
    weights_size: int
    weights_mtime_ns: int
    flags: tuple[str, ...]
    first_seed: int
    episodes: int

    @classmethod
    def of(cls, policy_folder: Path, flags: list[str], first_seed: int, episodes: int) -> EvaluationPlan:
        """The plan of evaluating the policy in ``policy_folder`` (a ``pretrained_model`` folder)."""
        weights = (policy_folder / WEIGHTS_FILE).stat()
        return cls(str(policy_folder.resolve()), weights.st_size, weights.st_mtime_ns, tuple(flags), first_seed,
                   episodes)

    @property
    def seeds(self) -> range:
        return range(self.first_seed, self.first_seed + self.episodes)

    def to_json(self) -> dict:
        return {**asdict(self), "flags": list(self.flags)}


def write_progress(output: Path, plan: EvaluationPlan, finished: bool) -> None:
    """Record (atomically) that ``plan`` is being evaluated in ``output``, or has been."""
    text = json.dumps({"plan": plan.to_json(), "finished": finished}, indent=2)
    replace_atomically(output / EVAL_PROGRESS_FILE, lambda temporary: temporary.write_text(text))


def interrupted_plan(output: Path) -> EvaluationPlan | None:
    """The plan of an evaluation in ``output`` that started and did not finish, if any."""
    try:
        progress = json.loads((output / EVAL_PROGRESS_FILE).read_text())
        if progress["finished"]:
            return None
        plan = progress["plan"]
        return EvaluationPlan(**{**plan, "flags": tuple(plan["flags"])})
    except (OSError, ValueError, KeyError, TypeError):
        return None


def logged_episodes(episode_log: Path) -> dict[int, dict]:
    """The finished episodes in an env episode log, by seed (the last line of each seed).

    A line cut short by a kill is dropped, and the log is rewritten without it, so that the
    next launch's lines start on a line of their own.
    """
    if not episode_log.is_file():
        return {}
    lines = episode_log.read_text().splitlines(keepends=True)
    records, whole = {}, []
    for line in lines:
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if not (isinstance(record, dict) and line.endswith("\n")):
            continue
        whole.append(line)
        if isinstance(record.get("seed"), int):
            records[record["seed"]] = record
    if len(whole) != len(lines) or (lines and not lines[-1].endswith("\n")):
        replace_atomically(episode_log, lambda temporary: temporary.write_text("".join(whole)))
    return records


def finished_prefix(plan: EvaluationPlan, episodes: dict[int, dict]) -> int:
    """How many of the plan's seeds, from the first on, have a finished episode in ``episodes``."""
    count = 0
    for seed in plan.seeds:
        if seed not in episodes:
            break
        count += 1
    return count


def combined_eval_info(plan: EvaluationPlan, earlier: dict[int, dict], last_launch: dict | None,
                       last_launch_first_seed: int) -> dict:
    """One ``eval_info.json`` for an evaluation run in several launches.

    ``earlier``: the logged episodes of the seeds before ``last_launch_first_seed``;
    ``last_launch``: the eval_info.json of the launch that ran the rest (None when the log
    already held every episode). Successes are in seed order; ``video_paths`` are the last
    launch's, with ``video_episodes`` giving the index (from the plan's first seed) of each;
    ``launch_first_seeds``: the first seed of the first launch and, where it is another, of the last.
    """
    successes = [bool(earlier[seed]["success"]) for seed in range(plan.first_seed, last_launch_first_seed)]
    videos: list[str] = []
    task = None
    if last_launch is not None:
        tasks = last_launch.get("per_task", [])
        task = tasks[0].get("task") if tasks else None
        successes += [bool(x) for entry in tasks for x in entry.get("metrics", {}).get("successes", [])]
        videos = list(last_launch.get("overall", {}).get("video_paths", []))
    if len(successes) != plan.episodes:
        raise RuntimeError(f"the evaluation's launches scored {len(successes)} episodes, not {plan.episodes}")
    offset = last_launch_first_seed - plan.first_seed
    launch_first_seeds = [plan.first_seed] + ([last_launch_first_seed] if last_launch is not None and offset else [])
    return {
        "per_task": [{"task": task, "metrics": {"successes": successes}}],
        "overall": {
            "pc_success": 100.0 * sum(successes) / len(successes),
            "n_episodes": len(successes),
            "video_paths": videos,
            "video_episodes": [offset + rendered_episode_index(Path(path)) for path in videos],
        },
        "launch_first_seeds": launch_first_seeds,
    }


def rendered_episode_index(video: Path) -> int:
    """The episode index, within its lerobot-eval launch, of a rendered ``eval_episode_<i>.mp4``."""
    return int(video.stem.rsplit("_", 1)[1])


def rendered_episodes(info: dict) -> dict[int, Path]:
    """The rendered videos of an eval_info.json (lerobot-eval's or :func:`combined_eval_info`'s),
    by episode index from the evaluation's first seed."""
    overall = info.get("overall", {})
    paths = [Path(path) for path in overall.get("video_paths", [])]
    indices = overall.get("video_episodes") or [rendered_episode_index(path) for path in paths]
    return dict(zip(indices, paths, strict=True))
