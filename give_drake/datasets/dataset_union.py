"""Several collected datasets read as one: their episodes end to end.

Training on demonstrations from separate collections (say the near-hand suite and
``diagrams/suites/collect_far_hand.yaml``) needs no copying: episode ``e`` of the
union is episode ``e - o_i`` of part ``i``, where ``o_i`` is the number of
episodes in the parts before it.  The union offers the reader methods the
training loops use (``episodes``, ``features``, ``fps``, ``episode_arrays``,
``episode_tasks``, ``decode_video``) and refuses parts that cannot share one
network: a different frame rate, a feature of another shape or dtype, or another
base instruction.  Features that only some parts have are left out, so a check
for a feature names what the union lacks.
"""

from __future__ import annotations

import bisect
from pathlib import Path

import numpy as np

from give_drake.datasets.lerobot_format import DatasetFormatError, LeRobotDatasetReader


class DatasetUnion:
    """The episodes of ``parts`` (LeRobotDatasetReaders), in order, as one dataset."""

    def __init__(self, parts: list[LeRobotDatasetReader]):
        if not parts:
            raise DatasetFormatError("a dataset union needs at least one dataset")
        self.parts = list(parts)
        self.root = Path(" + ".join(str(p.root) for p in self.parts))
        self.fps = self._common_fps()
        self.features = self._common_features()
        self._check_base_instruction()
        self.offsets = list(np.cumsum([0] + [p.num_episodes for p in self.parts]))
        self.episodes = [{**episode, "episode_index": self.offsets[i] + position}
                         for i, part in enumerate(self.parts)
                         for position, episode in enumerate(part.episodes)]

    @property
    def num_episodes(self) -> int:
        return len(self.episodes)

    @property
    def num_frames(self) -> int:
        return sum(p.num_frames for p in self.parts)

    def locate(self, episode_index: int) -> tuple[LeRobotDatasetReader, int]:
        """(part, its own episode index) of union episode ``episode_index``."""
        if not 0 <= episode_index < self.num_episodes:
            raise IndexError(f"episode {episode_index} not in 0..{self.num_episodes - 1}")
        i = bisect.bisect_right(self.offsets, episode_index) - 1
        return self.parts[i], episode_index - self.offsets[i]

    def episode_arrays(self, episode_index: int) -> dict[str, np.ndarray]:
        part, e = self.locate(episode_index)
        arrays = part.episode_arrays(e)
        return {k: v for k, v in arrays.items() if k in self.features}

    def episode_tasks(self, episode_index: int) -> list[str]:
        part, e = self.locate(episode_index)
        return part.episode_tasks(e)

    def decode_video(self, episode_index: int, key: str) -> np.ndarray:
        part, e = self.locate(episode_index)
        return part.decode_video(e, key)

    def _common_fps(self) -> float:
        first = self.parts[0]
        for part in self.parts[1:]:
            if part.fps != first.fps:
                raise DatasetFormatError(f"{part.root}: fps {part.fps:g} differs from "
                                         f"{first.root}'s {first.fps:g}; collect both at one --fps")
        return first.fps

    def _common_features(self) -> dict:
        first = self.parts[0]
        common = {}
        for key, feature in first.features.items():
            owners = [p for p in self.parts[1:] if key in p.features]
            if len(owners) < len(self.parts) - 1:
                continue
            for part in owners:
                other = part.features[key]
                if (other["dtype"], list(other["shape"])) != (feature["dtype"], list(feature["shape"])):
                    raise DatasetFormatError(
                        f"{part.root}: feature '{key}' is {other['dtype']} {other['shape']}, "
                        f"{first.root} has {feature['dtype']} {feature['shape']}")
            common[key] = feature
        return common

    def _check_base_instruction(self) -> None:
        tasks = [(p, p.episodes[0].get("task")) for p in self.parts if p.episodes]
        for part, task in tasks[1:]:
            if task != tasks[0][1]:
                raise DatasetFormatError(f"{part.root}: base instruction '{task}' differs from "
                                         f"{tasks[0][0].root}'s '{tasks[0][1]}'")


def open_datasets(roots: list[Path]) -> LeRobotDatasetReader | DatasetUnion:
    """One reader for one folder, their union for several."""
    readers = [LeRobotDatasetReader(Path(r)) for r in roots]
    return readers[0] if len(readers) == 1 else DatasetUnion(readers)
