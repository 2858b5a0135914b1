"""HandGestureSystem: 21 hand keypoints and a gesture from the head camera's pixels.

Ports
  inputs  rgb_image    AbstractValue ImageRgba8U (as RgbdSensor outputs)
          depth_image  AbstractValue ImageDepth32F, optional: when connected the
                       observation also carries the keypoints in 3D
          body_poses   AbstractValue list of RigidTransform (the plant's
                       body_poses output); read by the ``oracle`` backend only
  output  hand_observation  AbstractValue ``hand_types.HandObservation``

The system runs at the camera rate: a periodic unrestricted update (period
``PerceptionConfig.update_period``, offset ``update_offset`` so that it reads the
frame the camera rendered at the same tick) computes the observation and stores
it, with the tracker's hand box, in abstract state; the output copies the state.

Backends (``PerceptionConfig.backend``):
  learned    the project's networks (``hand_net``): a full-frame detector, then a
             keypoint net on a crop; tracks from the previous frame's keypoints
             and re-detects when the track looks lost.  Pixels only.  The
             weights file is checked against the ``weights_manifest.json``
             beside it (size, SHA-256) before it is loaded; a missing,
             corrupted or unlisted file is a ``ScenarioError`` naming the field
             and the file (the commands exit 2 with that one line).  Sets
             torch's (process-wide) thread count to ``torch_threads`` (default
             1: multi-threaded inference of these small nets is many times
             slower on a loaded machine, and the latency target is one core).
  mediapipe  MediaPipe Hands in tracking mode (``static_image_mode=False``),
             imported lazily; its tracking state lives inside MediaPipe, not in
             the Drake context.  Per-keypoint confidence = its handedness score.
  oracle     NOT A PERCEPTION METHOD: the model's true keypoints (from
             body_poses) projected through the camera, plus Gaussian pixel noise
             (``oracle_noise_px``), per-keypoint dropout (NaN, confidence 0) and
             whole-frame dropout; for upper bounds and ablations.  Occlusion is
             not modelled: a hand is present when >= 11 keypoints project inside
             the image.  The noise is drawn from (oracle_seed, frame index), so
             it does not depend on the order contexts are evaluated in.

Every backend's keypoints go through ``gesture_classifier.classify_gesture``
(on the 2D keypoints).  With depth, each keypoint's depth is the median of the
finite depths within ``depth_window_px`` pixels, pushed ``depth_offset_m``
further along the ray (keypoints sit inside the finger, the depth is its
surface), and p_C = z K^-1 [u, v, 1], p_W = X_WC p_C (NaN where no depth).

An empty, black, wrongly sized or otherwise unusable frame gives
``hand_present = False`` and gesture ``none``; it never raises.
"""

# No `from __future__ import annotations`: PerceptionConfig is loaded with yaml_load_typed.
import dataclasses as dc
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageRgba8U

from give_drake.perception.gesture_classifier import GestureThresholds, classify_gesture
from give_drake.common.camera import hand_is_present, head_camera_pose, project
from give_drake.common.hand_types import NUM_KEYPOINTS, HandObservation
from give_drake.station.human_model import KEYPOINT_FRAMES
from give_drake.common.paths import REPO_ROOT
from give_drake.perception.config import BACKENDS, PerceptionConfig

MIN_FRAME_SIDE = 32
MEDIAPIPE_INSTALL = ('pip install --no-deps mediapipe==0.10.14 absl-py attrs flatbuffers '
                     '"protobuf>=4.25.3,<5"')




@dc.dataclass
class Keypoints2D:
    """What a backend reports for one frame."""

    present: bool
    keypoints_px: np.ndarray
    confidence: np.ndarray
    presence: float = 1.0
    box: tuple | None = None             # learned: hand box to track from


def _absent(presence: float = 0.0) -> Keypoints2D:
    return Keypoints2D(False, np.zeros((NUM_KEYPOINTS, 2)), np.zeros(NUM_KEYPOINTS), presence)


def intrinsic_matrix(intrinsics) -> np.ndarray:
    """3 x 3 K from a CameraInfo or a 3 x 3 array."""
    if isinstance(intrinsics, CameraInfo):
        return np.array(intrinsics.intrinsic_matrix())
    K = np.asarray(intrinsics, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"HandGestureSystem: intrinsics must be a CameraInfo or 3x3, got {K.shape}")
    return K


def head_camera_parameters(station, station_context=None) -> tuple[RigidTransform, CameraInfo]:
    """X_WC and CameraInfo of a GIVE station's head camera (sensor on the head
    link, X_PB = I), for the HandGestureSystem constructor."""
    from give_drake.station.builder import station_plant

    plant = station_plant(station)
    context = station_context if station_context is not None else station.CreateDefaultContext()
    X_WC = head_camera_pose(plant, plant.GetMyContextFromRoot(context))
    sensor = station.GetSubsystemByName("head_camera")
    return X_WC, sensor.default_color_render_camera().core().intrinsics()


# --- backends -----------------------------------------------------------------------

