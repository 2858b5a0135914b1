"""Synthetic hand images rendered with the real GIVE station (VTK head camera).

Every sample is one 640 x 480 head-camera render of the station with the human
model in some pose.  Labels come from the model itself: the 21 keypoint frames
``kp_NN_<name>`` are placed by the plant's kinematics and projected through the
head camera (pinhole, Drake's convention: pixel centres at integer coordinates)

    p_C = X_CW p_W,    u = f_x x_C / z_C + c_x,    v = f_y y_C / z_C + c_y.

A hand is *present* when at least ``MIN_KEYPOINTS_IN_IMAGE`` keypoints project
inside the image in front of the camera (the same rule as the oracle backend).

Variation (``HandDataConfig``; the people come from ``training.participants``):
  * participants: the station is rebuilt with a hand scale drawn over the whole
    accepted range every ``frames_per_participant`` frames; skin tone and sleeve
    colour are redrawn (and the table, floor, wall and fruit colours jittered)
    every ``frames_per_look`` frames (perception roles are replaced in the
    context), and the lights / background every ``frames_per_lighting`` frames
    (the context's render engine is replaced).  A look that lands within
    ``HELDOUT_MARGIN`` of a held-out person (the generated grid and the unseen
    people of ``participants.yaml``) in the joint (skin, sleeve, scale) space is
    redrawn, and the worker seeds lie in ``TRAINING_SEEDS``, so the held-out
    people are never rendered for training.
  * poses: ``actor_pose_fraction`` follow the HumanActor's own timeline
    (relaxed, raising, pointing, lowering, moving to the handover, open palm)
    for random targets, seeds, pointing positions and -- ``far_hand_fraction``
    of the actors -- a drawn far-hand offset, with small joint noise; the rest
    are random: a wrist anywhere in the space across the table, a uniformly
    random hand rotation (palm or back of the hand towards the camera; the
    forearm kept on the human's side) and one of the model's gestures with
    joint noise or random finger angles.  A few frames have the hand out of view.

What a sample stores (uint8 images, so ~10k samples fit in RAM):
  * ``small``: the whole frame area-resized to 160 x 120 (for the detector);
  * ``crop``: a ``CROP_STORE``-px square around the hand's keypoint box, side
    ``CROP_CONTEXT`` x its extent (training re-crops it with random scale,
    shift and rotation), with the crop's centre and side in frame pixels;
  * ``negative``: a 128-px crop away from the hand (a "no hand here" example
    for the keypoint network's presence head);
  * keypoints in frame pixels (21 x 2) and in the camera frame (21 x 3), the
    present flag and the gesture label (``GESTURE_LABELS``; ``blend`` marks
    frames between two gestures, excluded from gesture accuracy).

The simulator's label image is not needed for the labels; ``render_label``
gives it for tests that check the projection against the rendered hand region.
"""

# No `from __future__ import annotations`: HandDataConfig is loaded with yaml_load_typed.
import dataclasses as dc
import os
from pathlib import Path

import cv2
import numpy as np
from pydrake.geometry import (LightParameter, MakeRenderEngineVtk, PerceptionProperties,
                              RenderEngineVtkParams, Rgba, Role, RoleAssign)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from give_drake.common.hand_types import NUM_KEYPOINTS
from give_drake.station.human_actor import HumanActor, HumanActorConfig, HumanPhase
from give_drake.station.human_model import (BASE_JOINTS, HAND_JOINTS, KEYPOINT_FRAMES,
                                            Participant, gesture_joint_positions,
                                            set_human_positions)
from give_drake.common.paths import DEFAULT_SCENARIO, REPO_ROOT
from give_drake.perception.hand_net import MIN_EXTENT_PX, keypoint_box
from give_drake.common.camera import (HEAD_CAMERA_LINK, IMAGE_H, IMAGE_W, MIN_KEYPOINTS_IN_IMAGE,
                                      hand_is_present, head_camera_pose, inside_image, project)
