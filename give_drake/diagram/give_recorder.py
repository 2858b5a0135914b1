"""``GiveRecorder``: reads what GIVE saw and said into a ``GiveLog`` as the episode runs.

Ports (every input but ``human_phase`` and ``arm_state`` is optional; a missing
one leaves its part of the record empty)
  inputs  hand_observation  AbstractValue HandObservation (HandGestureSystem)
          ray_endpoint_px   vector 3 (u, v, valid) (VisualPromptSystem)
          target_mark_px    vector 3 (u, v, valid), connected only with the target mark on
          augmented_image   ImageRgba8U, the VGP image (read only with a video sink)
          semantic_state    AbstractValue SemanticState (SemanticIntentSystem)
          instruction       AbstractValue str, what the policy receives
          human_phase       AbstractValue HumanPhase (the actor's truth)
          body_poses        the plant's body poses (to ground the ray against truth)
          arm_state         vector 12, right arm [q, v]
          human_points      AbstractValue HumanPoints (what the safety filter avoids)
          palm              AbstractValue PalmState (the human's true palm)
  no outputs

Two periodic publish events, no state.  A publish at time t runs before the
updates at t, so each reads one plant step (``offset``) after the tick it records:
at the perception rate it logs the hand, the ray and the arm and
hands the augmented image with the current instruction to ``video(t, rgb, text)``;
at the SIP rate it logs SIP's queries as they are issued and answered, with
SIP's own record of each (``SemanticState.queries``: answering source, attempts,
errors, the reply's fields scrubbed of object names); a query is issued and
delivered only at SIP updates and every update's result is read, so none is
missed.  The log lives outside the context -- like
``ImageRecorder``'s sink, it is the episode's output, not simulation state.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from give_drake.common.camera import head_camera_info, head_camera_pose, project
from give_drake.common.hand_types import HandObservation
from give_drake.common.types import HumanPhase
from give_drake.diagram.give_record import GiveLog, grounded_object
from give_drake.prompt.semantic_intent_system import SemanticState
from planning.safety.inputs import HumanPoints, PalmState


def _rounded(values, digits: int = 4) -> list:
    return np.round(np.asarray(values, float), digits).tolist()


def _valid_pixel(port, context) -> tuple[float, float] | None:
    """(u, v) of a connected (u, v, valid) port, or None."""
    if not port.HasValue(context):
        return None
    u, v, valid = port.Eval(context)
    return (float(u), float(v)) if valid > 0.5 and np.isfinite(u) and np.isfinite(v) else None


class GiveRecorder(LeafSystem):
    def __init__(self, log: GiveLog, period: float, offset: float, sip_period: float,
                 sip_offset: float,
                 object_bodies: dict, X_WC: RigidTransform, K: np.ndarray,
                 body_poses_model: AbstractValue, video=None):
        """``object_bodies``: object name -> body index in ``body_poses``;
        ``X_WC``, ``K``: the head camera (to project the objects' true centres)."""
        super().__init__()
        self._log, self._video = log, video
        self._object_bodies, self._X_WC, self._K = dict(object_bodies), X_WC, np.asarray(K)
        self._hand = self.DeclareAbstractInputPort("hand_observation",
                                                   AbstractValue.Make(HandObservation()))
        self._ray = self.DeclareVectorInputPort("ray_endpoint_px", 3)
        self._mark = self.DeclareVectorInputPort("target_mark_px", 3)
        self._augmented = self.DeclareAbstractInputPort("augmented_image",
                                                        AbstractValue.Make(ImageRgba8U()))
        self._semantic = self.DeclareAbstractInputPort("semantic_state",
                                                       AbstractValue.Make(SemanticState()))
        self._instruction = self.DeclareAbstractInputPort("instruction", AbstractValue.Make(""))
        self._phase = self.DeclareAbstractInputPort("human_phase",
                                                    AbstractValue.Make(HumanPhase.RELAXED))
        self._body_poses = self.DeclareAbstractInputPort("body_poses", body_poses_model)
        self._arm = self.DeclareVectorInputPort("arm_state", 12)
        self._human_points = self.DeclareAbstractInputPort("human_points",
                                                           AbstractValue.Make(HumanPoints()))
        self._palm = self.DeclareAbstractInputPort("palm", AbstractValue.Make(PalmState()))
        self._previous_sip = SemanticState()
        self.DeclarePeriodicPublishEvent(period, offset, self._record_tick)
        self.DeclarePeriodicPublishEvent(sip_period, sip_offset, self._record_sip)

    # --- perception tick ------------------------------------------------------

    def _record_tick(self, context) -> EventStatus:
        t = context.get_time()
        phase = HumanPhase(self._phase.Eval(context)).name
        self._note_instruction(context, t)
        if self._hand.HasValue(context):
            self._log.add_hand(t, phase, self._hand.Eval(context))
            self._record_ray(context, t, phase)
        self._record_arm(context, t)
        if self._video is not None and self._augmented.HasValue(context):
            image = self._augmented.Eval(context)
            self._video(t, np.array(image.data[:, :, :3], copy=True),
                        self._log.current_instruction())
        return EventStatus.Succeeded()

    def _record_ray(self, context, t: float, phase: str) -> None:
        objects = self._object_pixels(context)
        endpoint = _valid_pixel(self._ray, context)
        tick = {"time": t, "true_phase": phase,
                "endpoint_px": None if endpoint is None else _rounded(endpoint, 1),
                "object": grounded_object(endpoint, objects)}
        if self._mark.HasValue(context):
            mark = _valid_pixel(self._mark, context)
            tick.update(mark_px=None if mark is None else _rounded(mark, 1),
                        mark_object=grounded_object(mark, objects))
        self._log.vgp.append(tick)

    def _object_pixels(self, context) -> dict:
        poses = self._body_poses.Eval(context)
        names = list(self._object_bodies)
        points = np.array([poses[self._object_bodies[n]].translation() for n in names])
        uv, p_C = project(points, self._X_WC, self._K)
        return {n: uv[i] for i, n in enumerate(names) if p_C[i, 2] > 0}

    def _record_arm(self, context, t: float) -> None:
        sample = {"time": t, "q": _rounded(self._arm.Eval(context)[:6])}
        if self._human_points.HasValue(context):
            points = self._human_points.Eval(context)
            if points.valid and len(points.points):
                sample["human_points"] = _rounded(points.points, 3)
                sample["human_radii"] = _rounded(points.radii, 3)
        if self._palm.HasValue(context):
            palm = self._palm.Eval(context)
            if palm.valid:
                sample["palm"] = {"centre": _rounded(palm.centre), "normal": _rounded(palm.normal),
                                  "open": bool(palm.is_open)}
        self._log.arm.append(sample)

    def _note_instruction(self, context, t: float) -> None:
        if not self._instruction.HasValue(context):
            return
        text = self._instruction.Eval(context)
        if text != self._log.current_instruction():
            self._log.instructions.append((t, text))

    # --- SIP ---------------------------------------------------------------------

    def _record_sip(self, context) -> EventStatus:
        if not self._semantic.HasValue(context):
            return EventStatus.DidNothing()
        t = context.get_time()
        now, before = self._semantic.Eval(context), self._previous_sip
        if before.pending and now.pending_id != before.pending_id:
            self._close_query(context, before, now, t)
        if now.pending and now.pending_id != before.pending_id:
            self._log.sip.append({"query_id": now.pending_id, "trigger_time": now.pending_since,
                                  "gesture": now.phase_gesture, "phase_index": now.phase_index,
                                  "status": "pending"})
        elif now.query_count > before.query_count and not now.pending:
            self._log.sip.append({"query_id": None, "trigger_time": t,
                                  "gesture": now.phase_gesture, "phase_index": now.phase_index,
                                  "status": "not_issued", "error": now.last_error})
        self._note_instruction(context, t)
        self._previous_sip = now
        return EventStatus.Succeeded()

    def _close_query(self, context, before: SemanticState, now: SemanticState, t: float) -> None:
        """Complete the record of the query ``before`` had pending from SIP's own
        QueryRecord of it (source, attempts, errors, scrubbed reply)."""
        query = next(q for q in reversed(self._log.sip) if q["query_id"] == before.pending_id)
        query["delivered_time"] = t
        query["latency_s"] = t - query["trigger_time"]
        sip_record = now.queries[-1] if len(now.queries) > len(before.queries) else None
        if sip_record is not None:
            query.update(source=sip_record.source, attempts=sip_record.attempts,
                         error=sip_record.error, reply=sip_record.reply or None)
        if now.pending or (sip_record is not None and sip_record.source == "superseded"):
            query["status"] = "superseded"
        elif sip_record is None or sip_record.source == "none":
            query["status"] = "failed"
            query.setdefault("error", now.last_error)
        else:
            query["status"] = "delivered"
            semantic = now.semantic
            query["parsed"] = (None if semantic is None else
                               {"gesture_text": semantic.gesture_text,
                                "task_text": semantic.task_text})
            query["instruction"] = (self._instruction.Eval(context)
                                    if self._instruction.HasValue(context) else None)

def AddGiveRecorder(builder, scenario, station, plant, actor, arm_state_port, prompt: dict,
                    video=None) -> GiveLog:
    """Add a GiveRecorder reading the station, the actor, the arm and -- when the
    head camera runs -- GIVE's ports (``prompt``, as ``_add_perception_and_prompt``
    returns them); returns the log it fills."""
    log = GiveLog()
    period = 1.0 / scenario.head_camera.rate_hz
    objects = {p.name: int(plant.GetBodyByName(p.name).index()) for p in scenario.objects}
    K = np.array(head_camera_info(scenario.head_camera).intrinsic_matrix())
    recorder = builder.AddNamedSystem("give_recorder", GiveRecorder(
        log, period, 2 * scenario.time_step, scenario.prompt.update_period_s, scenario.time_step,
        objects, head_camera_pose(plant), K, plant.get_body_poses_output_port().Allocate(),
        video=video))
    for name in ("hand_observation", "ray_endpoint_px", "target_mark_px", "augmented_image",
                 "semantic_state", "instruction"):
        if name in prompt:
            builder.Connect(prompt[name], recorder.GetInputPort(name))
    builder.Connect(actor.GetOutputPort("phase"), recorder.GetInputPort("human_phase"))
    builder.Connect(actor.GetOutputPort("palm"), recorder.GetInputPort("palm"))
    builder.Connect(station.GetOutputPort("body_poses"), recorder.GetInputPort("body_poses"))
    builder.Connect(arm_state_port, recorder.GetInputPort("arm_state"))
    if builder.HasSubsystemNamed("human_for_safety"):
        truth = builder.GetSubsystemByName("human_for_safety")
        builder.Connect(truth.GetOutputPort("human_points"), recorder.GetInputPort("human_points"))
    return log
