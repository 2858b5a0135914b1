"""The space between the gripper's two finger pads, where a closing gripper
would squeeze whatever is there.

In the gripper frame the pads (URDF boxes, sliding along +-y with the finger
travel w) have their inner faces at y = +-w.  The jaws are the box between
them: the pads' extent along x and z, and |y| <= w:

    centre = (c_1 + c_2) / 2,   half sizes = (h_x, max(w, W_MIN), h_z)

(c_i the pads' centres, h the pad's half sizes).  A human sphere (centre p,
radius rho) is *in the jaws* when its clearance to that box is below a margin
(``geometry.spheres_boxes_clearance``).  The gripper interlock then lets the
gripper open but not close (``GripperInterlock.limit_closing``): the robot does
not grip a person's finger, whatever the policy asks.
"""

import numpy as np

from planning.robot_model import ArmModel
from planning.safety.geometry import BoxStack, spheres_boxes_clearance
from planning.safety.link_boxes import LinkBoxes

W_MIN = 1.0e-4          # m: the jaws' half width when the gripper is shut


class Jaws:
    def __init__(self, arm: ArmModel):
        self.links = LinkBoxes(arm, ("gripper_link",))
        self._pads = [i for i, b in enumerate(self.links.boxes) if b.slide.any()]
        if len(self._pads) != 2:
            raise ValueError(f"Jaws: expected 2 sliding finger pads on the {arm.side} gripper, "
                             f"found {len(self._pads)}")
        self._half = self.links.half_sizes[self._pads[0]]

    def box(self, q: np.ndarray, finger_travel: float) -> BoxStack:
        """The jaws at ``q`` and finger travel ``finger_travel`` (m per finger), as a stack of one."""
        rotations, centres = self.links.poses(np.asarray(q, dtype=float), finger_travel)
        a, b = self._pads
        half = np.array([self._half[0], max(float(finger_travel), W_MIN), self._half[2]])
        return BoxStack(0.5 * (centres[a] + centres[b])[None], rotations[a][None], half[None])

    def clearance(self, q: np.ndarray, finger_travel: float, points: np.ndarray,
                  radii: np.ndarray) -> float:
        """Smallest clearance (m) of the spheres to the jaws (inf without spheres)."""
        if not len(points):
            return np.inf
        return float(spheres_boxes_clearance(points, radii, self.box(q, finger_travel))[0].min())
