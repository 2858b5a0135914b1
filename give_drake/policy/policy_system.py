"""PolicySystem: observations in, an action chunk out, on a fixed schedule.

Every ``replan_period`` seconds (``policy.replan_period``, or the backend's own
``replan_period`` where it has one) the system gathers a ``PolicyObservation`` from
its inputs and asks the configured backend for an ``ActionChunk`` (H waypoints
of right-TCP pose + gripper width, due at ``start_time + k * step``).  The chunk
is held in abstract state and goes to the ChunkSmootherSystem.

Ports
  input  ``augmented_image``  ImageRgba8U (the GIVE-augmented head image), optional
  input  ``wrist_image``      ImageRgba8U, optional
  input  ``robot_state``      vector 14 (openpi R1-Lite convention), optional
  input  ``arm_state``        vector 12: right arm q, v
  input  ``instruction``      AbstractValue[str], optional
  input  ``head_rgb``         ImageRgba8U, the raw head image, optional
  input  ``head_depth``       ImageDepth32F, the head depth image, optional
  input  ``head_camera_pose`` AbstractValue[RigidTransform] X_WC, optional
  input  ``hand_observation`` AbstractValue[HandObservation], optional
  input  ``ray_endpoint_px``  vector 3 (u, v, valid): the VGP ray's end, optional
  input  ``ray_hit_W``        vector 4 (x, y, z, valid): its 3D hit, optional
  input  ``body_poses``       plant body poses -- privileged (expert only)
  input  ``human_phase``      AbstractValue[HumanPhase] -- privileged (expert only)
  input  ``palm``             AbstractValue[PalmState] -- privileged (expert only)
  output ``action_chunk``     AbstractValue[ActionChunk]
  output ``policy_error``     vector 1: 1.0 once the backend failed (it then holds)
  output ``policy_compute_time`` vector 1: wall seconds of the last chunk

Backends are named in ``give_drake.policy.config.POLICY_BACKENDS`` (name ->
"module:factory", loaded lazily by ``give_drake.policy.factory``); each factory is
``(plant, scenario, config) -> backend`` whose object has ``reset()`` and
``act(observation) -> ActionChunk``; a backend with an ``observe_period`` (s) also
gets ``observe(observation)`` that often, between replans (the grounded
backend's per-frame votes), and is told so (``frames_observed = True``); its
failure is reported at the next replan.  A backend that raises is reported through
``policy_error`` and the robot holds (an empty chunk) -- never an exception in
the diagram; ``error_reason(context)`` says when and why in one line.  The privileged inputs exist for the expert (the stand-in for the
paper's teleoperator); learned backends must not read them.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from give_drake.common.hand_types import HandObservation
from planning.action_chunk import ActionChunk
from give_drake.policy.config import PolicyConfig
from give_drake.policy.factory import make_backend
from give_drake.policy.observation import PolicyObservation
from give_drake.common.contexts import own_context

LOG = logging.getLogger(__name__)


class PolicySystem(LeafSystem):
    def __init__(self, plant, scenario, config: PolicyConfig, backend=None):
        super().__init__()
        self.config = config
        self._backend = backend or make_backend(plant, scenario, config)
        self._backend_name = config.backend if backend is None else type(backend).__name__
        self._fruit_bodies = {p.name: int(plant.GetBodyByName(p.name).index())
                              for p in scenario.objects}
        image = AbstractValue.Make(ImageRgba8U())
        self._aug_in = self.DeclareAbstractInputPort("augmented_image", image)
        self._wrist_in = self.DeclareAbstractInputPort("wrist_image", image)
        self._state14_in = self.DeclareVectorInputPort("robot_state", 14)
        self._arm_in = self.DeclareVectorInputPort("arm_state", 12)
        self._instruction_in = self.DeclareAbstractInputPort("instruction", AbstractValue.Make(""))
        self._head_rgb_in = self.DeclareAbstractInputPort("head_rgb", image)
        self._head_depth_in = self.DeclareAbstractInputPort(
            "head_depth", AbstractValue.Make(ImageDepth32F()))
        self._camera_pose_in = self.DeclareAbstractInputPort(
            "head_camera_pose", AbstractValue.Make(RigidTransform()))
        self._hand_in = self.DeclareAbstractInputPort(
            "hand_observation", AbstractValue.Make(HandObservation()))
        self._ray_end_in = self.DeclareVectorInputPort("ray_endpoint_px", 3)
        self._ray_hit_in = self.DeclareVectorInputPort("ray_hit_W", 4)
        self._poses_in = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._phase_in = self.DeclareAbstractInputPort("human_phase", AbstractValue.Make(0))
        self._palm_in = self.DeclareAbstractInputPort("palm", AbstractValue.Make(None))
        self._chunk = self.DeclareAbstractState(AbstractValue.Make(ActionChunk.empty()))
        self._status = self.DeclareDiscreteState(2)          # [error, compute seconds]
        self._reason = self.DeclareAbstractState(AbstractValue.Make(""))   # why it failed
        self.DeclareStateOutputPort("action_chunk", self._chunk)
        self.DeclareVectorOutputPort("policy_error", 1, self._calc_error,
                                     prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareVectorOutputPort("policy_compute_time", 1, self._calc_compute_time,
                                     prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareInitializationUnrestrictedUpdateEvent(self._reset)
        # A backend may set its own period (the flow backend executes whole chunks).
        self.replan_period = float(getattr(self._backend, "replan_period", 0.0)
                                   or config.replan_period)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.replan_period, 0.0, self._replan)
        observe_period = getattr(self._backend, "observe_period", None)
        if observe_period:
            self.DeclarePeriodicPublishEvent(observe_period, 0.0, self._observe_frame)
            self._backend.frames_observed = True
        self._observe_error: Exception | None = None

    @property
    def backend(self):
        return self._backend

    def _reset(self, context, state) -> None:
        self._backend.reset()
        self._observe_error = None

    def _observe_frame(self, context) -> None:
        """The backend's per-frame look (a publish: the backend keeps what it
        learns; a failure waits for the next replan, which records it)."""
        if self._observe_error is not None or context.get_discrete_state(self._status).value()[0] > 0:
            return
        try:
            self._backend.observe(self._observe(context))
        except Exception as e:                 # reported by _replan
            self._observe_error = e

    def _replan(self, context, state) -> None:
        errored = context.get_discrete_state(self._status).value()[0] > 0
        if errored:
            return
        start = time.perf_counter()
        try:
            if self._observe_error is not None:
                raise self._observe_error
            chunk = self._backend.act(self._observe(context))
            error = chunk.validation_error()
            if error:
                raise ValueError(f"backend returned an invalid chunk: {error}")
        except Exception as e:                 # a failed policy must not crash the episode
            reason = " ".join(str(e).split()) or type(e).__name__
            LOG.error("policy backend '%s' failed at t=%.2f: %s",
                      self._backend_name, context.get_time(), reason)
            state.get_mutable_abstract_state(self._reason).set_value(
                f"t={context.get_time():.2f} s: {reason}")
            state.get_mutable_abstract_state(self._chunk).set_value(
                ActionChunk.empty(context.get_time()))
            state.get_mutable_discrete_state().get_mutable_vector(self._status).set_value([1.0, 0.0])
            return
        state.get_mutable_abstract_state(self._chunk).set_value(chunk)
        state.get_mutable_discrete_state().get_mutable_vector(self._status).set_value(
            [0.0, time.perf_counter() - start])

    def error_reason(self, context) -> str | None:
        """One line: when and why the backend failed (None while it has not); accepts
        this system's context or the root context of a diagram holding it."""
        context = own_context(self, context)
        return context.get_abstract_state(self._reason).get_value() or None

    def _observe(self, context) -> PolicyObservation:
        arm = self._arm_in.Eval(context)
        obs = PolicyObservation(time=context.get_time(), arm_q=arm[:6].copy(), arm_v=arm[6:].copy())
        if self._state14_in.HasValue(context):
            obs.robot_state = self._state14_in.Eval(context).copy()
        if self._aug_in.HasValue(context):
            obs.augmented_image = self._aug_in.Eval(context).data[:, :, :3]
        if self._wrist_in.HasValue(context):
            obs.wrist_image = self._wrist_in.Eval(context).data[:, :, :3]
        if self._instruction_in.HasValue(context):
            obs.instruction = self._instruction_in.Eval(context)
        self._observe_give(context, obs)
        if self._poses_in.HasValue(context):
            poses = self._poses_in.Eval(context)
            obs.object_poses = {n: poses[i] for n, i in self._fruit_bodies.items()}
        if self._phase_in.HasValue(context):
            obs.human_phase = self._phase_in.Eval(context)
        if self._palm_in.HasValue(context):
            obs.palm = self._palm_in.Eval(context)
        return obs

    def _observe_give(self, context, obs: PolicyObservation) -> None:
        """The head RGB-D frame, the camera pose, the hand and the VGP ray."""
        if self._head_rgb_in.HasValue(context):
            obs.head_rgb = self._head_rgb_in.Eval(context).data[:, :, :3]
        if self._head_depth_in.HasValue(context):
            depth = self._head_depth_in.Eval(context).data
            if depth.size:               # empty: no depth rendered this frame
                obs.head_depth = depth[:, :, 0] if depth.ndim == 3 else depth
        if self._camera_pose_in.HasValue(context):
            obs.head_camera_pose = self._camera_pose_in.Eval(context).GetAsMatrix4()
        if self._hand_in.HasValue(context):
            obs.hand = self._hand_in.Eval(context)
        obs.ray_end_px = _flagged_point(self._ray_end_in, context)
        obs.ray_hit_W = _flagged_point(self._ray_hit_in, context)

    def _calc_error(self, context, output) -> None:
        output.SetFromVector([context.get_discrete_state(self._status).value()[0]])

    def _calc_compute_time(self, context, output) -> None:
        output.SetFromVector([context.get_discrete_state(self._status).value()[1]])


def _flagged_point(port, context) -> np.ndarray | None:
    """The point of a (..., valid) vector input, None when unconnected or invalid."""
    if not port.HasValue(context):
        return None
    value = np.asarray(port.Eval(context), float)
    point = value[:-1]
    return point.copy() if value[-1] > 0.5 and np.all(np.isfinite(point)) else None