from give_drake.training.participants import (TRAINING_SEEDS, Person, draw_far_hand_offset,
                                              draw_hand_scale, draw_lighting,
                                              draw_pointing_position, draw_skin, draw_sleeve,
                                              heldout_participants, too_close_to_heldout)

DATA_DIR = REPO_ROOT / "data" / "hand"
SMALL_W, SMALL_H = 160, 120
CROP_STORE = 192                 # stored crop side (px)
CROP_CONTEXT = 2.6               # stored crop side / hand extent
NEG_CROP = 128
GESTURE_LABELS = ("pointing", "open_palm", "other", "none", "blend")
TABLE_X, TABLE_Y, TABLE_CLEARANCE_Z = (0.52, 1.14), (-0.72, 0.52), 0.745


@dc.dataclass
class HandDataConfig:
    """How many frames to render and how to vary them."""

    num_frames: int = 8000
    workers: int = 2
    seed: int = 0
    frames_per_participant: int = 160
    frames_per_look: int = 8
    frames_per_lighting: int = 24
    actor_pose_fraction: float = 0.5
    far_hand_fraction: float = 0.45
    # Share of the actor poses that hold pointing or the open palm (the settled
    # frames the gesture goals score); None: the six timeline segments alike (1/3).
    held_pose_fraction: float | None = None
    no_hand_fraction: float = 0.06
    chunk_frames: int = 500


# --- camera helpers -------------------------------------------------------------