class LearnedBackend:
    def __init__(self, config: PerceptionConfig):
        from give_drake.perception.hand_net import HandNet, HandTracker, TrackerThresholds

        from give_drake.common.weights_manifest import WeightsFileError
        from give_drake.scenario.config import ScenarioError

        if config.torch_threads > 0:
            import torch
            torch.set_num_threads(config.torch_threads)
        try:
            net = HandNet(config.weights_path())
        except WeightsFileError as e:      # bad input: one line, exit 2 in the commands
            raise ScenarioError(f"field 'perception.weights': {e}") from None
        self._tracking = config.tracking
        self._tracker = HandTracker(net, TrackerThresholds(
            detection=config.detection_threshold, presence=config.presence_threshold,
            refine_passes=config.refine_passes, recrop_shift=config.recrop_shift,
            recrop_scale=config.recrop_scale))

    def estimate(self, rgb: np.ndarray, box, **_) -> Keypoints2D:
        result = self._tracker.step(rgb, box if self._tracking else None)
        if not result.present:
            return _absent(result.presence)
        return Keypoints2D(True, result.keypoints_px, result.confidence, result.presence,
                           result.box)


class MediaPipeBackend:
    def __init__(self, config: PerceptionConfig):
        try:
            import mediapipe as mp
        except ImportError:
            raise ImportError(f"PerceptionConfig.backend 'mediapipe' needs the mediapipe "
                              f"package: {MEDIAPIPE_INSTALL}") from None
        self._make = lambda: mp.solutions.hands.Hands(
            static_image_mode=False, max_num_hands=1,
            model_complexity=config.mediapipe_model_complexity,
            min_detection_confidence=config.mediapipe_min_detection_confidence,
            min_tracking_confidence=config.mediapipe_min_tracking_confidence)
        self._hands = self._make()

    def reset(self) -> None:
        """Forget the track (a new video)."""
        self._hands.close()
        self._hands = self._make()

    def estimate(self, rgb: np.ndarray, **_) -> Keypoints2D:
        result = self._hands.process(np.ascontiguousarray(rgb))
        if not result.multi_hand_landmarks:
            return _absent()
        h, w = rgb.shape[:2]
        landmarks = result.multi_hand_landmarks[0].landmark
        uv = np.array([[p.x * w - 0.5, p.y * h - 0.5] for p in landmarks])
        score = float(result.multi_handedness[0].classification[0].score)
        return Keypoints2D(True, uv, np.full(NUM_KEYPOINTS, score), score)

    def close(self) -> None:
        self._hands.close()


class OracleBackend:
    """True keypoints + noise (see the module docstring).  Not perception."""

    def __init__(self, config: PerceptionConfig, plant, human_instance, X_WC, K, image_size):
        if plant is None or human_instance is None:
            raise ValueError("PerceptionConfig.backend 'oracle' needs the plant and the "
                             "human model instance (HandGestureSystem(plant=..., "
                             "human_instance=...))")
        frames = [plant.GetFrameByName(name, human_instance) for name in KEYPOINT_FRAMES]
        self._body_indices = [int(f.body().index()) for f in frames]
        self._p_BK = [f.GetFixedPoseInBodyFrame().translation() for f in frames]
        self._config, self._X_WC, self._K = config, X_WC, K
        self._width, self._height = image_size

    def true_keypoints(self, body_poses) -> tuple[np.ndarray, np.ndarray]:
        points_W = np.array([body_poses[b].multiply(p) for b, p in zip(self._body_indices,
                                                                       self._p_BK)])
        return project(points_W, self._X_WC, self._K)

    def estimate(self, rgb: np.ndarray, body_poses=None, frame_index: int = 0, **_) -> Keypoints2D:
        if body_poses is None:
            raise RuntimeError("HandGestureSystem (oracle): the body_poses input is not connected")
        uv, p_C = self.true_keypoints(body_poses)
        c = self._config
        rng = np.random.default_rng([c.oracle_seed, frame_index])
        if (not hand_is_present(uv, p_C, self._width, self._height)
                or rng.uniform() < c.oracle_frame_dropout):
            return _absent()
        uv = uv + rng.normal(0.0, c.oracle_noise_px, uv.shape)
        confidence = np.ones(NUM_KEYPOINTS)
        dropped = rng.uniform(size=NUM_KEYPOINTS) < c.oracle_keypoint_dropout
        uv[dropped] = np.nan
        confidence[dropped] = 0.0
        return Keypoints2D(True, uv, confidence)


# --- the system ---------------------------------------------------------------------

def frame_from_image(image) -> np.ndarray | None:
    """(H, W, 3) uint8 RGB from an ImageRgba8U, or None when the frame is unusable."""
    data = getattr(image, "data", None)
    if data is None:
        return None
    data = np.asarray(data)
    if (data.ndim != 3 or data.shape[2] < 3 or min(data.shape[:2]) < MIN_FRAME_SIDE
            or data.dtype != np.uint8):
        return None
    return np.ascontiguousarray(data[:, :, :3])


