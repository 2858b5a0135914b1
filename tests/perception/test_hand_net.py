"""The hand networks: shapes, soft-argmax, crops, shipped weights, detector and tracker."""

import numpy as np
import pytest
import torch

from give_drake.training.hand_data import StationRenderer
from give_drake.perception.hand_net import (CROP_SIZE, HEATMAP_SIZE, HandDetector, HandNet, HandTracker,
                                 TrackerThresholds,
                                 KeypointNet, cells_to_crop, count_parameters, crop_affine,
                                 crop_frame, crop_to_cells, keypoint_box, keypoint_confidence,
                                 load_networks, save_weights, soft_argmax, to_tensor)
from give_drake.common.paths import MODELS_DIR
from give_drake.common.weights_manifest import WeightsFileError, record_weights

WEIGHTS = MODELS_DIR / "hand_net.pt"


def test_network_shapes_and_sizes():
    detector, keypoint_net = HandDetector().eval(), KeypointNet().eval()
    with torch.no_grad():
        assert detector(torch.zeros(2, 3, 120, 160)).shape == (2, 4, 30, 40)
        heatmaps, presence = keypoint_net(torch.zeros(2, 3, CROP_SIZE, CROP_SIZE))
    assert heatmaps.shape == (2, 21, HEATMAP_SIZE, HEATMAP_SIZE) and presence.shape == (2,)
    assert count_parameters(detector) < 300_000
    assert 1_000_000 <= count_parameters(keypoint_net) <= 2_000_000


def test_soft_argmax_finds_a_peak_and_its_confidence():
    logits = torch.full((1, 21, HEATMAP_SIZE, HEATMAP_SIZE), -30.0)
    logits[0, :, 7, 20] = 30.0                               # row 7, column 20
    xy, prob = soft_argmax(logits)
    assert torch.allclose(xy[0], torch.tensor([20.0, 7.0]).expand(21, 2), atol=1e-4)
    assert torch.allclose(keypoint_confidence(prob, xy), torch.ones(1, 21), atol=1e-4)
    flat = torch.zeros(1, 21, HEATMAP_SIZE, HEATMAP_SIZE)
    xy, prob = soft_argmax(flat)
    assert torch.allclose(xy, torch.full_like(xy, (HEATMAP_SIZE - 1) / 2))
    assert keypoint_confidence(prob, xy).max() < 0.02


def test_crop_geometry_round_trips():
    points = np.array([[10.0, 20.0], [300.5, 200.25]])
    assert np.allclose(cells_to_crop(crop_to_cells(points)), points)
    A = crop_affine([320.0, 240.0], 100.0)
    assert np.allclose(A[:, :2] @ [320.0, 240.0] + A[:, 2], [(CROP_SIZE - 1) / 2] * 2)
    image = np.zeros((480, 640, 3), np.uint8)
    image[235:246, 315:326] = 255                            # a white square centred at (320, 240)
    crop, _ = crop_frame(image, [320.0, 240.0], 64.0)
    ys, xs = np.nonzero(crop[:, :, 0] > 128)
    assert abs(xs.mean() - 63.5) < 1.0 and abs(ys.mean() - 63.5) < 1.0
    center, extent = keypoint_box(np.array([[0.0, 0.0], [40.0, 10.0]]))
    assert np.allclose(center, [20, 5]) and extent == 40.0


def test_to_tensor_normalises_and_orders_channels():
    x = to_tensor(np.full((4, 5, 3), 255, np.uint8))
    assert x.shape == (1, 3, 4, 5) and torch.allclose(x, torch.full_like(x, 2.0))


def test_shipped_weights_are_small_fp16_and_load_with_weights_only():
    assert WEIGHTS.is_file()
    shipped = sum(p.stat().st_size for p in MODELS_DIR.glob("*.pt"))
    assert shipped < 25e6 and WEIGHTS.stat().st_size < 8e6
    data = torch.load(WEIGHTS, weights_only=True)
    floats = [v for part in ("detector", "keypoints") for v in data[part].values()
              if v.is_floating_point()]
    assert floats and all(v.dtype == torch.float16 for v in floats)
    detector, keypoint_net, meta = load_networks(WEIGHTS)
    assert not detector.training and not keypoint_net.training and meta["crop_size"] == CROP_SIZE


def test_bad_weight_files_are_refused(tmp_path):
    with pytest.raises(WeightsFileError, match="weights file not found"):
        load_networks(tmp_path / "none.pt")
    torch.save({"something": torch.zeros(1)}, tmp_path / "bad.pt")
    record_weights(tmp_path / "bad.pt")             # listed, but not the hand networks
    with pytest.raises(WeightsFileError, match="not a hand-net weights file"):
        load_networks(tmp_path / "bad.pt")
    save_weights(tmp_path / "fresh.pt", HandDetector(), KeypointNet(), {"crop_size": CROP_SIZE})
    assert load_networks(tmp_path / "fresh.pt")[2]["crop_size"] == CROP_SIZE