def crop_square(image: np.ndarray, center, side: float, out_size: int,
                angle_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Square crop of ``side`` px about ``center``, rotated by ``angle_rad``,
    resampled to out_size^2.  Returns the crop and the 2 x 3 affine A that maps
    frame pixels to crop pixels (p_crop = A [p; 1]); outside the frame is black."""
    scale = out_size / side
    c, s = np.cos(angle_rad) * scale, np.sin(angle_rad) * scale
    half = (out_size - 1) / 2
    A = np.array([[c, s, half - c * center[0] - s * center[1]],
                  [-s, c, half + s * center[0] - c * center[1]]])
    crop = cv2.warpAffine(image, A, (out_size, out_size), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return crop, A


def apply_affine(A: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ A[:, :2].T + A[:, 2]


def invert_affine(A: np.ndarray) -> np.ndarray:
    M = np.linalg.inv(A[:, :2])
    return np.column_stack([M, -M @ A[:, 2]])


# --- looks: colours and lights ----------------------------------------------------

def _jitter_colour(rng, rgba, spread: float, p_random: float) -> Rgba:
    if rng.uniform() < p_random:
        rgb = rng.uniform(0.05, 0.95, 3)
    else:
        rgb = np.clip(np.array([rgba.r(), rgba.g(), rgba.b()]) + rng.normal(0, spread, 3), 0, 1)
    return Rgba(*rgb, 1.0)


# --- the station, posed and rendered ------------------------------------------------

def _participant_file(participant: Participant, directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"participant_{os.getpid()}.yaml"
    skin, sleeve = (", ".join(f"{c:.4f}" for c in rgba)
                    for rgba in (participant.skin_rgba, participant.sleeve_rgba))
    path.write_text(f"participants:\n  - name: {participant.name}\n"
                    f"    split: {participant.split}\n    hand_scale: {participant.hand_scale}\n"
                    f"    skin_rgba: [{skin}]\n    sleeve_rgba: [{sleeve}]\n")
    return path


def head_camera_model(station, plant, context) -> tuple[RigidTransform, np.ndarray]:
    """X_WC and the 3 x 3 intrinsic matrix of the station's head camera (the
    sensor sits on the head link with X_PB = I)."""
    X_WC = head_camera_pose(plant, plant.GetMyContextFromRoot(context))
    sensor = station.GetSubsystemByName("head_camera")
    K = sensor.default_color_render_camera().core().intrinsics().intrinsic_matrix()
    return X_WC, np.array(K)


class StationRenderer:
    """The GIVE station holding one participant; renders the head camera for
    any human configuration and returns the projected keypoints."""

    def __init__(self, participant: Participant | None = None, participant_name: str = "",
                 label_image: bool = False, work_dir: Path = DATA_DIR):
        from give_drake.scenario import load_scenario
        from give_drake.station.builder import MakeGiveStation, station_plant

        scenario = load_scenario(DEFAULT_SCENARIO)
        scenario.wrist_camera.enabled = False
        scenario.head_camera.label_image = label_image
        if participant is not None:
            scenario.human.participants_file = str(_participant_file(participant, work_dir))
            scenario.human.participant = participant.name
        elif participant_name:
            scenario.human.participant = participant_name
        self.scenario = scenario
        self.station = MakeGiveStation(scenario)
        self.plant = station_plant(self.station)
        self.human = self.plant.GetModelInstanceByName("human")
        self.context = self.station.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.sensor = self.station.GetSubsystemByName("head_camera")
        self.sensor_context = self.sensor.GetMyContextFromRoot(self.context)
        self.scene_graph = self.station.GetSubsystemByName("scene_graph")
        self.scene_graph_context = self.scene_graph.GetMyMutableContextFromRoot(self.context)
        self.X_WC, self.K = head_camera_model(self.station, self.plant, self.context)
        self.keypoint_frames = [self.plant.GetFrameByName(n, self.human) for n in KEYPOINT_FRAMES]
        self.joint_names = [self.plant.get_joint_actuator(i).joint().name()
                            for i in self.plant.GetJointActuatorIndices(self.human)]
        self._original_looks = self._perception_geometries()

    def _perception_geometries(self) -> dict:
        inspector = self.scene_graph.model_inspector()
        looks = {}
        for gid in inspector.GetAllGeometryIds(Role.kPerception):
            name = inspector.GetName(gid)
            if name.startswith("r1_lite"):
                continue
            looks[gid] = (name, PerceptionProperties(inspector.GetPerceptionProperties(gid)))
        return looks

    def set_look(self, rng, skin_rgba, sleeve_rgba) -> None:
        """Recolour the human (skin, sleeve) and jitter the room, table and fruits."""
        source = self.plant.get_source_id()
        scene = {}
        for gid, (name, props) in self._original_looks.items():
            diffuse = props.GetProperty("phong", "diffuse")
            if name == "human::sleeve_visual":
                colour = Rgba(*sleeve_rgba)
            elif name.startswith("human::"):
                colour = Rgba(*skin_rgba)
            else:
                key = name.split("::")[0] + ("_leg" if "leg" in name else "")
                if key not in scene:
                    p_random = 0.0 if name.split("::")[0] in ("peach", "mango", "carrot") else 0.3
                    scene[key] = _jitter_colour(rng, diffuse, 0.08, p_random)
                colour = scene[key]
            new = PerceptionProperties(props)
            new.UpdateProperty("phong", "diffuse", colour)
            self.scene_graph.RemoveRole(self.scene_graph_context, source, gid, Role.kPerception)
            self.scene_graph.AssignRole(self.scene_graph_context, source, gid, new, RoleAssign.kNew)

    def set_lighting(self, params: RenderEngineVtkParams) -> None:
        from give_drake.station.builder import RENDERER

        self.scene_graph.RemoveRenderer(self.scene_graph_context, RENDERER)
        self.scene_graph.AddRenderer(self.scene_graph_context, RENDERER, MakeRenderEngineVtk(params))

    def set_human(self, q: np.ndarray) -> None:
        set_human_positions(self.plant, self.plant_context, self.human, q)

    def keypoints_world(self) -> np.ndarray:
        return np.array([f.CalcPoseInWorld(self.plant_context).translation()
                         for f in self.keypoint_frames])

    def keypoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Projected keypoints (21, 2) px and camera-frame keypoints (21, 3)."""
        return project(self.keypoints_world(), self.X_WC, self.K)

    def render(self) -> np.ndarray:
        return self.sensor.color_image_output_port().Eval(self.sensor_context).data[:, :, :3].copy()

    def render_depth(self) -> np.ndarray:
        return self.sensor.depth_image_32F_output_port().Eval(self.sensor_context).data[:, :, 0].copy()

    def render_label(self) -> np.ndarray:
        return self.sensor.label_image_output_port().Eval(self.sensor_context).data[:, :, 0].copy()

    def hand_body_labels(self) -> list[int]:
        """Label-image values of the hand's bodies (everything but the forearm)."""
        return [int(i) for i in self.plant.GetBodyIndices(self.human)
                if "forearm" not in self.plant.get_body(i).name()]

    def q_from(self, p_W, R_W: np.ndarray, hand: dict[str, float]) -> np.ndarray:
        rpy = RollPitchYaw(RotationMatrix(R_W))
        values = {"base_x": p_W[0], "base_y": p_W[1], "base_z": p_W[2],
                  "base_yaw": rpy.yaw_angle(), "base_pitch": rpy.pitch_angle(),
                  "base_roll": rpy.roll_angle(), **hand}
        return np.array([values[n] for n in self.joint_names])

    def make_actor(self, config: HumanActorConfig, target_W, pointing_W=None, handover_W=None,
                   seed: int = 0) -> HumanActor:
        h = self.scenario.human
        return HumanActor(self.plant, self.human, config,
                          pointing_hand_position_W=np.array(
                              h.pointing_hand_position if pointing_W is None else pointing_W),
                          target_position_W=np.asarray(target_W),
                          handover_palm_position_W=np.array(
                              h.handover_palm_position if handover_W is None else handover_W),
                          seed=seed, set_plant_defaults=False)