def backproject(uv: np.ndarray, depth: np.ndarray, K: np.ndarray, window: int,
                offset: float) -> np.ndarray:
    """(21, 3) camera-frame points from pixels and a depth image (NaN where no depth)."""
    h, w = depth.shape
    out = np.full((len(uv), 3), np.nan)
    K_inv = np.linalg.inv(K)
    for i, (u, v) in enumerate(uv):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        x, y = int(round(u)), int(round(v))
        if not (0 <= x < w and 0 <= y < h):
            continue
        patch = depth[max(0, y - window):y + window + 1, max(0, x - window):x + window + 1]
        valid = patch[np.isfinite(patch) & (patch > 0)]
        if valid.size == 0:
            continue
        ray = K_inv @ np.array([u, v, 1.0])
        out[i] = (float(np.median(valid)) + offset) * ray
    return out


@dc.dataclass
class _TrackState:
    observation: HandObservation
    box: tuple | None = None
    frame_index: int = 0


class HandGestureSystem(LeafSystem):
    """Head-camera frames -> HandObservation (see the module docstring)."""

    def __init__(self, config: PerceptionConfig, X_WC: RigidTransform, intrinsics,
                 image_size: tuple = (640, 480), plant=None, human_instance=None):
        """``intrinsics``: CameraInfo or 3 x 3 K; ``image_size``: (width, height)
        the intrinsics belong to (taken from a CameraInfo when given);
        ``plant`` / ``human_instance``: for the oracle backend only."""
        LeafSystem.__init__(self)
        config.validate()
        self._config = config
        self._X_WC = X_WC
        self._K = intrinsic_matrix(intrinsics)
        if isinstance(intrinsics, CameraInfo):
            image_size = (intrinsics.width(), intrinsics.height())
        self._image_size = tuple(int(v) for v in image_size)
        self._backend = self._make_backend(config, plant, human_instance)

        self._rgb = self.DeclareAbstractInputPort("rgb_image", AbstractValue.Make(ImageRgba8U()))
        self._depth = self.DeclareAbstractInputPort("depth_image",
                                                    AbstractValue.Make(ImageDepth32F()))
        poses_model = (plant.get_body_poses_output_port().Allocate() if plant is not None
                       else AbstractValue.Make([RigidTransform()]))
        self._body_poses = self.DeclareAbstractInputPort("body_poses", poses_model)
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(_TrackState(HandObservation.empty())))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.update_period, config.update_offset,
                                                    self._update)
        self.DeclareAbstractOutputPort(
            "hand_observation", lambda: AbstractValue.Make(HandObservation.empty()),
            self._calc_observation, prerequisites_of_calc={self.abstract_state_ticket(self._state)})

    def _make_backend(self, config, plant, human_instance):
        if config.backend == "learned":
            return LearnedBackend(config)
        if config.backend == "mediapipe":
            return MediaPipeBackend(config)
        return OracleBackend(config, plant, human_instance, self._X_WC, self._K,
                             self._image_size)

    @property
    def config(self) -> PerceptionConfig:
        return self._config

    # --- per frame --------------------------------------------------------------

    def observe(self, rgb: np.ndarray | None, depth: np.ndarray | None = None, box=None,
                body_poses=None, frame_index: int = 0, time: float = 0.0):
        """One frame outside a simulation: (HandObservation, box to track from)."""
        if rgb is None or tuple(rgb.shape[1::-1]) != self._image_size:
            return HandObservation.empty(time), None
        found = self._backend.estimate(rgb, box=box, body_poses=body_poses,
                                       frame_index=frame_index)
        if not found.present:
            return HandObservation(time=time, gesture="none",
                                   gesture_confidence=float(1.0 - found.presence)), None
        gesture = classify_gesture(found.keypoints_px, found.confidence,
                                   thresholds=self._config.gesture)
        observation = HandObservation(
            hand_present=True, keypoints_px=np.asarray(found.keypoints_px, float),
            confidence=np.asarray(found.confidence, float), gesture=gesture.gesture,
            gesture_confidence=gesture.confidence, time=time)
        if depth is not None and depth.shape == rgb.shape[:2]:
            p_C = backproject(observation.keypoints_px, depth, self._K,
                              self._config.depth_window_px, self._config.depth_offset_m)
            observation.keypoints_camera = p_C
            observation.keypoints_world = (self._X_WC.rotation().matrix() @ p_C.T).T \
                + self._X_WC.translation()
        return observation, found.box

    def _update(self, context, state) -> None:
        previous = context.get_abstract_state(self._state).get_value()
        rgb = frame_from_image(self._rgb.Eval(context)) if self._rgb.HasValue(context) else None
        depth = None
        if self._depth.HasValue(context):
            data = np.asarray(self._depth.Eval(context).data)
            depth = data[:, :, 0] if data.ndim == 3 and data.size else None
        body_poses = (self._body_poses.Eval(context) if self._body_poses.HasValue(context)
                      else None)
        index = previous.frame_index + 1
        observation, box = self.observe(rgb, depth, previous.box, body_poses, index,
                                        context.get_time())
        state.get_mutable_abstract_state(self._state).set_value(
            _TrackState(observation, box, index))

    def _calc_observation(self, context, output) -> None:
        output.set_value(context.get_abstract_state(self._state).get_value().observation)
