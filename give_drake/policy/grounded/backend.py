"""The ``grounded`` policy backend: a real, non-learned policy driven by GIVE.

It reads only what GIVE produces -- the hand observation (gesture, 21
keypoints, lifted with depth), the VGP ray (its end pixel, the depth-adaptive
ray's 3D hit), the SIP instruction -- plus the raw head RGB-D frame, the head
camera's pose and intrinsics, and the robot state.  Never the privileged
``object_poses``, ``human_phase`` or ``palm`` (they are left unconnected).

Every ``vote_period`` (``observe``, the head camera's 10 Hz):

  1. While the hand points, the objects on the table are segmented from the
     head depth + colour (``localisation``) and the one GIVE grounds in this
     frame (``targeting``, by ``vgp.mode``) gets a vote.  Every object seen
     keeps its latest estimated centre (the obstacles of the plans).

At every replan (``act``):

  2. ``phases.PhaseTracker``: pick when the pointing phase's SIP instruction
     arrives (SIP ``none``: the pointing gesture held ``stable_time`` s); hand
     over when the open-palm phase's arrives (or the open palm held).
  3. Pick: the object with the most votes (ties: the latest) is the target,
     re-localised in the current frame when visible; the expert's planner
     (``MotionPlanner``) plans the grasp from the estimated poses.
  4. While the palm is open its centre and normal are estimated from the
     lifted keypoints (``palm``).  Once the open palm has been held
     ``stable_time`` s the planner's delivery onto the combined estimate
     starts, its clock stopped over the palm until the handover phase (the
     open-palm instruction) starts: then it lowers and releases.
  5. While it holds the object and waits for the palm, the object stays low,
     near its lift point (``staging_allowed``): held up at the transit height
     it sat on the head camera's line of sight to the palm and hid the gesture
     the robot waited for.

Stages as the expert's (``ExpertStage``): WAIT, GRASP, HOLD, DELIVER, DONE.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from pydrake.math import RigidTransform

from give_drake.common.camera import CameraIntrinsics
from give_drake.policy.config import ExpertConfig, GroundedConfig, PolicyConfig
from give_drake.policy.expert import ExpertStage
from give_drake.policy.grounded.localisation import segment_table_objects
from give_drake.policy.grounded.palm import combine_palms, palm_from_observation
from give_drake.policy.grounded.phases import PhaseTracker
from give_drake.policy.grounded.targeting import grounded_object
from give_drake.policy.motion_planner import MotionPlanner, PlanningView
from planning.action_chunk import ActionChunk


class GroundedBackend(MotionPlanner):
    """Decisions from GIVE's outputs; plans from the expert's ``MotionPlanner``."""

    def __init__(self, scenario, policy: PolicyConfig, config: GroundedConfig | None = None,
                 expert: ExpertConfig | None = None):
        self.grounded = config or GroundedConfig()
        self.vgp_mode = scenario.vgp.mode
        self.table = scenario.table
        cam = scenario.head_camera
        self.intrinsics = CameraIntrinsics.from_fov(cam.width, cam.height, cam.fov_y_deg)
        self.phases = PhaseTracker(scenario.prompt.backend != "none", self.grounded.stable_time)
        super().__init__(scenario, policy, expert)
        self.target = None
        # Set by a PolicySystem that calls ``observe`` every ``observe_period``;
        # otherwise (openpi's serve_policy) ``act`` looks at its own frame.
        self.frames_observed = False
        # Not the scenario's handover position (that is the simulator's truth):
        # only a height prior until the palm is seen, then the estimate.
        self.expected_palm = np.array([np.nan, np.nan,
                                       self.table.height + self.grounded.palm_height_prior])

    def reset(self) -> None:
        super().reset()
        self.stage = ExpertStage.WAIT
        self.target = None
        self.votes: list[str] = []
        self.objects: dict = {}           # name -> TableObject, latest estimate
        self._palms: list[tuple] = []
        self.palm = None
        self.phases.reset()

    # --- decisions -------------------------------------------------------------
    @property
    def observe_period(self) -> float:
        """s between ``observe`` calls (the PolicySystem's per-frame event)."""
        return self.grounded.vote_period

    def observe(self, obs) -> None:
        """One camera frame: a vote for the object GIVE grounds while the hand points."""
        if self.stage == ExpertStage.WAIT and _gesture(obs) == "pointing":
            self._vote(obs)

    def act(self, obs) -> ActionChunk:
        self.advance_clock(obs)
        if not self.frames_observed:        # no per-frame hook (serve_policy): look now
            self.observe(obs)
        gesture = _gesture(obs)
        if gesture == "open_palm" and obs.head_camera_pose is not None:
            self._observe_palm(obs)
        self.phases.update(obs.time, gesture, obs.instruction)
        if self.stage == ExpertStage.WAIT and self.phases.pick and \
                len(self.votes) >= self.grounded.min_votes:
            self._pick(obs)
        elif self.stage == ExpertStage.GRASP and self.plan_finished:
            self.stage = ExpertStage.HOLD
        if self.stage == ExpertStage.HOLD and self.phases.palm_shown and self.palm is not None:
            self._deliver(obs)
        elif self.stage == ExpertStage.DELIVER and self.plan_finished:
            self.stage = ExpertStage.DONE
        if self.phases.handover:
            self.hold_at = np.inf
        return self.chunk(obs.time)

    def staging_allowed(self, point: np.ndarray, lifted: np.ndarray) -> bool:
        """Wait low: at most ``wait_raise_max`` above the lift point (the camera
        looks down on the palm, so an object held up at palm height hides it)."""
        return point[2] <= lifted[2] + self.grounded.wait_raise_max + 1e-9

    def _segment(self, obs) -> list:
        if obs.head_rgb is None or obs.head_depth is None or obs.head_camera_pose is None:
            return []
        found = segment_table_objects(obs.head_rgb, obs.head_depth, self.intrinsics,
                                      obs.head_camera_pose, self.table, self.grounded)
        self.objects.update({o.name: o for o in found})
        return found

    def _vote(self, obs) -> None:
        name = grounded_object(self.vgp_mode, obs.hand, obs.ray_end_px, obs.ray_hit_W,
                               self._segment(obs), self.grounded)
        if name is not None:
            self.votes.append(name)

    def _pick(self, obs) -> None:
        counts = Counter(self.votes)
        best = max(counts.values())
        self.target = next(n for n in reversed(self.votes) if counts[n] == best)
        self._segment(obs)                  # the latest view of the table, hand lowered
        self.start_plan(self.plan_grasp(self._view(obs)), obs.time)
        self.stage = ExpertStage.GRASP

    def _observe_palm(self, obs) -> None:
        estimate = palm_from_observation(obs.hand, obs.head_camera_pose[:3, 3])
        if estimate is not None:
            self._palms = (self._palms + [estimate])[-self.grounded.palm_frames:]
            self.palm = combine_palms(self._palms)
            self.expected_palm = np.asarray(self.palm.centre, float)

    def _deliver(self, obs) -> None:
        """The planner's delivery; until the handover phase starts its clock
        stops over the palm (at the end of the carry), before lowering."""
        self.start_plan(self.plan_delivery(self._view(obs)), obs.time)
        self.stage = ExpertStage.DELIVER
        if not self.phases.handover:
            self.hold_at = next(s.end for s in self.timeline.segments if s.label == "carry")

    def decision_record(self) -> dict:
        """What it decided from GIVE's outputs, for the episode record: the chosen
        target, the votes per object, the estimated object centres and palm."""
        palm = None if self.palm is None else {"centre": self.palm.centre.tolist(),
                                               "normal": self.palm.normal.tolist()}
        return {"target": self.target, "stage": self.stage.name, "votes": dict(Counter(self.votes)),
                "estimated_centres": {n: o.centre_W.tolist() for n, o in self.objects.items()},
                "palm_estimate": palm}

    def _view(self, obs) -> PlanningView:
        poses = {name: RigidTransform(o.centre_W) for name, o in self.objects.items()}
        return PlanningView(obs.time, obs.arm_q, poses, self.palm)


def make_grounded(plant, scenario, config: PolicyConfig) -> GroundedBackend:
    return GroundedBackend(scenario, config, getattr(scenario, "grounded", None),
                           getattr(scenario, "expert", None))


def _gesture(obs) -> str:
    hand = obs.hand
    return hand.gesture if hand is not None and hand.hand_present else "none"