# --- pose sampling ------------------------------------------------------------------

def _random_rotation(rng) -> np.ndarray:
    q = rng.normal(0, 1, 4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _finger_noise(rng, hand: dict, sigma: float) -> dict:
    return {k: v + rng.normal(0, sigma) for k, v in hand.items()}


def _random_hand(rng) -> tuple[dict, str]:
    """Finger/wrist angles and their gesture label for a random pose."""
    r = rng.uniform()
    if r < 0.15:                                      # anything: random finger angles
        hand = {j: rng.uniform(-0.1, 1.4) for j in HAND_JOINTS}
        hand["wrist_flex"] = rng.uniform(-0.7, 0.7)
        return hand, "blend"
    gesture = ("pointing", "open_palm", "relaxed", "fist")[rng.integers(0, 4)]
    hand = _finger_noise(rng, gesture_joint_positions(gesture), 0.08)
    hand["wrist_flex"] = rng.uniform(-0.6, 0.6)
    return hand, {"pointing": "pointing", "open_palm": "open_palm"}.get(gesture, "other")


def _blend_label(s: float, start: str, end: str) -> str:
    if start == end:
        return start
    return start if s < 0.1 else end if s > 0.9 else "blend"


_ACTOR_SEGMENTS = (("relaxed", "relaxed"), ("relaxed", "pointing"), ("pointing", "pointing"),
                   ("pointing", "relaxed"), ("relaxed", "handover"), ("handover", "handover"))
_HELD_SEGMENTS = (("pointing", "pointing"), ("handover", "handover"))
_MOVING_SEGMENTS = tuple(s for s in _ACTOR_SEGMENTS if s not in _HELD_SEGMENTS)
_POSE_GESTURE = {"relaxed": "other", "pointing": "pointing", "handover": "open_palm"}


class PoseSampler:
    """Draws human configurations and their gesture labels (see the module docstring)."""

    def __init__(self, renderer: StationRenderer, config: HandDataConfig, rng):
        self.r, self.config, self.rng = renderer, config, rng
        self._actor = None
        self._actor_uses = 0

    def sample(self) -> tuple[np.ndarray, str]:
        rng = self.rng
        if rng.uniform() < self.config.no_hand_fraction:
            return self._out_of_view(), "none"
        for _ in range(50):
            if rng.uniform() < self.config.actor_pose_fraction:
                q, label = self._actor_pose()
            else:
                q, label = self._random_pose()
            if self._acceptable(q):
                return q, label
        return self._out_of_view(), "none"

    def _acceptable(self, q) -> bool:
        self.r.set_human(q)
        kp_W = self.r.keypoints_world()
        over_table = ((kp_W[:, 0] > TABLE_X[0]) & (kp_W[:, 0] < TABLE_X[1])
                      & (kp_W[:, 1] > TABLE_Y[0]) & (kp_W[:, 1] < TABLE_Y[1]))
        if np.any(over_table & (kp_W[:, 2] < TABLE_CLEARANCE_Z)):
            return False
        uv, p_C = project(kp_W, self.r.X_WC, self.r.K)
        return hand_is_present(uv, p_C) and p_C[:, 2].min() > 0.25

    def _out_of_view(self) -> np.ndarray:
        rng = self.rng
        for _ in range(100):
            p = np.array([rng.uniform(0.9, 1.8), rng.choice([-1, 1]) * rng.uniform(1.6, 2.5),
                          rng.uniform(0.8, 1.4)])
            q = self.r.q_from(p, _random_rotation(rng), _random_hand(rng)[0])
            self.r.set_human(q)
            uv, p_C = self.r.keypoints()
            if not inside_image(uv, p_C).any():
                return q
        raise RuntimeError("could not place the hand out of view")

    def _random_pose(self) -> tuple[np.ndarray, str]:
        rng = self.rng
        p = np.array([rng.uniform(0.85, 1.75), rng.uniform(-0.8, 0.5), rng.uniform(0.82, 1.40)])
        while True:
            R = _random_rotation(rng)
            if -R[0, 0] > -0.3:                      # forearm towards the human's side
                break
        hand, label = _random_hand(rng)
        return self.r.q_from(p, R, hand), label

    def _new_actor(self) -> HumanActor:
        rng = self.rng
        target = np.array([rng.uniform(0.60, 0.80), rng.uniform(-0.50, 0.10),
                           0.72 + rng.uniform(0.015, 0.04)])
        pointing = np.array(draw_pointing_position(rng)) + rng.normal(0, [0.04, 0.08, 0.04])
        handover = np.array([0.90, -0.38, 0.94]) + rng.normal(0, [0.05, 0.08, 0.04])
        config = HumanActorConfig(far_hand=bool(rng.uniform() < self.config.far_hand_fraction),
                                  far_hand_offset=draw_far_hand_offset(rng),
                                  aim_error_std_deg=float(rng.uniform(0, 5)))
        return self.r.make_actor(config, target, pointing, handover, seed=int(rng.integers(1 << 30)))

    def _segment(self) -> tuple[str, str]:
        rng, held = self.rng, self.config.held_pose_fraction
        if held is None:
            return _ACTOR_SEGMENTS[rng.integers(0, len(_ACTOR_SEGMENTS))]
        if rng.uniform() < held:
            return _HELD_SEGMENTS[rng.integers(0, len(_HELD_SEGMENTS))]
        return _MOVING_SEGMENTS[rng.integers(0, len(_MOVING_SEGMENTS))]

    def _actor_pose(self) -> tuple[np.ndarray, str]:
        rng = self.rng
        if self._actor is None or self._actor_uses >= 6:
            self._actor, self._actor_uses = self._new_actor(), 0
        self._actor_uses += 1
        start, end = self._segment()
        s = rng.uniform() if start != end else 1.0
        q0, q1 = self._actor.pose_positions(start), self._actor.pose_positions(end)
        q = q0 + s * (q1 - q0)
        names = self.r.joint_names
        for i, name in enumerate(names):
            if name in ("base_x", "base_y", "base_z"):
                q[i] += rng.normal(0, 0.015)
            elif name in BASE_JOINTS:
                q[i] += rng.normal(0, 0.06)
            else:
                q[i] += rng.normal(0, 0.04)
        return q, _blend_label(s, _POSE_GESTURE[start], _POSE_GESTURE[end])


# --- samples ------------------------------------------------------------------------

def make_sample(rgb: np.ndarray, uv: np.ndarray, p_C: np.ndarray, present: bool,
                gesture: str, rng) -> dict:
    """The stored arrays of one rendered frame (see the module docstring)."""
    small = cv2.resize(rgb, (SMALL_W, SMALL_H), interpolation=cv2.INTER_AREA)
    if present:
        center, extent = keypoint_box(uv)
    else:
        center, extent = np.array([IMAGE_W / 2, IMAGE_H / 2]), 60.0
    side = CROP_CONTEXT * extent
    crop, _ = crop_square(rgb, center, side, CROP_STORE)
    for _ in range(20):                  # a negative crop away from the hand
        neg_side = rng.uniform(50, 260)
        neg_center = rng.uniform([0, 0], [IMAGE_W, IMAGE_H])
        if not present or np.linalg.norm(neg_center - center) > 0.6 * (neg_side + extent):
            break
    negative, _ = crop_square(rgb, neg_center, neg_side, NEG_CROP)
    return {"small": small, "crop": crop, "crop_box": np.array([*center, side], np.float32),
            "negative": negative, "keypoints_px": uv.astype(np.float32),
            "keypoints_camera": p_C.astype(np.float32), "present": np.bool_(present),
            "gesture": np.int8(GESTURE_LABELS.index(gesture))}


def _training_look(rng, scale: float, heldout: list[Participant]) -> tuple[list, list]:
    """Skin and sleeve colours away from every held-out person at this hand scale."""
    for _ in range(100):
        skin, sleeve = draw_skin(rng), draw_sleeve(rng)
        if not too_close_to_heldout(skin, sleeve, scale, heldout):
            return skin, sleeve
    raise RuntimeError("could not draw a training look away from the held-out people")


def generate_frames(config: HandDataConfig, num_frames: int, seed: int, progress=None,
                    work_dir: Path = DATA_DIR):
    """Yield ``num_frames`` samples (dicts) rendered with generated training people."""
    if seed not in TRAINING_SEEDS:
        raise ValueError(f"hand data seed {seed} outside the training seeds "
                         f"[{TRAINING_SEEDS.start}, {TRAINING_SEEDS.stop})")
    rng = np.random.default_rng(seed)
    heldout = heldout_participants()
    renderer = sampler = None
    for k in range(num_frames):
        if k % config.frames_per_participant == 0:
            scale = draw_hand_scale(rng)
            renderer = StationRenderer(Participant(name="train", split="seen", hand_scale=scale),
                                       work_dir=work_dir)
            sampler = PoseSampler(renderer, config, rng)
        if k % config.frames_per_lighting == 0:
            renderer.set_lighting(draw_lighting(rng).render_params())
        if k % config.frames_per_look == 0:
            renderer.set_look(rng, *_training_look(rng, scale, heldout))
        q, gesture = sampler.sample()
        renderer.set_human(q)
        uv, p_C = renderer.keypoints()
        present = hand_is_present(uv, p_C)
        rgb = renderer.render()
        yield make_sample(rgb, uv, p_C, present, gesture if present else "none", rng)
        if progress is not None:
            progress(1)


def stack_samples(samples: list[dict]) -> dict:
    return {key: np.stack([s[key] for s in samples]) for key in samples[0]}


def _worker(args) -> list[str]:
    config, worker, count, directory, queue = args
    paths, chunk = [], []
    chunk_index = 0

    def flush():
        nonlocal chunk, chunk_index
        if chunk:
            path = Path(directory) / f"train_w{worker}_{chunk_index:03d}.npz"
            np.savez(path, **stack_samples(chunk))
            paths.append(str(path))
            chunk, chunk_index = [], chunk_index + 1

    for sample in generate_frames(config, count, seed=config.seed * 1000 + worker,
                                  progress=lambda n: queue.put(n), work_dir=Path(directory)):
        chunk.append(sample)
        if len(chunk) >= config.chunk_frames:
            flush()
    flush()
    return paths


def dataset_tag(config: HandDataConfig) -> str:
    """Cache key: the data folder name encodes the config's fields."""
    import hashlib
    text = repr(dc.asdict(config)).encode()
    return f"n{config.num_frames}_s{config.seed}_{hashlib.sha1(text).hexdigest()[:8]}"


def build_dataset(config: HandDataConfig, root: Path = DATA_DIR) -> Path:
    """Render the training set with ``config.workers`` processes (tqdm progress)
    into ``root/<tag>/``; a complete cached folder is reused."""
    import multiprocessing as mp

    from tqdm import tqdm

    directory = root / dataset_tag(config)
    done = directory / "COMPLETE"
    if done.is_file():
        return directory
    directory.mkdir(parents=True, exist_ok=True)
    for old in directory.glob("train_w*.npz"):
        old.unlink()
    counts = [config.num_frames // config.workers + (w < config.num_frames % config.workers)
              for w in range(config.workers)]
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager, ctx.Pool(config.workers) as pool:
        queue = manager.Queue()
        jobs = pool.map_async(_worker, [(config, w, n, str(directory), queue)
                                        for w, n in enumerate(counts)])
        with tqdm(total=config.num_frames, desc="rendering hand frames", unit="frame") as bar:
            while not jobs.ready() or not queue.empty():
                try:
                    bar.update(queue.get(timeout=0.5))
                except Exception:
                    pass
        jobs.get()
    done.write_text("ok\n")
    return directory


def load_dataset(directory: Path) -> dict:
    files = sorted(Path(directory).glob("train_w*.npz"))
    if not files:
        raise FileNotFoundError(f"no training chunks in {directory}")
    parts = [dict(np.load(f)) for f in files]
    return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}


