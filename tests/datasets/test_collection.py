"""Tests of ``python -m give_drake.collect`` and of the LeRobot layout it writes
(``give_drake.datasets.lerobot_format``).

The dataset tests share one collection of 2 short episodes (``--keep-all``, so
they do not depend on the expert finishing a handover in 0.6 s) written by two
worker processes; resuming and rejecting run a few more short episodes.
"""

import json
import shutil
import subprocess
import sys

import imageio.v2 as imageio
import numpy as np
import pyarrow.parquet as pq
import pytest

from give_drake import collect
from give_drake.datasets import collection
from give_drake.datasets.collection import (HEAD, HEAD_AUGMENTED, WRIST, CollectOptions, PhaseInstruction,
                                attempt_trial, chunk_action, default_conditions, flat_pose)
from give_drake.datasets.lerobot_format import (DatasetFormatError, EpisodeRecorder, ImageStats,
                                       LeRobotDatasetReader, LeRobotDatasetWriter,
                                       VideoSettings, aggregate_stats, numeric_stats,
                                       scalar_feature, vector_feature, video_feature)
from give_drake.common.paths import REPO_ROOT
from give_drake.prompt.config import PromptConfig
from planning.action_chunk import ActionChunk
from planning.robot_model import ArmModel

SHORT = ["--duration", "0.6", "--keep-all", "--quiet"]
FRAMES_PER_SHORT_EPISODE = 6


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("collect") / "ds"
    assert collect.main(["--episodes", "2", "--out", str(out), "--workers", "2", *SHORT]) == 0
    return out


# --- the written dataset ------------------------------------------------------------

def test_info_describes_features_and_totals(dataset):
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v2.1"
    assert info["robot_type"] == "r1_lite"
    assert info["fps"] == 10.0
    assert info["total_episodes"] == 2
    assert info["total_frames"] == 2 * FRAMES_PER_SHORT_EPISODE
    assert info["splits"] == {"train": "0:2"}
    assert info["total_videos"] == 6
    f = info["features"]
    assert f[HEAD]["dtype"] == f[HEAD_AUGMENTED]["dtype"] == f[WRIST]["dtype"] == "video"
    assert f[HEAD]["shape"] == [480, 640, 3] and f[WRIST]["shape"] == [240, 320, 3]
    assert f["observation.state"]["shape"] == [14]
    assert f["observation.state"]["names"][6] == "left_gripper_width"
    assert f["action"]["shape"] == [10] and f["action.joints"]["shape"] == [7]
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert f[key]["shape"] == [1]


def test_reader_check_passes_and_lengths_match(dataset):
    reader = LeRobotDatasetReader(dataset)
    reader.check()                       # meta vs parquet vs decoded videos
    assert reader.num_episodes == 2
    assert [e["length"] for e in reader.episodes] == [FRAMES_PER_SHORT_EPISODE] * 2


def test_parquet_read_directly_matches_meta(dataset):
    reader = LeRobotDatasetReader(dataset)
    offset = 0
    for episode in reader.episodes:
        table = pq.read_table(reader.data_path(episode["episode_index"]))
        assert table.num_rows == episode["length"]
        for key in ("observation.state", "action", "action.joints"):
            assert table.schema.field(key).type.list_size == reader.features[key]["shape"][0]
        assert table.column("index").to_pylist() == list(range(offset, offset + table.num_rows))
        assert set(table.column("episode_index").to_pylist()) == {episode["episode_index"]}
        offset += table.num_rows


def test_videos_decode_with_frame_counts_and_shapes(dataset):
    reader = LeRobotDatasetReader(dataset)
    for episode in reader.episodes:
        for key in reader.video_keys:
            path = reader.video_path(episode["episode_index"], key)
            with imageio.get_reader(str(path), format="FFMPEG") as video:
                frames = [frame for frame in video]
                assert video.get_meta_data()["fps"] == pytest.approx(10.0)
            assert len(frames) == episode["length"]
            assert frames[0].shape == tuple(reader.features[key]["shape"])


