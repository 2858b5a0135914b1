"""A tiny synthetic dataset in the collection's layout, for the flow-policy tests.

Written with the project's own EpisodeRecorder / LeRobotDatasetWriter: small
head and wrist videos (a bright square whose column follows the TCP's y), the
hand record and both ray end pixels, and the base / SIP instruction runs.
"""

from pathlib import Path

import numpy as np

from give_drake.common.dataset_keys import (HAND_CONFIDENCE, HAND_GESTURE, HAND_KEYPOINTS,
                                            HAND_PRESENT, HEAD, RAY_ADAPTIVE, RAY_FIXED_K, WRIST)
from give_drake.common.hand_types import GESTURES
from give_drake.datasets.lerobot_format import (EpisodeRecorder, LeRobotDatasetReader,
                                                LeRobotDatasetWriter, VideoSettings,
                                                scalar_feature, vector_feature, video_feature)

BASE = "Pick up the target object the human points at."
SIP = BASE + " Gesture: The human points at the target object. Task: Pick it up."
HEAD_HW, WRIST_HW = (48, 64), (24, 32)


def features(fps: float = 10.0, hand: bool = True) -> dict:
    video = VideoSettings()
    every = {HEAD: video_feature(*HEAD_HW, fps, video), WRIST: video_feature(*WRIST_HW, fps, video),
            "observation.state": vector_feature([f"s{i}" for i in range(14)]),
            "action": vector_feature([f"a{i}" for i in range(10)]),
            HAND_KEYPOINTS: vector_feature([f"k{i}" for i in range(42)]),
            HAND_CONFIDENCE: vector_feature([f"c{i}" for i in range(21)]),
            HAND_PRESENT: scalar_feature("int64"), HAND_GESTURE: scalar_feature("int64"),
            RAY_FIXED_K: vector_feature(["u", "v", "valid"]),
            RAY_ADAPTIVE: vector_feature(["u", "v", "valid"])}
    return every if hand else {k: v for k, v in every.items()
                               if not k.startswith(("hand.", "ray."))}


def _frame(k: int, n: int, e: int, hold: int = 0):
    s = max(k - hold, 0) / max(n - 1 - hold, 1)
    y = -0.3 + 0.3 * s + 0.05 * e
    head = np.full((*HEAD_HW, 3), 40, np.uint8)
    col = int(8 + 40 * s)
    head[20:28, col:col + 8] = 230
    wrist = np.full((*WRIST_HW, 3), 60 + 100 * e, np.uint8)
    keypoints = np.stack([np.linspace(50, 40, 21), np.linspace(10, 30, 21)], axis=1)
    action = np.array([0.6, y, 0.9, 1, 0, 0, 0, 1, 0, 0.1 - 0.06 * s], np.float32)
    values = {"observation.state": np.r_[np.zeros(7), np.full(6, s), [0.1]].astype(np.float32),
              "action": action, HAND_KEYPOINTS: keypoints.reshape(-1),
              HAND_CONFIDENCE: np.ones(21), HAND_PRESENT: 1,
              HAND_GESTURE: GESTURES.index("pointing"),
              RAY_FIXED_K: [20.0, 40.0, 1.0], RAY_ADAPTIVE: [col + 4.0, 24.0, 1.0]}
    return {HEAD: head, WRIST: wrist}, values


def write_dataset(root: Path, episodes: int = 2, frames: int = 20, hand: bool = True,
                  hold: int = 0) -> Path:
    """Without ``hand`` the hand record and rays are left out (an older collection); the
    demonstrator holds still, pointed at, for frames 0 .. ``hold``, then moves."""
    root = Path(root)
    writer = LeRobotDatasetWriter(root, features(hand=hand), 10.0, "r1_lite")
    for e in range(episodes):
        recorder = EpisodeRecorder(root.parent / f".staging{e}", features(hand=hand), 10.0)
        for k in range(frames):
            images, values = _frame(k, frames, e, hold)
            recorder.add_frame(images, values, BASE if k < frames // 2 else SIP)
        recorder.finish({"task": BASE, "instructions": {
            "base": [[0, BASE]], "sip": [[0, BASE], [frames // 2, SIP]]}})
        writer.add_episode(root.parent / f".staging{e}")
    return root


def open_reader(root: Path) -> LeRobotDatasetReader:
    return LeRobotDatasetReader(root)