# --- held-out frames from the actor's timeline -------------------------------------



def _is_settled(actor: HumanActor, q: np.ndarray, true_gesture: str) -> bool:
    """Whether ``q`` holds the actor's pose of ``true_gesture`` (tremor aside),
    i.e. the hand is not between two gestures (the end of RAISING already looks
    like pointing but is labelled ``other``: not settled)."""
    for pose, gesture in _POSE_GESTURE.items():
        gap = np.abs(q - actor.pose_positions(pose))
        if gap[:3].max() < 0.01 and gap[3:].max() < 0.03:
            return gesture == true_gesture
    return False


@dc.dataclass
class HeldOutFrame:
    rgb: np.ndarray
    depth: np.ndarray | None
    keypoints_px: np.ndarray          # (21, 2) true projection
    keypoints_camera: np.ndarray      # (21, 3)
    present: bool
    true_gesture: str                 # the actor's (``none`` when out of view)
    phase: str
    settled: bool                     # gesture held, not between two gestures
    far_hand: bool
    participant: str
    body_poses: list                  # the plant's body poses (for the oracle)
    episode: int                      # frames of one episode are consecutive, in time order


def actor_timeline(actor: HumanActor, times) -> list[tuple[np.ndarray, HumanPhase, str]]:
    """(q commanded, phase, true gesture) of ``actor`` at each of ``times``
    (sorted), by simulating the actor on its own (no physics)."""
    builder = DiagramBuilder()
    builder.AddSystem(actor)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = actor.GetMyContextFromRoot(simulator.get_mutable_context())
    n = len(actor.joint_names())
    out = []
    for t in times:
        simulator.AdvanceTo(t)
        q = actor.GetOutputPort("human_desired_state").Eval(context)[:n]
        out.append((q.copy(), actor.GetOutputPort("phase").Eval(context),
                    actor.GetOutputPort("true_gesture").Eval(context)))
    return out


