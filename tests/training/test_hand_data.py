"""Synthetic hand data: camera maths, crops, generated samples, held-out frames."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from give_drake.perception.hand_net import keypoint_box
from give_drake.training.hand_data import (CROP_STORE, GESTURE_LABELS, HandDataConfig,
                                           _training_look, apply_affine, crop_square,
                                           dataset_tag, generate_frames, hand_is_present,
                                           inside_image, invert_affine, project, render_heldout,
                                           stack_samples)
from give_drake.training.participants import (HELDOUT_MARGIN, heldout_participants,
                                              look_distance)

K = np.array([[300.0, 0, 319.5], [0, 300.0, 239.5], [0, 0, 1]])


def test_projection_is_a_pinhole_with_the_camera_pose():
    X_WC = RigidTransform(RollPitchYaw(0, 0, np.pi / 2), [1.0, 2.0, 0.5])
    p_C = np.array([[0.1, -0.2, 2.0], [0.0, 0.0, 1.0]])
    p_W = (X_WC.rotation().matrix() @ p_C.T).T + X_WC.translation()
    uv, back = project(p_W, X_WC, K)
    assert np.allclose(back, p_C)
    assert np.allclose(uv, [[319.5 + 15.0, 239.5 - 30.0], [319.5, 239.5]])
    behind = np.array([[0.0, 0.0, -1.0]])
    assert not inside_image(*project(behind, RigidTransform(), K)).any()


def test_presence_needs_eleven_keypoints_inside_the_image():
    p_C = np.tile([0.0, 0.0, 1.0], (21, 1))
    uv = np.tile([100.0, 100.0], (21, 1))
    assert hand_is_present(uv, p_C)
    uv[:11] = [-5.0, 100.0]
    assert not hand_is_present(uv, p_C)


def test_crop_square_maps_points_with_its_affine():
    image = np.zeros((480, 640, 3), np.uint8)
    image[100, 200] = 255
    crop, A = crop_square(image, [210.0, 95.0], 60.0, 120, angle_rad=0.4)
    u, v = apply_affine(A, np.array([[200.0, 100.0]]))[0]
    ys, xs = np.nonzero(crop[:, :, 0])
    assert np.hypot(xs.mean() - u, ys.mean() - v) < 1.5
    assert np.allclose(apply_affine(invert_affine(A), np.array([[u, v]])), [[200.0, 100.0]])
    center, extent = keypoint_box(np.array([[0.0, 0.0], [5.0, 3.0]]))
    assert extent == 24.0                                  # the floor on small boxes


def test_training_looks_keep_away_from_every_heldout_person():
    rng = np.random.default_rng(0)
    heldout = heldout_participants()
    assert len(heldout) >= 14                       # the grid and participants.yaml's unseen
    for scale in (0.7, 0.88, 1.12, 1.3):            # at the held-out people's own scales too
        for _ in range(100):
            skin, sleeve = _training_look(rng, scale, heldout)
            assert min(look_distance(skin, sleeve, scale, p.skin_rgba, p.sleeve_rgba,
                                     p.hand_scale) for p in heldout) >= HELDOUT_MARGIN


def test_training_data_refuses_heldout_seeds(tmp_path):
    with pytest.raises(ValueError, match="outside the training seeds"):
        next(generate_frames(HandDataConfig(), 1, seed=1_000_001, work_dir=tmp_path))


def test_dataset_tag_follows_the_config():
    assert dataset_tag(HandDataConfig()) == dataset_tag(HandDataConfig())
    assert dataset_tag(HandDataConfig(num_frames=10)) != dataset_tag(HandDataConfig())


def test_generated_samples_have_consistent_labels(tmp_path):
    config = HandDataConfig(no_hand_fraction=0.0, frames_per_look=2, frames_per_lighting=2)
    data = stack_samples(list(generate_frames(config, 4, seed=3, work_dir=tmp_path)))
    assert data["small"].shape == (4, 120, 160, 3) and data["small"].dtype == np.uint8
    assert data["crop"].shape == (4, CROP_STORE, CROP_STORE, 3)
    assert data["keypoints_px"].shape == (4, 21, 2) and data["present"].all()
    for i in range(4):
        cx, cy, side = data["crop_box"][i]
        kp = (data["keypoints_px"][i] - [cx, cy]) * CROP_STORE / side + (CROP_STORE - 1) / 2
        assert kp.min() > 0 and kp.max() < CROP_STORE      # the hand lies inside its crop
        assert data["crop"][i].std() > 5 and GESTURE_LABELS[data["gesture"][i]] != "none"
        assert (data["keypoints_camera"][i][:, 2] > 0.25).all()


def test_heldout_frames_follow_the_actor_timeline():
    frames = render_heldout("unseen_2", 12, seed=1)
    assert len(frames) == 12 and all(f.rgb.shape == (480, 640, 3) for f in frames)
    assert all(f.participant == "unseen_2" and f.episode == 0 for f in frames)
    phases = [f.phase for f in frames]
    assert phases[0] in ("RELAXED", "RAISING")
    for f in frames:
        assert f.present
        if f.phase == "POINTING" and f.settled:
            assert f.true_gesture == "pointing"
        if f.phase in ("PALM_OPEN", "DONE"):
            assert f.true_gesture == "open_palm"


def test_held_pose_fraction_sets_the_share_of_settled_actor_segments():
    from give_drake.training.hand_data import HandDataConfig, PoseSampler

    def held_share(fraction, draws=3000):
        sampler = PoseSampler(None, HandDataConfig(held_pose_fraction=fraction),
                              np.random.default_rng(3))
        segments = [sampler._segment() for _ in range(draws)]
        return np.mean([start == end and start != "relaxed" for start, end in segments])

    assert abs(held_share(None) - 1 / 3) < 0.03          # the six segments alike
    assert abs(held_share(0.7) - 0.7) < 0.03
    assert held_share(1.0) == 1.0 and held_share(0.0) == 0.0
