"""Several datasets read as one (training on near- and far-hand collections together)."""

import json
import shutil

import numpy as np
import pytest

from flow_dataset import write_dataset
from give_drake.common.dataset_keys import HAND_KEYPOINTS, HEAD, STATE, WRIST
from give_drake.datasets.dataset_union import DatasetUnion, open_datasets
from give_drake.datasets.lerobot_format import DatasetFormatError, LeRobotDatasetReader


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    root = tmp_path_factory.mktemp("union")
    return (write_dataset(root / "near", episodes=2, frames=12),
            write_dataset(root / "far", episodes=2, frames=8))


def test_episodes_run_end_to_end_and_map_to_their_part(parts):
    near, far = (LeRobotDatasetReader(p) for p in parts)
    union = open_datasets(list(parts))
    assert isinstance(union, DatasetUnion)
    assert union.num_episodes == 4 and union.num_frames == 2 * 12 + 2 * 8
    assert [e["episode_index"] for e in union.episodes] == [0, 1, 2, 3]
    assert [e["length"] for e in union.episodes] == [12, 12, 8, 8]
    for e, (reader, own) in enumerate([(near, 0), (near, 1), (far, 0), (far, 1)]):
        np.testing.assert_array_equal(union.episode_arrays(e)[STATE],
                                      reader.episode_arrays(own)[STATE])
        np.testing.assert_array_equal(union.decode_video(e, WRIST), reader.decode_video(own, WRIST))
        assert union.episode_tasks(e) == reader.episode_tasks(own)
    assert union.fps == 10.0 and set(union.features) == set(near.features)
    assert [p.num_episodes for p in union.parts] == [2, 2]
    with pytest.raises(IndexError):
        union.locate(4)


def test_one_folder_opens_the_plain_reader(parts):
    assert isinstance(open_datasets([parts[0]]), LeRobotDatasetReader)


def test_features_only_some_parts_have_are_left_out(parts, tmp_path):
    older = write_dataset(tmp_path / "older", episodes=1, frames=6, hand=False)
    union = open_datasets([parts[0], older])
    assert HEAD in union.features and HAND_KEYPOINTS not in union.features
    assert HAND_KEYPOINTS not in union.episode_arrays(0)


def _copy_with(src, dst, edit):
    shutil.copytree(src, dst)
    edit(dst)
    return dst


def test_parts_that_cannot_share_one_network_are_refused(parts, tmp_path):
    def other_fps(root):
        info = json.loads((root / "meta" / "info.json").read_text())
        (root / "meta" / "info.json").write_text(json.dumps({**info, "fps": 15.0}))

    def other_task(root):
        path = root / "meta" / "episodes.jsonl"
        rows = [json.loads(line) for line in path.read_text().splitlines()]
        path.write_text("".join(json.dumps({**r, "task": "Wave."}) + "\n" for r in rows))

    fast = _copy_with(parts[1], tmp_path / "fast", other_fps)
    with pytest.raises(DatasetFormatError, match=r"fast: fps 15 differs"):
        open_datasets([parts[0], fast])
    waving = _copy_with(parts[1], tmp_path / "waving", other_task)
    with pytest.raises(DatasetFormatError, match=r"waving: base instruction 'Wave.'"):
        open_datasets([parts[0], waving])
    with pytest.raises(DatasetFormatError, match="at least one"):
        DatasetUnion([])