def test_augmented_view_is_head_view_with_overlay(dataset):
    reader = LeRobotDatasetReader(dataset)
    head = reader.decode_video(0, HEAD).astype(int)
    augmented = reader.decode_video(0, HEAD_AUGMENTED).astype(int)
    changed = np.abs(head - augmented).max(axis=-1) > 60      # far above codec noise
    assert changed.any(axis=(1, 2)).all()                      # the hand is drawn on every frame
    assert changed.mean() < 0.02                               # ...and nothing else changes


def test_first_frames_hold_the_home_pose(dataset):
    """The expert waits for the pointing gesture: state = home, action = hold there."""
    arrays = LeRobotDatasetReader(dataset).episode_arrays(0)
    arm = ArmModel("right")
    state = arrays["observation.state"]
    np.testing.assert_allclose(state[0, 7:13], arm.q_home, atol=1e-3)
    np.testing.assert_allclose(state[0, [6, 13]], 0.1, atol=1e-3)     # grippers open
    home = arm.tcp_pose(arm.q_home)
    np.testing.assert_allclose(arrays["action"][0], flat_pose(home.translation, home.rotation, 0.1),
                               atol=2e-3)
    np.testing.assert_allclose(arrays["action.joints"][0, :6], arm.q_home, atol=1e-3)
    np.testing.assert_array_equal(arrays["expert_stage"], 0)          # ExpertStage.WAIT
    np.testing.assert_allclose(arrays["timestamp"], np.arange(FRAMES_PER_SHORT_EPISODE) / 10,
                               atol=1e-6)


def test_stats_pool_every_frame(dataset):
    stats = json.loads((dataset / "meta" / "stats.json").read_text())
    reader = LeRobotDatasetReader(dataset)
    state = np.concatenate([reader.episode_arrays(e)["observation.state"] for e in (0, 1)])
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(axis=0), atol=1e-6)
    np.testing.assert_allclose(stats["observation.state"]["std"], state.std(axis=0), atol=1e-6)
    assert stats["observation.state"]["count"] == [len(state)]
    head = np.array(stats[HEAD]["mean"])
    assert head.shape == (3, 1, 1) and np.all((0 < head) & (head < 1))
    episode_stats = [json.loads(line) for line in
                     (dataset / "meta" / "episodes_stats.jsonl").read_text().splitlines()]
    assert [s["episode_index"] for s in episode_stats] == [0, 1]


def test_tasks_and_episode_records(dataset):
    reader = LeRobotDatasetReader(dataset)
    conditions = default_conditions()
    for episode in reader.episodes:
        e = episode["episode_index"]
        assert episode["trial"] == attempt_trial(conditions, 0, e)   # attempts in order
        assert episode["tasks"] == list(dict.fromkeys(reader.episode_tasks(e)))
        assert "target object" in episode["task"]
        for name in ("peach", "mango", "carrot"):
            assert name not in episode["task"]
        assert episode["success"] is False and episode["failure"] == "timeout"


# --- resuming and rejecting -----------------------------------------------------------

