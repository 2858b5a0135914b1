"""A short episode with cameras, learned perception and the rules SIP writes the GIVE
record (``give`` section, hand.npz, give.mp4 with the overlay, the framed replay);
planning.view draws its trajectory; Ctrl-C during simulate still writes everything.

The human points early and SIP answers fast (``--set``-style overrides), so a
2.5 s episode holds a full pointing phase and one delivered SIP query.
"""

import base64
import json
import os
import re
import signal
import subprocess
import sys
import time

import imageio.v2 as imageio
import numpy as np
import pytest
import umsgpack

from give_drake.common.paths import DEFAULT_SCENARIO, REPO_ROOT
from give_drake.diagram.episode import REPLAY_CAMERA_POSITION, run_episode
from give_drake.scenario import load_scenario

FAST_GESTURES = ["human_actor.initial_relaxed_duration=0.3", "human_actor.onset_delay_jitter=0",
                 "human_actor.raise_duration=0.5", "prompt.stable_time_s=0.3",
                 "prompt.latency_s=0.2"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("give_episode")
    scenario = load_scenario(DEFAULT_SCENARIO, {"duration": 2.5}, FAST_GESTURES)
    record = run_episode(scenario, out)
    return out, record


def frames(path):
    return np.array([f for f in imageio.get_reader(path)])


def test_give_section_is_complete(run):
    out, record = run
    assert record["interrupted"] is False
    give = json.loads((out / "episode.json").read_text())["give"]
    ticks = give["perception"]
    assert len(ticks) == 25 and {"gesture", "confidence", "true_phase"} <= set(ticks[0])
    assert any(t["gesture"] == "pointing" for t in ticks)
    assert len(give["vgp"]) == 25 and any(f["endpoint_px"] for f in give["vgp"])
    (query,) = give["sip"]
    assert query["status"] == "delivered" and query["gesture"] == "pointing"
    assert query["latency_s"] == pytest.approx(0.2, abs=0.06)
    assert query["parsed"]["task_text"] and query["instruction"].endswith(query["parsed"]["task_text"])
    assert query["reply"] and "peach" not in query["reply"].lower()
    summary = give["summary"]
    assert summary["grounding"]["grounded_object"] == "peach"
    assert summary["grounding"]["grounded_is_target"] is True
    assert summary["gesture_accuracy"]["POINTING"]["accuracy"] > 0.8
    assert 0.2 < summary["gesture_to_instruction_s"]["pointing"] < 1.5
    health = summary["perception_health"]
    assert health["ticks_with_hand"] > 20 and health["perception_lost"] is False
    hand = np.load(out / "hand.npz")
    assert hand["keypoints_px"].shape == (25, 21, 2)


def test_the_record_says_what_the_safety_filter_did(run):
    out, record = run
    safety = json.loads((out / "episode.json").read_text())["safety"]
    assert safety["steps"] == 250 and safety["safe_stops"] == {}       # 2.5 s at 100 Hz, benign
    assert isinstance(safety["fallback_steps"], dict)


def test_trajectory_is_recorded_for_the_safety_viewer(run):
    out, record = run
    samples = record["trajectory"]["samples"]
    assert len(samples) == 25 and len(samples[0]["q"]) == 6
    assert "human_points" in samples[0] and "palm" in samples[0]
    html = out / "safety.html"
    subprocess.run([sys.executable, "-m", "planning.view", "--episode", str(out / "episode.json"),
                    "--out", str(html)], check=True, cwd=REPO_ROOT, timeout=120)
    assert "MeshCat.Viewer" in html.read_text()


def test_give_video_shows_the_overlay_and_the_instruction(run):
    out, record = run
    give, head = frames(out / "give.mp4"), frames(out / "head.mp4")
    assert record["give_video"]["frames"] == len(give) == len(head) == 25
    assert give.shape[1] > head.shape[1]                           # caption band
    late = -1                                                      # pointing, ray drawn
    changed = np.abs(give[late, :480].astype(int) - head[late].astype(int)).max(axis=2) > 60
    assert changed.sum() > 300                                     # skeleton + ray pixels
    assert (give[late, 480:] > 128).sum() > (give[0, 480:] > 128).sum()   # longer instruction
    assert (out / record["give_video"]["strip"]).exists()


def test_replay_opens_framed_on_the_scene(run):
    out, _ = run
    html = (out / "replay.html").read_text()
    messages = []
    for text in re.findall(r"base64,([A-Za-z0-9+/=]+)", html):
        try:
            messages.append(umsgpack.unpackb(base64.b64decode(text)))
        except (umsgpack.UnpackException, ValueError):
            continue                     # a data URL that is not a meshcat message
    x, y, z = REPLAY_CAMERA_POSITION
    camera = [m for m in messages if isinstance(m, dict)
              and m.get("path") == "/Cameras/default/rotated/<object>"]
    assert camera and camera[-1]["value"] == pytest.approx([x, z, -y])   # meshcat is y-up
    assert any(isinstance(m, dict) and m.get("type") == "set_target" for m in messages)


def test_ctrl_c_writes_the_record_and_exits_130(tmp_path):
    out = tmp_path / "run"
    process = subprocess.Popen(
        [sys.executable, "-m", "give_drake.simulate", "--out", str(out), "--duration", "30",
         *[arg for s in FAST_GESTURES for arg in ("--set", s)]],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen, deadline = b"", time.monotonic() + 300
    while b"0.3/30.0 sim s" not in seen and time.monotonic() < deadline:
        chunk = os.read(process.stderr.fileno(), 256)
        if not chunk:
            break
        seen += chunk
    process.send_signal(signal.SIGINT)
    stdout, _ = process.communicate(timeout=300)
    assert process.returncode == 130, seen[-2000:]
    assert b"Meshcat listening" not in seen          # no live server announced without --meshcat
    record = json.loads((out / "episode.json").read_text())
    assert record["interrupted"] is True and 0.3 <= record["sim_time_s"] < 30
    assert b"INTERRUPTED" in stdout
    assert (out / "replay.html").stat().st_size > 100_000
    video = frames(out / "head.mp4")
    assert len(video) == record["head_video"]["frames"] >= 3
    assert len(frames(out / "give.mp4")) == record["give_video"]["frames"]
