"""DepthDemand: whether the head camera's next frame needs a depth image.

    hand_observation ──► ┌─────────────┐ ──► depth_wanted (1: 1.0 or 0.0)
                         │ DepthDemand │
                         └─────────────┘

Depth is read only for a present hand: the depth-adaptive ray lifts the
pointing finger and the perception lifts the 21 keypoints to 3D; with no hand
both skip it.  At camera tick t_k the perception still holds frame k-1's
observation (it reads frame k one plant step later), so depth for frame k is
rendered when frame k-1 showed a hand:

    depth_wanted(t_k) = 1  if hand_present(observation_{k-1})  else 0.

A hand that appears in frame k therefore gets one frame with the 2D
observation and the fixed-K ray (the depth-adaptive ray's own fallback).
Policies that read depth every frame (the grounded policy's localisation)
and dataset collection leave the station's ``head_depth_wanted`` unconnected
instead (depth every tick).
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from give_drake.common.hand_types import HandObservation


class DepthDemand(LeafSystem):
    """hand_observation -> depth_wanted (see the module docstring)."""

    def __init__(self):
        LeafSystem.__init__(self)
        self._hand = self.DeclareAbstractInputPort(
            "hand_observation", AbstractValue.Make(HandObservation.empty()))
        self.DeclareVectorOutputPort("depth_wanted", BasicVector(1), self._calc)

    def _calc(self, context, output) -> None:
        present = self._hand.HasValue(context) and self._hand.Eval(context).hand_present
        output.SetAtIndex(0, 1.0 if present else 0.0)
