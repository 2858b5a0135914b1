"""The target mark: the median end of the latest pointing run, kept after the gesture."""

import numpy as np
import pytest

from give_drake.prompt.config import VgpConfig
from give_drake.prompt.target_mark import TargetMarkMemory, marks_over_frames
from give_drake.prompt.vgp import draw_target_mark

FPS, HOLD, GAP, MIN_RAYS = 10.0, 5.0, 1.0, 3


def marks(ends):
    return marks_over_frames(ends, FPS, HOLD, GAP, MIN_RAYS)


def test_the_mark_is_the_runs_median_and_outlives_the_gesture():
    sweep_up = [(500.0, 300.0), (450.0, 350.0)]
    held = [(320.0 + d, 410.0 - d) for d in (-2, 1, 0, 2, -1, 0, 1)]
    sweep_down = [(360.0, 440.0), (420.0, 470.0)]
    ends = [None] * 5 + sweep_up + held + sweep_down + [None] * 30
    out = marks(ends)
    assert all(m is None for m in out[:7])                  # fewer than 3 rays so far
    assert out[7] is not None                               # from the third ray on
    np.testing.assert_allclose(out[-1], [320.0, 410.0], atol=2.0)   # the held part, not the sweeps
    last_ray = 5 + len(sweep_up) + len(held) + len(sweep_down) - 1
    assert all(np.array_equal(m, out[-1]) for m in out[last_ray:])


def test_the_mark_expires_hold_s_after_the_last_ray():
    ends = [(100.0, 100.0)] * 5 + [None] * 80
    out = marks(ends)
    assert out[4 + int(HOLD * FPS)] is not None
    assert out[4 + int(HOLD * FPS) + 1] is None


def test_a_stray_ray_after_the_run_does_not_replace_its_mark():
    ends = [(100.0, 100.0)] * 10 + [None] * 20 + [(600.0, 50.0)] + [None] * 10
    out = marks(ends)
    np.testing.assert_allclose(out[-1], [100.0, 100.0])


def test_a_new_run_replaces_the_mark_once_it_has_min_rays():
    ends = [(100.0, 100.0)] * 10 + [None] * 20 + [(400.0, 300.0)] * 4
    out = marks(ends)
    np.testing.assert_allclose(out[31], [100.0, 100.0])     # the new run has 2 rays
    np.testing.assert_allclose(out[32], [400.0, 300.0])


def test_short_breaks_stay_in_one_run():
    ends = ([(100.0, 100.0)] * 3 + [None] * int(GAP * FPS - 1)) * 3 + [(130.0, 100.0)]
    out = marks(ends)
    np.testing.assert_allclose(out[-1], [100.0, 100.0])     # 9 of 10 ends at 100


def test_a_frame_counts_once_and_bad_ends_are_skipped():
    memory = TargetMarkMemory().observe(0.1, (10.0, 20.0), GAP, MIN_RAYS)
    assert memory.observe(0.1, (10.0, 20.0), GAP, MIN_RAYS) is memory
    assert memory.observe(0.05, (99.0, 99.0), GAP, MIN_RAYS) is memory
    later = memory.observe(0.2, (np.nan, 5.0), GAP, MIN_RAYS)
    assert later.run == memory.run and later.last_frame_t == 0.2


def test_off_shows_nothing():
    memory = TargetMarkMemory()
    for k in range(10):
        memory = memory.observe(k / FPS, (50.0, 50.0), GAP, MIN_RAYS)
    assert memory.mark_px(1.0, 0.0, MIN_RAYS) is None
    assert memory.mark_px(1.0, HOLD, MIN_RAYS) is not None


def test_the_ring_is_drawn_around_the_mark_and_not_over_it():
    config = VgpConfig(target_mark_radius=10, target_mark_thickness=2)
    image = np.zeros((100, 120, 3), np.uint8)
    draw_target_mark(image, (60.0, 50.0), config)
    assert image[50, 60].sum() == 0                         # the centre (the object) stays
    assert image[50, 70].sum() > 0 and image[40, 60].sum() > 0
    untouched = np.zeros_like(image)
    draw_target_mark(untouched, None, config)
    assert not untouched.any()


@pytest.mark.parametrize("field, value", [("target_mark_hold_s", -1.0),
                                          ("target_mark_gap_s", 0.0),
                                          ("target_mark_min_rays", 0),
                                          ("target_mark_radius", 0)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"VgpConfig.{field}"):
        VgpConfig(**{field: value})
