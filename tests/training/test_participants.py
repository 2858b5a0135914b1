"""Generated participants: seed ranges, the held-out grid's coverage, look distances."""

import numpy as np
import pytest

from give_drake.station.human_model import HAND_SCALE_RANGE
from give_drake.training.participants import (HELDOUT_SEED_BASE, TRAINING_SEEDS,
                                              demonstration_people, heldout_grid,
                                              heldout_participants, look_distance,
                                              person_from_seed, too_close_to_heldout,
                                              training_person)
from give_drake.training.participants import main as participants_main


def test_training_and_heldout_seeds_are_disjoint():
    grid = heldout_grid()
    assert all(p.seed >= HELDOUT_SEED_BASE and p.seed not in TRAINING_SEEDS for p in grid)
    with pytest.raises(ValueError, match="held-out grid"):
        training_person(grid[0].seed)
    assert training_person(5).participant.hand_scale == person_from_seed(5).participant.hand_scale


def test_the_grid_has_twelve_unseen_people_over_the_whole_ranges():
    grid = heldout_grid()
    assert len(grid) >= 12 and len({p.name for p in grid}) == len(grid)
    assert all(p.participant.split == "unseen" for p in grid)
    scales = sorted(p.participant.hand_scale for p in grid)
    assert scales[0] == HAND_SCALE_RANGE[0] and scales[-1] == HAND_SCALE_RANGE[1]
    assert np.all(np.diff(scales) > 0.04)                    # one person per scale stratum
    brightness = sorted(np.mean(p.participant.skin_rgba[:3]) for p in grid)
    assert brightness[0] < 0.2 and brightness[-1] > 0.8      # very dark to very light skin
    assert any(p.lighting.lights for p in grid) and any(not p.lighting.lights for p in grid)
    assert all(0.38 <= p.far_hand_offset[0] <= 0.52 for p in grid)
    again = heldout_grid()                                   # a function of the seeds only
    assert [p.participant for p in again] == [p.participant for p in grid]


def test_training_people_are_drawn_from_the_accepted_ranges():
    people = [training_person(seed) for seed in range(300)]
    scales = np.array([p.participant.hand_scale for p in people])
    lo, hi = HAND_SCALE_RANGE
    assert scales.min() >= lo and scales.max() <= hi
    assert (scales < lo + 0.05).sum() > 10 and (scales > hi - 0.05).sum() > 10   # the ends too
    for p in people:
        p.participant.validate()


def test_look_distance_and_the_heldout_margin():
    person = heldout_grid()[3].participant
    assert look_distance(person.skin_rgba, person.sleeve_rgba, person.hand_scale,
                         person.skin_rgba, person.sleeve_rgba, person.hand_scale) == 0.0
    assert too_close_to_heldout(person.skin_rgba, person.sleeve_rgba, person.hand_scale,
                                heldout_participants())
    far_sleeve = [1.0 - c for c in person.sleeve_rgba[:3]] + [1.0]
    assert look_distance(person.skin_rgba, far_sleeve, person.hand_scale, person.skin_rgba,
                         person.sleeve_rgba, person.hand_scale) > 0.5
    names = {p.name for p in heldout_participants()}
    assert {"unseen_1", "unseen_2"} <= names and "seen" not in names


def test_demonstration_people_are_stratified_and_away_from_the_heldout_people():
    people = demonstration_people(8)
    assert [p.name for p in people] == [f"demo_{i:02d}" for i in range(8)]
    assert all(p.split == "seen" for p in people)
    lo, hi = HAND_SCALE_RANGE
    scales = np.sort([p.hand_scale for p in people])      # one per stratum of width 0.075
    assert np.allclose(scales, lo + (hi - lo) * (np.arange(8) + 0.5) / 8, atol=1e-4)
    brightness = np.sort([np.mean(p.skin_rgba[:3]) for p in people])
    assert brightness[0] < 0.3 and brightness[-1] > 0.7      # dark to light skin
    heldout = heldout_participants()
    assert not any(too_close_to_heldout(p.skin_rgba, p.sleeve_rgba, p.hand_scale, heldout)
                   for p in people)
    assert demonstration_people(8) == people                 # a function of the seed only
    with pytest.raises(ValueError, match="count must be >= 1"):
        demonstration_people(0)


def test_the_shipped_demonstration_file_is_the_generator_output(tmp_path, capsys):
    from give_drake.common.paths import DIAGRAMS_DIR
    from give_drake.station.human_model import load_participants

    shipped = DIAGRAMS_DIR / "demo_participants.yaml"
    people = list(load_participants(shipped).values())
    assert people == demonstration_people(len(people))
    out = tmp_path / "people.yaml"
    assert participants_main(["--demonstration-people", "3", "--out", str(out)]) == 0
    assert list(load_participants(out).values()) == demonstration_people(3)
    assert "--demonstration-people 3" in out.read_text().splitlines()[3]
