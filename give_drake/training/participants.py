"""Generated participants: who the hand networks train on, and who they are judged on.

A generated person is a ``Participant`` (hand scale, skin tone, sleeve colour)
plus what the station shows around them: the lighting of the head-camera
renders and where they hold the hand (the near pointing position and the
far-hand offset of the paper's appendix C).  Every attribute is drawn from a
numpy generator, so a person is a function of one integer seed:

  * hand scale over the whole accepted range ``HAND_SCALE_RANGE`` (0.7 ... 1.3),
    drawn as 0.7 + 0.6 b with b ~ Beta(0.8, 0.8) (the ends a little more often
    than the middle: the smallest and largest hands are the hard ones);
  * skin tone on the line from a light to a very dark tone,
    rgb = (1 - t) light + t dark, t ~ U(0, 1), plus a warm / cool shift of up to 0.03 and
    N(0, 0.02) per channel;
  * sleeve colour uniform in the RGB cube [0.03, 0.95]^3;
  * lighting: the station's default half the time, otherwise one to three
    directional lights in the camera frame (mostly from behind the camera,
    tinted, intensity 0.45 ... 1.3) and a random background colour;
  * pointing wrist position: the scenario's default + N(0, (4, 6, 4) cm); far-hand
    offset (0.38 ... 0.52, -0.06 ... 0.06, 0.10 ... 0.20) m, its height capped so
    that the far pointing wrist stays at or below z = 1.15 m (higher, the
    pointing hand leaves the top of the head camera's image).

Seeds are split so that training never draws a held-out person:
``TRAINING_SEEDS`` = [0, 10^6) feed the training renders, ``HELDOUT_SEED_BASE``
= 10^6 and up the held-out grid.  The grid (``heldout_grid``) is stratified so
that it covers the ranges: person i of n gets hand scale
0.7 + 0.6 pi(i) / (n - 1) and skin parameter t = sigma(i) / (n - 1) for two
fixed permutations pi, sigma (drawn from ``HELDOUT_SEED_BASE``), so both ends of
both ranges are always in it; everything else comes from the person's own seed.
``too_close_to_heldout`` lets the training renders redraw a look that lands
near a held-out person in the joint (skin, sleeve, scale) space.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from give_drake.station.human_model import HAND_SCALE_RANGE, Participant

TRAINING_SEEDS = range(0, 1_000_000)
HELDOUT_SEED_BASE = 1_000_000
HELDOUT_GRID_SIZE = 12
LIGHT_SKIN = np.array([0.98, 0.84, 0.74])
DARK_SKIN = np.array([0.20, 0.12, 0.07])
DEFAULT_POINTING_W = (1.10, -0.15, 1.00)
HELDOUT_MARGIN = 0.10              # joint (skin, sleeve, scale) distance a training look keeps
FAR_WRIST_TOP_Z = 1.15             # highest far-hand pointing wrist that the head camera sees


@dc.dataclass
class DirectionalLight:
    """One light in the camera frame (Drake's RenderEngineVtk LightParameter)."""

    direction: list[float]
    rgb: list[float]
    intensity: float


@dc.dataclass
class Lighting:
    """The head camera's lights; no lights = the render engine's default."""

    lights: list[DirectionalLight] = dc.field(default_factory=list)
    background_rgb: list[float] | None = None

    def render_params(self):
        """The RenderEngineVtkParams of this lighting."""
        from pydrake.geometry import LightParameter, RenderEngineVtkParams, Rgba

        if not self.lights:
            return RenderEngineVtkParams()
        lights = [LightParameter(type="directional", color=Rgba(*light.rgb, 1.0),
                                 intensity=light.intensity, direction=light.direction,
                                 frame="camera") for light in self.lights]
        return RenderEngineVtkParams(lights=lights, default_clear_color=self.background_rgb)


@dc.dataclass
class Person:
    """A generated participant and the station around them."""

    participant: Participant
    lighting: Lighting
    pointing_position_W: list[float]
    far_hand_offset: list[float]
    seed: int

    @property
    def name(self) -> str:
        return self.participant.name


# --- one attribute each -------------------------------------------------------------

def draw_hand_scale(rng) -> float:
    lo, hi = HAND_SCALE_RANGE
    return float(lo + (hi - lo) * rng.beta(0.8, 0.8))


def skin_from_parameter(t: float, rng) -> list[float]:
    """A skin tone at ``t`` in [0, 1] (0 light, 1 very dark) with a random shift."""
    warm = rng.uniform(-0.03, 0.03) * np.array([1.0, 0.0, -1.0])
    rgb = (1 - t) * LIGHT_SKIN + t * DARK_SKIN + warm + rng.normal(0, 0.02, 3)
    return [*np.clip(rgb, 0.03, 1.0).tolist(), 1.0]


def draw_skin(rng) -> list[float]:
    return skin_from_parameter(float(rng.uniform(0, 1)), rng)


def draw_sleeve(rng) -> list[float]:
    return [*rng.uniform(0.03, 0.95, 3).tolist(), 1.0]


def draw_lighting(rng) -> Lighting:
    if rng.uniform() < 0.5:
        return Lighting()
    lights = []
    for k in range(int(rng.integers(1, 4))):
        direction = rng.normal(0, 1, 3)
        direction[2] = abs(direction[2]) + 0.3           # mostly from behind the camera
        direction /= np.linalg.norm(direction)
        tint = np.clip(1 - rng.uniform(0, 0.3, 3), 0, 1)
        lights.append(DirectionalLight(direction.tolist(), tint.tolist(),
                                       float(rng.uniform(0.45, 1.3) / (1 + 0.5 * k))))
    return Lighting(lights, rng.uniform(0.2, 1.0, 3).tolist())


def draw_pointing_position(rng) -> list[float]:
    return (np.array(DEFAULT_POINTING_W) + rng.normal(0, [0.04, 0.06, 0.04])).tolist()


def draw_far_hand_offset(rng) -> list[float]:
    return [float(rng.uniform(0.38, 0.52)), float(rng.uniform(-0.06, 0.06)),
            float(rng.uniform(0.10, 0.20))]


# --- people -------------------------------------------------------------------------

def person_from_seed(seed: int, name: str | None = None, split: str = "seen",
                     hand_scale: float | None = None, skin_t: float | None = None) -> Person:
    """The person of ``seed``; ``hand_scale`` / ``skin_t`` fix those attributes."""
    rng = np.random.default_rng(seed)
    scale = draw_hand_scale(rng) if hand_scale is None else float(hand_scale)
    skin = draw_skin(rng) if skin_t is None else skin_from_parameter(skin_t, rng)
    participant = Participant(name=name or f"person_{seed}", split=split,
                              hand_scale=round(scale, 4), skin_rgba=skin,
                              sleeve_rgba=draw_sleeve(rng))
    participant.validate()
    lighting, pointing = draw_lighting(rng), draw_pointing_position(rng)
    far = draw_far_hand_offset(rng)
    far[2] = min(far[2], FAR_WRIST_TOP_Z - pointing[2])     # the far hand stays in view
    return Person(participant, lighting, pointing, far, seed)


def training_person(seed: int) -> Person:
    """A person from the training seed range (raises outside it)."""
    if seed not in TRAINING_SEEDS:
        raise ValueError(f"training seed {seed} outside [{TRAINING_SEEDS.start}, "
                         f"{TRAINING_SEEDS.stop}): those seeds are the held-out grid's")
    return person_from_seed(seed)


def heldout_grid(count: int = HELDOUT_GRID_SIZE) -> list[Person]:
    """The held-out people (module docstring): stratified scale and skin tone."""
    if count < 2:
        raise ValueError(f"heldout_grid: count must be >= 2, got {count}")
    order = np.random.default_rng(HELDOUT_SEED_BASE)
    scale_rank, skin_rank = order.permutation(count), order.permutation(count)
    lo, hi = HAND_SCALE_RANGE
    return [person_from_seed(HELDOUT_SEED_BASE + 1 + i, name=f"grid_{i:02d}", split="unseen",
                             hand_scale=lo + (hi - lo) * scale_rank[i] / (count - 1),
                             skin_t=float(skin_rank[i] / (count - 1)))
            for i in range(count)]


def look_distance(skin_a, sleeve_a, scale_a: float, skin_b, sleeve_b, scale_b: float) -> float:
    """d = sqrt(|skin_a - skin_b|^2 + |sleeve_a - sleeve_b|^2 + ((scale_a - scale_b) / 0.6)^2)
    on the RGB parts of the colours."""
    lo, hi = HAND_SCALE_RANGE
    d_skin = np.asarray(skin_a[:3]) - np.asarray(skin_b[:3])
    d_sleeve = np.asarray(sleeve_a[:3]) - np.asarray(sleeve_b[:3])
    d_scale = (scale_a - scale_b) / (hi - lo)
    return float(np.sqrt(d_skin @ d_skin + d_sleeve @ d_sleeve + d_scale ** 2))


def too_close_to_heldout(skin, sleeve, scale: float, heldout: list[Participant],
                         margin: float = HELDOUT_MARGIN) -> bool:
    return any(look_distance(skin, sleeve, scale, p.skin_rgba, p.sleeve_rgba, p.hand_scale)
               < margin for p in heldout)


def heldout_participants() -> list[Participant]:
    """Everyone training must keep away from: the grid and the file's unseen people."""
    from give_drake.common.paths import DIAGRAMS_DIR
    from give_drake.station.human_model import load_participants

    listed = load_participants(DIAGRAMS_DIR / "participants.yaml").values()
    return [p.participant for p in heldout_grid()] + [p for p in listed if p.split == "unseen"]


# --- demonstration people -------------------------------------------------------------

DEMO_SEED_BASE = 500_000           # inside TRAINING_SEEDS, apart from the hand renders' seeds


def demonstration_people(count: int, first_seed: int = DEMO_SEED_BASE) -> list[Participant]:
    """``count`` people for the policy's demonstrations, stratified like the
    held-out grid: person i gets hand scale 0.7 + 0.6 (pi(i) + 1/2) / count and
    skin parameter t = (sigma(i) + 1/2) / count for two permutations drawn from
    ``first_seed`` (the stratum centres, so never a grid value), the rest from a
    training seed; a look within ``HELDOUT_MARGIN`` of a held-out person (the grid
    and the participants file's unseen people) is redrawn with the next seed.
    Named ``demo_00``, ``demo_01``, ... with split "seen" (they are in the
    training data)."""
    if count < 1:
        raise ValueError(f"demonstration_people: count must be >= 1, got {count}")
    heldout = heldout_participants()
    order = np.random.default_rng(first_seed)
    scale_rank, skin_rank = order.permutation(count), order.permutation(count)
    lo, hi = HAND_SCALE_RANGE
    people, seed = [], first_seed + 1
    for i in range(count):
        while True:
            if seed not in TRAINING_SEEDS:
                raise ValueError(f"demonstration_people: ran out of training seeds at {seed}")
            p = person_from_seed(seed, name=f"demo_{i:02d}",
                                 hand_scale=lo + (hi - lo) * (scale_rank[i] + 0.5) / count,
                                 skin_t=float((skin_rank[i] + 0.5) / count)).participant
            seed += 1
            if not too_close_to_heldout(p.skin_rgba, p.sleeve_rgba, p.hand_scale, heldout):
                break
        people.append(dc.replace(p, skin_rgba=[round(c, 4) for c in p.skin_rgba],
                                 sleeve_rgba=[round(c, 4) for c in p.sleeve_rgba]))
    return people


def participants_yaml(people: list[Participant], header: str = "") -> str:
    """A participants file (schema ParticipantSet) listing ``people``."""
    import yaml

    body = yaml.safe_dump({"participants": [dc.asdict(p) for p in people]},
                          sort_keys=False, default_flow_style=None)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comment + body


DEMO_FILE_HEADER = """Generated people for the policy's demonstrations (training/participants.py
demonstration_people: stratified hand scale and skin tone, each look away from
the held-out grid and the unseen participants).  Regenerate with
  python -m give_drake.training.participants --demonstration-people {count} --out {out}
Used by diagrams/suites/collect_people.yaml."""


def main(argv=None) -> int:
    import argparse
    from pathlib import Path

    parser = argparse.ArgumentParser(prog="python -m give_drake.training.participants",
                                     description="Write a participants file of generated "
                                                 "demonstration people.")
    parser.add_argument("--demonstration-people", type=int, required=True, metavar="N")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        people = demonstration_people(args.demonstration_people)
    except ValueError as e:
        parser.exit(2, f"error: {e}\n")
    header = DEMO_FILE_HEADER.format(count=args.demonstration_people, out=args.out)
    args.out.write_text(participants_yaml(people, header))
    print(f"wrote {len(people)} people to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
