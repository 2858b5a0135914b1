"""Weight files are checked against their manifest: corrupt, truncated, unlisted, missing."""

import json
import shutil

import pytest
import torch

from give_drake.perception.hand_net import load_networks
from give_drake.common.paths import MODELS_DIR
from give_drake.common.weights_manifest import (MANIFEST_NAME, WeightsFileError,
                                                    check_weights, file_digest, record_weights)

SHIPPED = MODELS_DIR / "hand_net.pt"


@pytest.fixture
def copy(tmp_path):
    """The shipped weights and their manifest in a scratch folder."""
    shutil.copy(SHIPPED, tmp_path / "hand_net.pt")
    shutil.copy(MODELS_DIR / MANIFEST_NAME, tmp_path / MANIFEST_NAME)
    return tmp_path / "hand_net.pt"


def tensor_byte_offset(path) -> int:
    """Offset of a byte inside a stored tensor (the middle of the largest one)."""
    data = path.read_bytes()
    state = torch.load(path, weights_only=True)["keypoints"]
    largest = max(state.values(), key=lambda v: v.numel())
    needle = largest.flatten()[1000:1016].numpy().tobytes()
    offset = data.find(needle)
    assert offset > 0
    return offset + 8


def test_the_shipped_weights_match_their_manifest():
    check_weights(SHIPPED)
    entry = json.loads((MODELS_DIR / MANIFEST_NAME).read_text())["files"]["hand_net.pt"]
    assert entry == file_digest(SHIPPED) and len(entry["sha256"]) == 64


def test_one_corrupted_byte_inside_a_tensor_is_refused(copy):
    data = bytearray(copy.read_bytes())
    offset = tensor_byte_offset(copy)
    data[offset] ^= 0x5A
    copy.write_bytes(bytes(data))
    # Without the manifest this file would load (a silently wrong network): torch
    # has no checksum over tensor data.
    torch.load(copy, weights_only=True)
    with pytest.raises(WeightsFileError) as error:
        load_networks(copy)
    message = str(error.value)
    assert str(copy) in message and "SHA-256 differs" in message and "train_hand" in message
    assert "\n" not in message and "weights_only" not in message


@pytest.mark.parametrize("keep", [0, 100, 2_000_000])
def test_truncated_files_are_refused_in_one_line(copy, keep):
    copy.write_bytes(copy.read_bytes()[:keep])
    with pytest.raises(WeightsFileError, match="truncated or replaced") as error:
        load_networks(copy)
    assert "\n" not in str(error.value) and "weights_only" not in str(error.value)


def test_garbled_file_listed_in_its_manifest_gives_one_line_without_unsafe_advice(tmp_path):
    path = tmp_path / "hand_net.pt"
    path.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 40)
    record_weights(path)
    with pytest.raises(WeightsFileError, match="not a readable hand-net weights file") as error:
        load_networks(path)
    assert "\n" not in str(error.value) and "weights_only" not in str(error.value)


def test_missing_manifest_unlisted_file_and_bad_manifest(copy):
    other = copy.with_name("other.pt")
    shutil.copy(copy, other)
    with pytest.raises(WeightsFileError, match="other.pt: not listed in"):
        check_weights(other)
    (copy.parent / MANIFEST_NAME).write_text("{not json")
    with pytest.raises(WeightsFileError, match="not a readable weights manifest"):
        check_weights(copy)
    (copy.parent / MANIFEST_NAME).unlink()
    with pytest.raises(WeightsFileError, match=f"no {MANIFEST_NAME} beside it"):
        check_weights(copy)


def test_record_weights_keeps_other_entries(copy):
    other = copy.with_name("other.pt")
    other.write_bytes(b"x" * 10)
    shipped = set(json.loads((copy.parent / MANIFEST_NAME).read_text())["files"])
    record_weights(other)
    files = json.loads((copy.parent / MANIFEST_NAME).read_text())["files"]
    assert "hand_net.pt" in shipped
    assert set(files) == shipped | {"other.pt"} and files["other.pt"]["bytes"] == 10
    check_weights(copy)
    check_weights(other)


def test_simulate_with_corrupt_weights_exits_2_with_one_line(copy, tmp_path, capsys):
    from give_drake import simulate
    from give_drake.common.paths import DEFAULT_SCENARIO

    copy.write_bytes(copy.read_bytes()[:-10])
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(DEFAULT_SCENARIO.read_text()
                        + f"\nperception:\n  backend: learned\n  weights: {copy}\n")
    assert simulate.main(["--scenario", str(scenario), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(copy) in err and "truncated" in err
    assert "weights_only" not in err


def test_train_hand_refuses_corrupt_resume_weights_before_rendering(copy, capsys):
    from give_drake import train_hand

    copy.write_bytes(copy.read_bytes()[:-10])
    assert train_hand.main(["--resume", str(copy), "--frames", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(copy) in err


def test_train_hand_writes_a_new_run_folder_by_default_and_help_names_the_program(capsys):
    from give_drake import train_hand
    from give_drake.common.paths import REPO_ROOT

    args = train_hand.parse_args([])
    assert args.out.parent.parent == REPO_ROOT / "runs" and args.out.parent.name.startswith(
        "train_hand-") and not args.out.parent.exists()
    assert train_hand.parse_args(["--out", "models/hand_net.pt"]).out.as_posix() == \
        "models/hand_net.pt"
    with pytest.raises(SystemExit):
        train_hand.parse_args(["--help"])
    shown = capsys.readouterr().out
    assert shown.startswith("usage: python -m give_drake.train_hand")
    assert "runs/train_hand-<time>/hand_net.pt" in shown and "(default: 8000)" in shown


@pytest.mark.parametrize("argv, named", [
    (["--far-hand-fraction", "1.5"], "--far-hand-fraction"),
    (["--actor-pose-fraction", "-0.1"], "--actor-pose-fraction"),
    (["--parts", "keypoints"], "--resume"),
])
def test_train_hand_refuses_bad_pose_mix_and_parts_before_rendering(argv, named, tmp_path,
                                                                    capsys):
    from give_drake import train_hand

    assert train_hand.main([*argv, "--frames", "1", "--out", str(tmp_path / "w.pt")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err
    assert not (tmp_path / "w.pt").exists()


def test_every_shipped_weight_file_is_listed_and_all_fit_in_25_mb():
    listed = json.loads((MODELS_DIR / MANIFEST_NAME).read_text())["files"]
    shipped = sorted(p.name for p in MODELS_DIR.glob("*.pt"))
    assert shipped == sorted(listed)
    for name in shipped:
        check_weights(MODELS_DIR / name)
    assert sum((MODELS_DIR / n).stat().st_size for n in shipped) <= 25 * 2**20
