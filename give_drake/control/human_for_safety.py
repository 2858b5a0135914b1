"""What the safety filter is told about the human, from the human model's truth.

``TrueHumanForSafety`` (used when perception is off, as the issue allows) reads
the plant's body poses and the actor's palm and gives the safety filter

* ``human_points``: spheres that cover the human's collision geometry (what the
  independent safety checker measures against): the 21 hand keypoints and
  points along each phalanx between consecutive keypoints (``capsule_points``
  with radius ``FINGER_RADIUS`` x hand scale, above every phalanx capsule's
  radius), the palm box covered exactly by 2 x 2 x 1 spheres (each at a cell
  centre with the cell's half-diagonal as radius), and spheres covering the
  forearm capsule (wrist to elbow along the forearm body's -x axis);
* ``palm``: centre, outward normal, open flag (``planning.safety.PalmState``);
* ``delivering``: 1.0 while the palm is open and the gripper is closed on
  something (narrower than ``holding_width``) -- the phase in which the
  above-palm constraint and the release funnel apply.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from give_drake.common.hand_types import KEYPOINT_NAMES
from give_drake.station.human_model import (KEYPOINT_FRAMES, PALM_LENGTH, PALM_THICKNESS, PALM_WIDTH,
                                            SLEEVE_END, SLEEVE_RADIUS)
from planning.safety.inputs import HumanPoints, PalmState, capsule_point_count, capsule_points

FINGER_RADIUS = 0.012          # m at hand scale 1 (phalanx capsules: 0.0062-0.0115)
PALM_SPLITS = (2, 2, 1)        # cells of the palm box, one covering sphere each
# The phalanges: consecutive keypoints of each digit (MCP/CMC to tip).
DIGIT_BONES = tuple((KEYPOINT_NAMES.index(f"{d}_{a}"), KEYPOINT_NAMES.index(f"{d}_{b}"))
                    for d, joints in (("thumb", ("cmc", "mcp", "ip", "tip")),) + tuple(
                        (f, ("mcp", "pip", "dip", "tip")) for f in ("index", "middle", "ring", "pinky"))
                    for a, b in zip(joints[:-1], joints[1:]))
HOLDING_WIDTH = 0.09           # m: narrower than this means the gripper holds an object


def palm_cover(hand_scale: float) -> tuple[np.ndarray, float]:
    """Centres (palm frame) and radius of the spheres covering the palm box
    (size (L, W, T) x scale, centred at (L/2, 0, 0)) exactly: one per cell of
    ``PALM_SPLITS``, radius the cell's half-diagonal."""
    size = np.array([PALM_LENGTH, PALM_WIDTH, PALM_THICKNESS]) * hand_scale
    splits = np.array(PALM_SPLITS)
    cell = size / splits
    grid = np.stack(np.meshgrid(*(np.arange(n) for n in splits), indexing="ij"), -1).reshape(-1, 3)
    centres = (grid + 0.5) * cell - size / 2 + np.array([size[0] / 2, 0.0, 0.0])
    return centres, 0.5 * float(np.linalg.norm(cell))


class TrueHumanForSafety(LeafSystem):
    def __init__(self, plant, human_instance, hand_scale: float = 1.0):
        super().__init__()
        self._frames = []
        for name in KEYPOINT_FRAMES:
            frame = plant.GetFrameByName(name, human_instance)
            self._frames.append((int(frame.body().index()),
                                 frame.GetFixedPoseInBodyFrame().translation()))
        forearm = plant.GetBodyByName("forearm", human_instance)
        self._forearm = int(forearm.index())
        self._palm_body = int(plant.GetBodyByName("palm", human_instance).index())
        self._palm_P, palm_radius = palm_cover(hand_scale)
        self._elbow_F = np.array([SLEEVE_END * hand_scale, 0.0, 0.0])
        self._forearm_radius = SLEEVE_RADIUS * hand_scale
        self._finger_radius = FINGER_RADIUS * hand_scale
        self._palm_radii = np.full(len(self._palm_P), palm_radius)
        # Phalanx lengths are fixed (consecutive keypoints on one rigid link):
        # fixed point counts keep the point set's size constant step to step.
        rest = plant.CreateDefaultContext()
        keypoints = [plant.GetFrameByName(name, human_instance).CalcPoseInWorld(rest).translation()
                     for name in KEYPOINT_FRAMES]
        self._bone_counts = [capsule_point_count(float(np.linalg.norm(keypoints[b] - keypoints[a])),
                                                 self._finger_radius) for a, b in DIGIT_BONES]
        self._forearm_count = capsule_point_count(float(np.linalg.norm(self._elbow_F)), self._forearm_radius)
        self._poses = self.DeclareAbstractInputPort("body_poses",
                                                    AbstractValue.Make([RigidTransform()]))
        self._palm_in = self.DeclareAbstractInputPort("palm", AbstractValue.Make(PalmState()))
        self._width = self.DeclareVectorInputPort("gripper_width", 1)
        self.DeclareAbstractOutputPort("human_points", lambda: AbstractValue.Make(HumanPoints()),
                                       self._calc_points)
        self.DeclareAbstractOutputPort("palm", lambda: AbstractValue.Make(PalmState()),
                                       self._calc_palm)
        self.DeclareVectorOutputPort("delivering", 1, self._calc_delivering)

    def _calc_points(self, context, output) -> None:
        poses = self._poses.Eval(context)
        keypoints = np.array([poses[body] @ p for body, p in self._frames])
        parts = [(keypoints, np.full(len(keypoints), self._finger_radius))]
        for (a, b), count in zip(DIGIT_BONES, self._bone_counts):
            points, radii = capsule_points(keypoints[a], keypoints[b], self._finger_radius, count=count)
            parts.append((points[1:-1], radii[1:-1]))       # the ends are keypoints already
        X_WP = poses[self._palm_body]
        parts.append(((X_WP.rotation().matrix() @ self._palm_P.T).T + X_WP.translation(), self._palm_radii))
        X_WF = poses[self._forearm]
        parts.append(capsule_points(X_WF.translation(), X_WF @ self._elbow_F, self._forearm_radius,
                                    count=self._forearm_count))
        output.set_value(HumanPoints(points=np.vstack([p for p, _ in parts]),
                                     radii=np.concatenate([r for _, r in parts]),
                                     valid=True, time=context.get_time()))

    def _calc_palm(self, context, output) -> None:
        palm = self._palm_in.Eval(context)
        output.set_value(PalmState(centre=np.array(palm.centre), normal=np.array(palm.normal),
                                   is_open=bool(palm.is_open), valid=True))

    def _calc_delivering(self, context, output) -> None:
        palm = self._palm_in.Eval(context)
        holding = float(self._width.Eval(context)[0]) < HOLDING_WIDTH
        output.SetFromVector([1.0 if (palm.is_open and holding) else 0.0])
