"""Arm-body clearance: the forearm and wrist keep off the robot's chest and
head, on the URDF's exact collision boxes.

``self_clearance`` keeps the gripper's spheres off the chest and head; the
links behind it had no row in a normal step (their spheres overshoot the
boxes and count only in the least-shortfall QP).  The closed-loop checker
found the forearm (``arm_link4``) rubbing the chest box under an oscillating
policy: contact on every other step and joint 1 at +-60-90 rad/s^2 while its
command decelerated at 4.  For every pair (link box X on ``frames``, body box
C) the exact gap d, its witness point p_X and normal n (``link_body_gaps``)
give the barrier of ``barrier.py`` on b = d - margin - barrier.margin:

    n^T J_X(p_X) v >= -alpha(b),

relaxed to what the acceleration limit can reach and scaled to a unit
gradient, as ``own_arm_clearance``.  One row per pair, always (the QP's
pattern is fixed); a pair surely farther apart than ``influence``
(``LinkBodyGaps.lower_bounds``) is a free row this step and costs no coal
query, and a pair the joints can hardly change (|gradient| < 1 mm/s per
rad/s) gets no row.
"""

import numpy as np

from planning.robot_model import ArmModel
from planning.safety.config import ArmBodyClearanceConfig
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState, fill_unit_barrier_rows
from planning.safety.link_body_gaps import LinkBodyGaps

MIN_GRADIENT = 1e-3      # m/s of gap rate per rad/s: rows below are left out


class ArmBodyClearance(Constraint):
    name = "arm_body_clearance"

    def __init__(self, arm: ArmModel, config: ArmBodyClearanceConfig | None = None):
        self.config = config or ArmBodyClearanceConfig()
        if self.config.margin < 0 or self.config.influence <= 0:
            raise ValueError(f"{self.name}: need margin >= 0 and influence > 0, got "
                             f"margin={self.config.margin}, influence={self.config.influence}")
        self.gaps = LinkBodyGaps(arm, self.config.frames)
        super().__init__(self.gaps.num_pairs)

    def distances(self, q: np.ndarray, finger_travel: float = 0.0) -> np.ndarray:
        """(links, bodies) exact gaps at ``q`` (checks and tests)."""
        poses = self.gaps.poses(q, finger_travel)
        return np.array([[self.gaps.gap(poses, b, c)[0] for c in range(self.gaps.num_bodies)]
                         for b in range(len(self.gaps.links))])

    def fill(self, state: StepState, context: StepContext, A, lo, hi):
        cfg = self.config
        self.relaxed = np.zeros(self.num_rows, dtype=bool)
        poses = self.gaps.poses(state.q, state.finger_travel)
        links, bodies = np.nonzero(self.gaps.lower_bounds(poses) <= cfg.influence)
        if not len(links):
            return
        grads, distances, frame_jacobians = np.zeros((len(links), NV)), np.zeros(len(links)), {}
        for k, (b, c) in enumerate(zip(links.tolist(), bodies.tolist())):
            distances[k], grads[k] = self.gaps.gradient(poses, b, c, frame_jacobians)
        keep = np.linalg.norm(grads, axis=1) >= MIN_GRADIENT
        if not keep.any():
            return
        rows = links[keep] * self.gaps.num_bodies + bodies[keep]
        fill_unit_barrier_rows(self, rows, grads[keep], distances[keep], cfg.margin, cfg.barrier,
                               state, context, A, lo)