def test_rerun_resumes_and_extends(dataset, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(dataset, out)
    before = (out / "data" / "chunk-000" / "episode_000001.parquet").read_bytes()
    assert collect.main(["--episodes", "2", "--out", str(out), *SHORT]) == 0   # nothing to do
    assert collect.main(["--episodes", "3", "--out", str(out), *SHORT]) == 0   # one more
    reader = LeRobotDatasetReader(out)
    reader.check()
    assert [e["attempt"] for e in reader.episodes] == [0, 1, 2]
    assert (out / "data" / "chunk-000" / "episode_000001.parquet").read_bytes() == before
    assert not (out / collection.STAGING).exists()


def test_failed_episodes_are_not_kept(tmp_path, capsys):
    out = tmp_path / "ds"
    rc = collect.main(["--episodes", "1", "--max-attempts", "1", "--out", str(out),
                       "--duration", "0.3", "--quiet"])
    assert rc == 1                                   # the expert cannot finish in 0.3 s
    assert "1 attempts" in capsys.readouterr().err
    assert LeRobotDatasetReader(out).num_episodes == 0
    state = json.loads((out / "meta" / "collect.json").read_text())
    assert [(r["attempt"], r["failure"]) for r in state["rejected"]] == [(0, "timeout")]


# --- bad input ------------------------------------------------------------------------

@pytest.mark.parametrize("args, named", [
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "x"], "--episodes"),
    (["--workers", "0"], "--workers"),
    (["--fps", "0"], "--fps"),
    (["--fps", "7"], "--fps"),                         # 1/7 s is no multiple of the 5 ms step
    (["--duration", "-1"], "--duration"),
    (["--tail", "-1"], "--tail"),
    (["--max-attempts", "1"], "--max-attempts"),
    (["--instruction", "vlm"], "--instruction"),
    (["--perception", "eyes"], "--perception"),
    (["--scenario", "no/such.yaml"], "no/such.yaml"),
    (["--scenario", "a.yaml", "--suite", "b.yaml"], "--suite"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args, named):
    argv = ["--episodes", "2", "--out", str(tmp_path / "ds"), *args]
    try:
        rc = collect.main(argv)
    except SystemExit as e:                          # argparse's own errors
        rc = e.code
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err


def test_out_that_is_not_a_collection_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert collect.main(["--episodes", "1", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not empty" in err


def test_resume_with_other_options_is_refused(dataset, capsys):
    assert collect.main(["--episodes", "2", "--out", str(dataset), "--seed", "5", *SHORT]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "seed" in err


def test_command_line_entry_point_exits_2():
    result = subprocess.run([sys.executable, "-m", "give_drake.collect", "--episodes", "-3",
                             "--out", "unused"], cwd=REPO_ROOT, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["error: --episodes must be >= 1, got -3"]


# --- pieces -----------------------------------------------------------------------------

def test_attempts_cycle_through_every_condition():
    conditions = default_conditions()
    assert len(conditions) == 18                     # 2 settings x 3 locations x 3 fruits
    first_round = [attempt_trial(conditions, 0, i) for i in range(18)]
    cells = {(t["setting"], t["location"], t["target"]) for t in first_round}
    assert len(cells) == 18
    assert len({t["seed"] for t in first_round}) == 18
    assert attempt_trial(conditions, 0, 5) == attempt_trial(conditions, 0, 5)
    assert attempt_trial(conditions, 1, 5) != attempt_trial(conditions, 0, 5)


def test_chunk_action_picks_the_waypoint_due_now():
    rotations = np.repeat(np.eye(3)[None], 4, axis=0)
    chunk = ActionChunk(start_time=1.0, step=0.1, tcp_positions=np.arange(12.0).reshape(4, 3),
                        tcp_rotations=rotations, gripper=np.array([0.1, 0.08, 0.06, 0.04]))
    hold = np.full(10, -1.0)
    np.testing.assert_allclose(chunk_action(chunk, 1.2, hold)[:3], [6, 7, 8])
    np.testing.assert_allclose(chunk_action(chunk, 1.2, hold)[3:9], [1, 0, 0, 0, 1, 0])
    assert chunk_action(chunk, 1.2, hold)[9] == pytest.approx(0.06)
    np.testing.assert_allclose(chunk_action(chunk, 9.0, hold)[:3], [9, 10, 11])   # clamped
    assert chunk_action(ActionChunk.empty(1.0), 1.2, hold) is hold


def test_phase_instruction_changes_on_trigger_gestures_only():
    prompt = PromptConfig(trigger_gestures=["pointing", "open_palm"])
    phase = PhaseInstruction(prompt, (640, 480))
    base = phase.text
    assert phase.update("other", None) == base
    pointing = phase.update("pointing", np.array([100.0, 300.0]))
    assert pointing.startswith(base) and "left of the image" in pointing
    assert phase.update("other", None) == pointing              # lowering keeps phase 1
    palm = phase.update("open_palm", None)
    assert palm != pointing and "palm" in palm.split("Gesture:")[1]
    assert phase.update("other", None) == palm


def test_pooled_stats_equal_stats_of_the_concatenation():
    rng = np.random.default_rng(0)
    parts = [rng.normal(size=(n, 3)) * (i + 1) + i for i, n in enumerate((5, 17, 9))]
    pooled = aggregate_stats([{"x": numeric_stats(p)} for p in parts])["x"]
    whole = np.concatenate(parts)
    np.testing.assert_allclose(pooled["mean"], whole.mean(axis=0))
    np.testing.assert_allclose(pooled["std"], whole.std(axis=0))
    np.testing.assert_allclose(pooled["min"], whole.min(axis=0))
    assert pooled["count"] == [31]


def test_image_stats_match_numpy():
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, size=(4, 6, 8, 3), dtype=np.uint8)
    stats = ImageStats()
    for frame in frames:
        stats.add(frame)
    d = stats.as_dict()
    x = frames.reshape(-1, 3) / 255.0
    np.testing.assert_allclose(np.array(d["mean"]).ravel(), x.mean(axis=0))
    np.testing.assert_allclose(np.array(d["std"]).ravel(), x.std(axis=0))
    assert d["count"] == [4]


def _tiny_features():
    return {"observation.images.cam": video_feature(16, 32, 5.0, VideoSettings()),
            "observation.state": vector_feature(["a", "b"]), "flag": scalar_feature("int64")}


def _stage(path, features, frames=3, task="do it"):
    recorder = EpisodeRecorder(path, features, 5.0)
    for k in range(frames):
        recorder.add_frame({"observation.images.cam": np.full((16, 32, 3), 20 * k, np.uint8)},
                           {"observation.state": [k, -k], "flag": k}, task)
    recorder.finish()
    return path


def test_writer_commits_staged_episodes_and_reopens(tmp_path):
    features = _tiny_features()
    root = tmp_path / "ds"
    writer = LeRobotDatasetWriter(root, features, 5.0, "toy")
    assert writer.add_episode(_stage(tmp_path / "a", features)) == 0
    assert writer.add_episode(_stage(tmp_path / "b", features, 2, "other")) == 1
    assert not (tmp_path / "a").exists()
    reader = LeRobotDatasetReader(root)
    reader.check()
    assert reader.episode_tasks(1) == ["other", "other"]
    np.testing.assert_array_equal(reader.episode_arrays(1)["index"], [3, 4])
    np.testing.assert_allclose(reader.decode_video(0, "observation.images.cam")[2].mean(), 40, atol=2)
    # A crash after the stats but before episodes.jsonl: reopening drops the orphan.
    meta = root / "meta"
    lines = (meta / "episodes.jsonl").read_text().splitlines()
    (meta / "episodes.jsonl").write_text(lines[0] + "\n")
    reopened = LeRobotDatasetWriter(root, features, 5.0, "toy")
    assert len(reopened.episodes) == len(reopened.episode_stats) == 1
    assert json.loads((meta / "info.json").read_text())["total_frames"] == 3
    with pytest.raises(DatasetFormatError, match="fps"):
        LeRobotDatasetWriter(root, features, 10.0, "toy")


def test_recorder_rejects_frames_that_do_not_fit(tmp_path):
    recorder = EpisodeRecorder(tmp_path / "e", _tiny_features(), 5.0)
    image = {"observation.images.cam": np.zeros((16, 32, 3), np.uint8)}
    with pytest.raises(DatasetFormatError, match="observation.state"):
        recorder.add_frame(image, {"observation.state": [1, 2, 3], "flag": 0}, "t")
    with pytest.raises(DatasetFormatError, match="missing feature"):
        recorder.add_frame(image, {"observation.state": [1, 2]}, "t")
    with pytest.raises(DatasetFormatError, match="uint8"):
        recorder.add_frame({"observation.images.cam": np.zeros((8, 8, 3), np.uint8)},
                           {"observation.state": [1, 2], "flag": 0}, "t")
    recorder.abort()
    assert not (tmp_path / "e").exists()
    with pytest.raises(DatasetFormatError, match="even"):
        video_feature(15, 32, 5.0, VideoSettings())


def test_options_default_attempt_limit():
    assert CollectOptions(episodes=270, out=None).attempt_limit == 540
    assert CollectOptions(episodes=2, out=None).attempt_limit == 12


def test_late_starts_are_drawn_per_attempt_and_reach_the_expert(capsys):
    delays = [collection.late_start_delay(8.0, seed) for seed in range(200)]
    assert min(delays) >= 0.0 and max(delays) <= 8.0 and np.std(delays) > 1.5   # ~U(0, 8)
    assert collection.late_start_delay(8.0, 7) == collection.late_start_delay(8.0, 7)
    assert collection.late_start_delay(0.0, 7) == 0.0
    job = {"trial": {"setting": 1, "target": "peach", "location": "A", "participant": "seen",
                     "policy": "expert", "seed": 3}, "duration": 0.0, "fps": 10.0, "perception": ""}
    assert collection.episode_scenario({**job, "start_delay": 2.5}).expert.start_delay == 2.5
    assert collection.episode_scenario(job).expert.start_delay == 0.0
    assert "late_start" not in CollectOptions(episodes=1, out=None).recorded_config([])
    assert CollectOptions(episodes=1, out=None, late_start=6.0).recorded_config([])["late_start"] == 6.0
    assert collect.main(["--episodes", "1", "--out", "unused", "--late-start", "-1"]) == 2
    assert capsys.readouterr().err.strip() == "error: --late-start must be in [0, 30] s, got -1.0"


def test_execution_noise_reaches_the_expert_and_must_stay_small(capsys):
    job = {"trial": {"setting": 1, "target": "peach", "location": "A", "participant": "seen",
                     "policy": "expert", "seed": 3}, "duration": 0.0, "fps": 10.0, "perception": "",
           "execution_noise": 0.015}
    assert collection.episode_scenario(job).expert.execution_noise.std == 0.015
    assert collection.episode_scenario({**job, "execution_noise": 0.0}).expert.execution_noise.std == 0.0
    assert "execution_noise" not in CollectOptions(episodes=1, out=None).recorded_config([])
    assert CollectOptions(episodes=1, out=None, execution_noise=0.01).recorded_config([])["execution_noise"] == 0.01
    assert collect.main(["--episodes", "1", "--out", "unused", "--execution-noise", "0.2"]) == 2
    assert capsys.readouterr().err.strip() == "error: --execution-noise must be in [0, 0.05] m, got 0.2"


def test_hand_records_redraw_the_overlay_and_both_texts_are_kept(dataset):
    from give_drake.common.paths import DEFAULT_SCENARIO
    from give_drake.datasets.collection import (HAND_CONFIDENCE, HAND_KEYPOINTS, HAND_PRESENT,
                                                RAY_ADAPTIVE, RAY_FIXED_K)
    from give_drake.policy.flow.processor_flow import resize_rgb
    from give_drake.prompt.vgp import RayResult
    from give_drake.scenario import load_scenario
    from give_drake.training.flow_data import hand_observation, recorded_ray, variant_head_image

    reader = LeRobotDatasetReader(dataset)
    f = reader.features
    assert f[HAND_KEYPOINTS]["shape"] == [42] and f[HAND_CONFIDENCE]["shape"] == [21]
    assert f[RAY_FIXED_K]["shape"] == f[RAY_ADAPTIVE]["shape"] == [3]
    arrays = reader.episode_arrays(0)
    assert arrays[HAND_PRESENT].all()
    keypoints = arrays[HAND_KEYPOINTS].reshape(-1, 21, 2)
    assert (keypoints[..., 0] > 0).all() and (keypoints[..., 0] < 640).all()
    # The recorded hand and the scenario's ray mode redraw the diagram's overlay (compared
    # at the policy's input size: at full size the codec's chroma noise on the thin
    # saturated lines dominates).
    vgp = load_scenario(DEFAULT_SCENARIO).vgp
    raw, augmented = reader.decode_video(0, HEAD), reader.decode_video(0, HEAD_AUGMENTED)
    size = (96, 128)
    for k in (0, len(raw) - 1):
        obs = hand_observation(arrays, k)
        target = resize_rgb(augmented[k], size).astype(int)
        redrawn = variant_head_image(raw[k], obs, recorded_ray(arrays, k, vgp.mode, obs),
                                     vgp.mode, size, vgp)
        bare = variant_head_image(raw[k], obs, RayResult(), "none", size, vgp)
        assert np.abs(redrawn - target).max() < 40
        assert (np.abs(bare - target).max(-1) > 40).mean() > 0.002       # the overlay is there
    episode = reader.episodes[0]
    assert episode["instructions"]["base"] == [[0, episode["task"]]]
    sip = episode["instructions"]["sip"]
    assert sip[0][0] == 0 and sip[0][1].startswith(episode["task"].rstrip("."))