def _burst_times(rng, start: float, end: float, count: int, burst: int = 3,
                 period: float = 0.1) -> np.ndarray:
    """``count`` sorted times: bursts of ``burst`` consecutive camera frames
    (``period`` apart) starting at random times in [start, end]."""
    starts = np.sort(rng.uniform(start, end - burst * period, -(-count // burst)))
    times = (starts[:, None] + period * np.arange(burst)).ravel()[:count]
    return np.sort(times)


def renderer_for_person(person: Person, work_dir: Path = DATA_DIR) -> StationRenderer:
    """A station holding a generated person, under that person's lighting."""
    renderer = StationRenderer(participant=person.participant, work_dir=work_dir)
    renderer.set_lighting(person.lighting.render_params())
    return renderer


def _settled_timeline(actor: HumanActor, end: float, gestures: tuple, rng, count: int,
                      period: float = 0.1) -> list:
    """``count`` entries of the actor's timeline (camera times, in order) at which
    the hand holds one of ``gestures``."""
    timeline = actor_timeline(actor, np.arange(0.1, end, period))
    keep = [i for i, (q, _, gesture) in enumerate(timeline)
            if gesture in gestures and _is_settled(actor, q, gesture)]
    if not keep:
        raise ValueError(f"render_heldout: the actor never holds any of {gestures}")
    return [timeline[i] for i in np.sort(rng.choice(keep, min(count, len(keep)), replace=False))]


def render_heldout(who: "str | Person", num_frames: int, seed: int = 0,
                   far_hand: bool = False, with_depth: bool = False,
                   renderer: StationRenderer | None = None,
                   settled_gestures: tuple = ()) -> list[HeldOutFrame]:
    """Frames of scripted episodes (targets peach / mango / carrot, a new actor
    seed every 12 frames) in bursts of three consecutive 10 Hz camera frames at
    random times over relaxed -> pointing -> lowered -> handover -> open palm
    (so a tracker sees both frame-to-frame motion and jumps).

    ``who`` is a participant of ``diagrams/participants.yaml`` (default look,
    lighting and pointing position) or a generated ``Person`` (their lighting,
    pointing position and far-hand offset).  ``settled_gestures`` (e.g.
    ("pointing", "open_palm")) keeps only camera frames where the hand holds one
    of them."""
    from give_drake.diagram.builder import target_position

    person = who if isinstance(who, Person) else None
    name = person.name if person else who
    if renderer is None:
        renderer = renderer_for_person(person) if person else StationRenderer(participant_name=name)
    rng = np.random.default_rng(seed)
    frames = []
    fruits = ("peach", "mango", "carrot")
    poses_port = renderer.plant.get_body_poses_output_port()
    episode = 0
    while len(frames) < num_frames:
        scenario = renderer.scenario
        scenario.target = fruits[len(frames) // 12 % 3]
        config = HumanActorConfig(far_hand=far_hand, grasp_wait_duration=1.0)
        pointing_W = None
        if person is not None:
            config.far_hand_offset = list(person.far_hand_offset)
            pointing_W = person.pointing_position_W
        actor = renderer.make_actor(config, target_position(scenario), pointing_W=pointing_W,
                                    seed=int(rng.integers(1 << 30)))
        end = actor.relaxed_duration() + 1.0 + 2.0 + 1.0 + 1.0 + 1.5 + 2.0
        count = min(12, num_frames - len(frames))
        timeline = (_settled_timeline(actor, end, settled_gestures, rng, count)
                    if settled_gestures else actor_timeline(actor, _burst_times(rng, 0.1, end, count)))
        for q, phase, gesture in timeline:
            renderer.set_human(q)
            uv, p_C = renderer.keypoints()
            present = hand_is_present(uv, p_C)
            settled = _is_settled(actor, q, gesture)
            frames.append(HeldOutFrame(
                rgb=renderer.render(), depth=renderer.render_depth() if with_depth else None,
                keypoints_px=uv, keypoints_camera=p_C, present=present,
                true_gesture=gesture if present else "none", phase=HumanPhase(phase).name,
                settled=settled, far_hand=far_hand, participant=name,
                body_poses=list(poses_port.Eval(renderer.plant_context)), episode=episode))
        episode += 1
    return frames


def keypoints_in_view(frame: HeldOutFrame) -> np.ndarray:
    return inside_image(frame.keypoints_px, frame.keypoints_camera)


assert NUM_KEYPOINTS == len(KEYPOINT_FRAMES)