@pytest.fixture(scope="module")
def scene():
    """A rendered frame of an unseen participant pointing, with its true keypoints."""
    from give_drake.diagram.builder import target_position
    from give_drake.station.human_actor import HumanActorConfig

    renderer = StationRenderer(participant_name="unseen_2")
    actor = renderer.make_actor(HumanActorConfig(), target_position(renderer.scenario), seed=11)
    renderer.set_human(actor.pose_positions("pointing"))
    uv, _ = renderer.keypoints()
    return renderer.render(), uv


def test_detector_finds_the_hand_in_the_full_frame(scene):
    rgb, uv = scene
    net = HandNet(WEIGHTS)
    center, extent = keypoint_box(uv)
    detection = net.detect(rgb)
    assert detection.score > 0.5
    assert np.linalg.norm(detection.center - center) < 0.3 * extent
    assert 0.67 < detection.extent / extent < 1.5
    assert net.detect(np.zeros_like(rgb)).score < 0.3


def test_keypoint_net_on_a_crop_and_the_tracker(scene):
    rgb, uv = scene
    net = HandNet(WEIGHTS)
    center, extent = keypoint_box(uv)
    estimate = net.keypoints(rgb, center + [5.0, -4.0], extent * 1.1)
    assert estimate.presence > 0.9
    assert np.mean(np.linalg.norm(estimate.keypoints_px - uv, axis=1)) < 5.0
    assert estimate.confidence.shape == (21,) and estimate.confidence.mean() > 0.3
    tracker = HandTracker(net)
    first = tracker.step(rgb)
    assert first.present and first.detected
    second = tracker.step(rgb, first.box)
    assert second.present and not second.detected
    assert np.mean(np.linalg.norm(second.keypoints_px - uv, axis=1)) < 5.0
    lost = tracker.step(np.zeros_like(rgb), second.box)     # tracking fails -> re-detection
    assert not lost.present and lost.detected and lost.box is None


def test_fused_batch_norms_give_the_same_outputs():
    from give_drake.perception.hand_net import fuse_batch_norms
    torch.manual_seed(0)
    net = KeypointNet()
    net.train()
    with torch.no_grad():                      # non-trivial running statistics
        for _ in range(3):
            net(torch.randn(4, 3, CROP_SIZE, CROP_SIZE))
    net.eval()
    x = torch.randn(2, 3, CROP_SIZE, CROP_SIZE)
    with torch.no_grad():
        expected = net(x)
        fused = fuse_batch_norms(net)
        got = fused(x)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    assert torch.allclose(expected[0], got[0], atol=1e-3)
    assert torch.allclose(expected[1], got[1], atol=1e-3)


def test_a_detection_frame_is_read_again_from_a_crop_around_its_own_keypoints(scene):
    """refine_passes (one by default): the detector's box is coarse for a small far
    hand, so the keypoints of a fresh track come from a second crop centred on the
    first pass's keypoints; tracked frames crop once."""
    rgb, _ = scene
    net = HandNet(WEIGHTS)
    crops = []
    original = net.keypoints

    def recording(image, center, extent):
        crops.append((np.array(center, float), float(extent)))
        return original(image, center, extent)

    net.keypoints = recording
    tracker = HandTracker(net)
    assert tracker.t.refine_passes == 1
    first = tracker.step(rgb)
    assert first.detected and len(crops) == 2
    detection = net.detect(rgb)
    np.testing.assert_allclose(crops[0][0], detection.center)
    first_pass = original(rgb, *crops[0])
    center, extent = keypoint_box(first_pass.keypoints_px)
    np.testing.assert_allclose(crops[1][0], center)
    assert crops[1][1] == pytest.approx(extent)
    np.testing.assert_allclose(first.keypoints_px, original(rgb, center, extent).keypoints_px)
    crops.clear()
    assert not tracker.step(rgb, first.box).detected and len(crops) == 1
    crops.clear()
    HandTracker(net, TrackerThresholds(refine_passes=0)).step(rgb)
    assert len(crops) == 1


def test_a_tracked_hand_that_moved_within_its_crop_is_read_again_from_a_recentred_crop(scene):
    rgb, uv = scene
    net = HandNet(WEIGHTS)
    crops = []
    original = net.keypoints

    def recording(image, center, extent):
        crops.append(np.array(center, float))
        return original(image, center, extent)

    net.keypoints = recording
    tracker = HandTracker(net)
    center, extent = keypoint_box(original(rgb, *keypoint_box(uv)).keypoints_px)
    steady = tracker.step(rgb, (center, extent))
    assert not steady.detected and len(crops) == 1          # the hand is where it was
    crops.clear()
    stale = (center + [0.4 * extent, 0.0], extent)           # as if the hand moved left
    moved = tracker.step(rgb, stale)
    assert not moved.detected and len(crops) == 2
    first_center, _ = keypoint_box(original(rgb, *stale).keypoints_px)
    np.testing.assert_allclose(crops[1], first_center)
    assert np.mean(np.linalg.norm(moved.keypoints_px - uv, axis=1)) < 5.0
    crops.clear()
    HandTracker(net, TrackerThresholds(recrop_shift=10.0, recrop_scale=10.0)).step(rgb, stale)
    assert len(crops) == 1
