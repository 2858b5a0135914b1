"""DepthDemand: whether the head camera's next frame needs a depth image.

    hand_observation ──► ┌─────────────┐ ──► depth_wanted (1: 1.0 or 0.0)
                         │ DepthDemand │
                         └─────────────┘

In an episode whose policy reads no depth, the one consumer of the head depth
is the depth-adaptive ray, and it draws a ray only for a pointing hand (the
fixed-K ray it starts from needs the pointing gesture); the perception's 3D
keypoint lift is read only by the grounded policy, which gets depth in every
frame instead.  At camera tick t_k the perception still holds frame k-1's
observation (it reads frame k one plant step later), so

    depth_wanted(t_k) = 1  if observation_{k-1} is a present hand whose gesture
                           is in ``gestures`` (default: pointing), else 0.

The first pointing frame after another gesture therefore gets the fixed-K ray
(the depth-adaptive ray's own fallback) and a 2D-only observation; from the
next frame on the ray is depth-adaptive.  With ``gestures`` empty no depth is
ever rendered (VGP modes without depth).  Policies that read depth every frame
and dataset collection leave the station's ``head_depth_wanted`` unconnected
(depth at every tick).
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from give_drake.common.hand_types import HandObservation


class DepthDemand(LeafSystem):
    """hand_observation -> depth_wanted (see the module docstring)."""

    def __init__(self, gestures=("pointing",)):
        LeafSystem.__init__(self)
        self._gestures = tuple(gestures)
        self._hand = self.DeclareAbstractInputPort(
            "hand_observation", AbstractValue.Make(HandObservation.empty()))
        self.DeclareVectorOutputPort("depth_wanted", BasicVector(1), self._calc)

    def _calc(self, context, output) -> None:
        wanted = False
        if self._hand.HasValue(context):
            observation = self._hand.Eval(context)
            wanted = observation.hand_present and observation.gesture in self._gestures
        output.SetAtIndex(0, 1.0 if wanted else 0.0)
