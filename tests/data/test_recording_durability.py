"""kadp-collect keeps every episode it reported as kept, whatever kills it, and one writer per dataset.

Real processes are killed with SIGKILL at chosen and at random instants (between episodes,
while an episode is being written); each folder they leave is then opened by LeRobotDataset
in a fresh process with ``HF_HUB_OFFLINE=1`` (so a folder LeRobot could not read locally
fails instead of falling back to the Hub), and ``--resume`` completes the recording.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers.cli import collect, script

REPO_ID = "local/test_durable"

READER = """
import json, sys
from lerobot.datasets.lerobot_dataset import LeRobotDataset
summaries = []
for root in sys.argv[2:]:
    dataset = LeRobotDataset(sys.argv[1], root=root)
    episodes = dataset.meta.episodes
    starts = [int(episodes[i]["dataset_from_index"]) for i in range(dataset.num_episodes)]
    ends = [int(episodes[i]["dataset_to_index"]) for i in range(dataset.num_episodes)]
    first, last = [dataset[start] for start in starts], [dataset[end - 1] for end in ends]
    summaries.append({
        "episodes": dataset.num_episodes, "frames": dataset.num_frames,
        "lengths": [int(length) for length in episodes["length"]],
        "episode_index": [int(item["episode_index"]) for item in first + last],
        "first_states": [item["observation.state"].tolist() for item in first],
        "last_states": [item["observation.state"].tolist() for item in last],
        "image_shapes": sorted({str(tuple(item[key].shape)) for item in first + last for key in dataset.meta.camera_keys}),
    })
print(json.dumps(summaries))
"""
"""Opens each dataset folder given, reads every episode's first and last frame (decoding its video
frames), and prints what it found as JSON."""

WRITER = """
import sys
import numpy as np
from pathlib import Path
from lerobot_kadp.data.durable_dataset import DurableDataset
from lerobot_kadp.data.recording import dataset_features
from lerobot_kadp.data.safe_files import WriterLock
root = Path(sys.argv[1])
with WriterLock(root):
    store = DurableDataset("local/test_durable", root)
    store.recover()
    if not root.exists():
        store.create(dataset_features(64, ("front",), 32), 10, "panda", True, {"count.json": "0"})
    count = int((root / "count.json").read_text())
    while True:
        rng = np.random.default_rng(count)
        frames = ({"observation.state": np.full(8, count, np.float32), "action": rng.random(8, dtype=np.float32),
                   "observation.pointcloud": rng.random((64, 3), dtype=np.float32),
                   "observation.images.front": rng.integers(0, 255, (32, 32, 3), dtype=np.uint8), "task": "t"}
                  for _ in range(20))
        store.append_episode(frames, {"count.json": str(count + 1)})
        count += 1
        print(count, flush=True)
"""
"""Appends 20-frame synthetic episodes (state = the episode's number, one 32-pixel video camera)
to the dataset at argv[1] until killed, printing the count after each commit."""


def _environment() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "HF_HUB_OFFLINE": "1"}


def _read_offline(*roots: Path) -> list[dict]:
    """What LeRobotDataset, in a fresh offline process, finds in each folder (the repo id is only a name)."""
    done = subprocess.run([sys.executable, "-c", READER, REPO_ID, *map(str, roots)], capture_output=True,
                          check=False, text=True, timeout=600, env=_environment())
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _progress(root: Path) -> dict | None:
    try:
        return json.loads((root / "kadp_collect.json").read_text())
    except (OSError, ValueError):
        return None


def _staging(root: Path) -> Path:
    return root.with_name(f".{root.name}.kadp-staging")


def _start(command: list[str], log: Path) -> subprocess.Popen:
    """``command`` running in the background, its stderr (LeRobot's encoders are chatty) in ``log``."""
    with log.open("a") as handle:
        return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=handle, text=True, env=_environment())


def _start_collect(root: Path, log: Path, *extra: str) -> subprocess.Popen:
    """kadp-collect of PickCube-v0 (128 points) into ``root``, running in the background."""
    return _start([script("kadp-collect"), "--task", "PickCube-v0", "--root", str(root), "--repo-id", REPO_ID,
                   "--num-points", "128", "--no-progress", *extra], log)


def _kill_when(process: subprocess.Popen, ready, delay: float, log: Path, timeout: float = 600) -> None:
    """SIGKILL ``process`` ``delay`` seconds after ``ready()`` first holds (polled every 10 ms)."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert process.poll() is None, f"exited ({process.returncode}) before the kill: {log.read_text()[-2000:]}"
        assert time.monotonic() < deadline, "timed out waiting for the moment to kill"
        time.sleep(0.01)
    time.sleep(delay)
    process.send_signal(signal.SIGKILL)
    process.wait()


def _assert_agrees(found: dict, progress: dict, reported: int) -> None:
    """The dataset holds what its progress file says, at least ``reported`` episodes, each once."""
    assert found["episodes"] >= reported
    assert found["episodes"] == progress["kept"] == len(progress["kept_seeds"])
    assert len(set(progress["kept_seeds"])) == len(progress["kept_seeds"])  # no seed recorded twice
    assert sum(found["lengths"]) == found["frames"]
    assert found["episode_index"] == list(range(found["episodes"])) * 2


def test_a_writer_killed_at_random_instants_leaves_a_dataset_lerobot_reads(tmp_path):
    """The commit itself, many times over: a real writer process SIGKILLed at random instants."""
    seed = random.randrange(1 << 30)
    rng = random.Random(seed)
    root, log, snapshots = tmp_path / "synthetic", tmp_path / "writer.log", []
    for round_ in range(2):
        writer = _start([sys.executable, "-c", WRITER, str(root)], log)
        first = writer.stdout.readline()  # one episode committed in this round
        assert first, log.read_text()[-3000:]
        if round_ == 0:  # the next write under way: its staging copy exists
            _kill_when(writer, _staging(root).exists, rng.uniform(0.0, 0.3), log)
        else:
            time.sleep(rng.uniform(0.0, 1.5))
            writer.send_signal(signal.SIGKILL)
            writer.wait()
        reported = int(([first, *writer.stdout.read().split()])[-1])
        snapshot = tmp_path / f"after_kill_{round_}"
        shutil.copytree(root, snapshot)
        snapshots.append((snapshot, reported))
    for (snapshot, reported), found in zip(snapshots, _read_offline(*(path for path, _ in snapshots))):
        held = int((snapshot / "count.json").read_text())
        assert found["episodes"] == held >= reported, f"random seed {seed}"
        assert found["frames"] == 20 * held and found["lengths"] == [20] * held
        assert [state[0] for state in found["first_states"]] == list(range(held))  # each episode once, in order
        assert found["image_shapes"] == ["(3, 32, 32)"]


@pytest.mark.e2e
def test_collect_killed_between_and_during_episode_writes_resumes_without_loss_or_repeat(tmp_path, pick_recording):
    seed = random.randrange(1 << 30)
    rng = random.Random(seed)
    root, log, wanted, snapshots = tmp_path / "pick", tmp_path / "collect.log", 4, []
    cameras = ("--cameras", "front,wrist")
    moments = [
        ("between episodes", lambda: (_progress(root) or {}).get("kept", 0) >= 1 and not _staging(root).exists(), 0.0),
        ("while an episode is written", lambda: _staging(root).exists(), rng.uniform(0.0, 0.4)),
        ("at a random instant", lambda: _progress(root) is not None, rng.uniform(0.0, 6.0)),
    ]
    for name, ready, delay in moments:
        process = _start_collect(root, log, "--episodes", str(wanted), *cameras,
                                 *(["--resume"] if root.exists() else []))
        reported = []

        def ready_and_noted(ready=ready, reported=reported):
            reported.append((_progress(root) or {}).get("kept", 0))
            return ready()

        _kill_when(process, ready_and_noted, delay, log)
        snapshot = tmp_path / name.replace(" ", "_")
        shutil.copytree(root, snapshot)
        snapshots.append((snapshot, max(reported)))
        assert (tmp_path / "pick.lock").exists()  # the killed writer's lock file stays behind
    for (snapshot, reported), found in zip(snapshots, _read_offline(*(path for path, _ in snapshots))):
        if found["episodes"]:
            _assert_agrees(found, _progress(snapshot), reported)
            assert found["image_shapes"] == ["(3, 96, 96)"], f"random seed {seed}"

    done = collect(root, "--episodes", str(wanted), "--resume", "--repo-id", REPO_ID, *cameras)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["episodes_kept"] == wanted
    # The same seeds give the same demonstrations as an uninterrupted recording (cameras do not change them).
    found, reference = _read_offline(root, pick_recording)
    progress = _progress(root)
    _assert_agrees(found, progress, wanted)
    assert found["episodes"] == wanted and not _staging(root).exists() and not (tmp_path / "pick.lock").exists()
    assert _progress(pick_recording)["kept_seeds"][:2] == progress["kept_seeds"][:2] == [0, 1], f"random seed {seed}"
    assert found["lengths"][:2] == reference["lengths"]
    np.testing.assert_allclose(found["first_states"][:2], reference["first_states"])
    np.testing.assert_allclose(found["last_states"][:2], reference["last_states"])
    # Every episode is another demonstration: each ends with the arm somewhere else (the cube was elsewhere).
    assert len({tuple(np.round(state, 4)) for state in found["last_states"]}) == wanted


@pytest.mark.e2e
def test_a_second_collect_on_a_live_root_is_refused_and_a_killed_writers_lock_is_not(tmp_path):
    root, log = tmp_path / "pick", tmp_path / "collect.log"
    first = _start_collect(root, log, "--episodes", "50")
    try:
        deadline = time.monotonic() + 600
        while _progress(root) is None:
            assert first.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
            time.sleep(0.05)
        for extra in (("--resume",), ()):
            refused = collect(root, "--episodes", "50", "--repo-id", REPO_ID, *extra)
            assert refused.returncode == 2, refused.stderr[-2000:]
            assert f"PID {first.pid}" in refused.stderr and "kadp-collect" in refused.stderr
            assert "Traceback" not in refused.stderr
        assert first.poll() is None  # the refused runs did not disturb the live one
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    lock = tmp_path / "pick.lock"
    assert json.loads(lock.read_text())["pid"] == first.pid  # left behind by the killed writer
    kept = _progress(root)["kept"]
    resumed = collect(root, "--episodes", str(kept + 1), "--repo-id", REPO_ID, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert _progress(root)["kept"] == kept + 1 and not lock.exists()


HOLDER = """
import sys, time
from lerobot_kadp.data.safe_files import WriterLock
with WriterLock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(600)
"""
"""Holds the writer lock of the folder argv[1] until killed."""


def test_the_writer_lock_names_its_live_holder_and_a_dead_holder_blocks_nobody(tmp_path):
    from lerobot_kadp.data.safe_files import WriterBusyError, WriterLock, lock_path

    folder = tmp_path / "data"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(WriterBusyError, match=rf"PID {holder.pid}: .*python") as refused:
            WriterLock(folder).acquire()
        assert refused.value.pid == holder.pid
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert json.loads(lock_path(folder).read_text())["pid"] == holder.pid  # stale, and harmless:
    with WriterLock(folder):
        assert json.loads(lock_path(folder).read_text())["pid"] == os.getpid()
        with pytest.raises(WriterBusyError):  # nor does this process hold it twice
            WriterLock(folder).acquire()
    assert not lock_path(folder).exists()


def test_a_lock_told_whom_to_wait_for_is_taken_when_its_holder_dies(tmp_path):
    from lerobot_kadp.data.safe_files import WriterLock, lock_path

    folder = tmp_path / "data"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdout=subprocess.PIPE, text=True)
    told = []

    def stop_the_holder(busy):  # what a waiter learns, once; the holder then ends as a run would
        told.append((busy.pid, busy.command))
        holder.send_signal(signal.SIGKILL)

    try:
        assert holder.stdout.readline().strip() == "held"
        with WriterLock(folder, on_busy=stop_the_holder) as lock:
            assert lock.waited and json.loads(lock_path(folder).read_text())["pid"] == os.getpid()
    finally:
        holder.kill()
        holder.wait()
    assert len(told) == 1 and told[0][0] == holder.pid and "python" in told[0][1]
    with WriterLock(folder, on_busy=stop_the_holder) as lock:  # free: taken at once, nobody told
        assert not lock.waited
    assert len(told) == 1


SMALL_ENV = {"pointcloud_resolution": (16, 16), "pointcloud_cameras": ("front",)}


def test_a_recording_that_waited_for_another_writer_continues_what_it_left(tmp_path):
    """Two runs of one task start together: the second waits, then finds the first's episodes."""
    from lerobot_kadp.data.recording import record

    root = tmp_path / "pick"
    assert record("PickCube-v0", 1, root, REPO_ID, num_points=64, progress=False, env_kwargs=SMALL_ENV)["complete"]
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(root)], stdout=subprocess.PIPE, text=True)
    waited_for = []
    try:
        assert holder.stdout.readline().strip() == "held"
        summary = record("PickCube-v0", 1, root, REPO_ID, num_points=64, progress=False, env_kwargs=SMALL_ENV,
                         on_writer_busy=lambda busy: (waited_for.append(busy.pid), holder.kill()))
    finally:
        holder.kill()
        holder.wait()
    # Not "a dataset already exists": the episode recorded before is used, none recorded twice.
    assert waited_for == [holder.pid] and summary["complete"] and summary["episodes_kept"] == 1
    assert _progress(root)["attempts"] == 1


def test_resume_trusts_the_dataset_over_a_progress_file_that_counts_more(tmp_path, caplog):
    """A progress file ahead of its dataset (an older kadp-collect killed between its two writes)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_kadp.data.recording import record

    root = tmp_path / "pick"
    assert record("PickCube-v0", 1, root, REPO_ID, num_points=64, progress=False, env_kwargs=SMALL_ENV)["complete"]
    progress = _progress(root)
    assert progress["kept_seeds"] == [0]
    progress.update(kept=2, kept_seeds=[0, 1], next_seed=2, attempts=2)  # episode of seed 1 never reached the dataset
    (root / "kadp_collect.json").write_text(json.dumps(progress))
    summary = record("PickCube-v0", 2, root, REPO_ID, num_points=64, progress=False, resume=True,
                     env_kwargs=SMALL_ENV)
    assert summary["episodes_kept"] == 2
    assert "counts 2 kept episodes but the dataset holds 1" in caplog.text
    progress = _progress(root)
    assert progress["kept"] == 2 and progress["kept_seeds"] == [0, 2]  # seed 1 not tried again
    assert LeRobotDataset(REPO_ID, root=root).num_episodes == 2


def test_resume_of_a_folder_left_by_an_unsafe_writer_is_refused_with_the_file_named(tmp_path):
    from lerobot_kadp.data.recording import RecordingError, record

    root = tmp_path / "pick"
    record("PickCube-v0", 1, root, REPO_ID, num_points=64, progress=False, env_kwargs=SMALL_ENV)
    data = next((root / "data").glob("*/*.parquet"))
    data.write_bytes(data.read_bytes()[:-100])  # what a writer killed before finalize() leaves: no footer
    with pytest.raises(RecordingError, match=rf"{data.name} is not a complete parquet file"):
        record("PickCube-v0", 2, root, REPO_ID, num_points=64, progress=False, resume=True, env_kwargs=SMALL_ENV)


def test_a_frame_with_nan_is_refused_naming_its_episode_and_frame():
    from types import SimpleNamespace

    from lerobot_kadp.data.recording import (
        RecordingError,
        RecordingSettings,
        episode_frames,
    )

    actions = [np.zeros(8, np.float32) for _ in range(4)]
    actions[2][3] = np.nan
    observations = [{"agent_pos": np.zeros(8), "pointcloud": np.zeros((16, 3))} for _ in range(4)]
    settings = RecordingSettings("PickCube-v0", 16, False, "", None, 0)
    frames = episode_frames(SimpleNamespace(observations=observations, actions=actions), "t", settings, 5, 9)
    assert len([next(frames), next(frames)]) == 2
    with pytest.raises(RecordingError, match=r"episode 5 \(seed 9\), frame 2: 'action' contains NaN or inf"):
        next(frames)


def _synthetic_frames(count: int, marker: float) -> list[dict]:
    rng = np.random.default_rng(int(marker))
    return [{"observation.state": np.full(8, marker, np.float32), "action": rng.random(8, dtype=np.float32),
             "observation.pointcloud": rng.random((16, 3), dtype=np.float32), "task": "t"} for _ in range(count)]


def test_an_append_never_changes_the_files_it_shares_and_recover_undoes_a_half_commit(tmp_path):
    """The staging copy hard-links the dataset's data files: LeRobot must not rewrite them in place."""
    import hashlib

    from lerobot_kadp.data.durable_dataset import DurableDataset, inspect_dataset
    from lerobot_kadp.data.recording import dataset_features

    root = tmp_path / "synthetic"
    store = DurableDataset(REPO_ID, root)
    store.create(dataset_features(16, (), 32), 10, "panda", False, {"note.txt": "0"})
    store.append_episode(_synthetic_frames(5, 0.0), {"note.txt": "1"})

    def digests() -> dict[str, str]:
        return {str(path.relative_to(root)): hashlib.sha256(path.read_bytes()).hexdigest()
                for path in root.rglob("*") if path.is_file() and path.parts[len(root.parts)] in ("data", "videos")}

    before = digests()
    store.append_episode(_synthetic_frames(7, 1.0), {"note.txt": "2"})
    after = digests()
    assert {name: after[name] for name in before} == before and len(after) == len(before) + 1
    assert inspect_dataset(root).episodes == 2 and (root / "note.txt").read_text() == "2"
    assert len(list((root / "meta" / "episodes").glob("*/*.parquet"))) == 1  # merged back into one file
    # A writer without the atomic exchange killed between its two renames: the dataset is moved aside.
    root.rename(store.previous)
    store.staging.mkdir()
    store.recover()
    assert inspect_dataset(root).episodes == 2 and not store.previous.exists() and not store.staging.exists()
