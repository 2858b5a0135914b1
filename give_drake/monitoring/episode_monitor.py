"""EpisodeMonitor: the paper's staged success metrics and HandoverSim-style flags.

Every ``update_period`` the monitor samples the plant (body poses, contacts), the
gripper width, the human's phase and palm, and the optional safety / policy
signals, and advances an abstract ``EpisodeMetrics`` state.  Notation: p_T the
gripper TCP (frame ``tcp_frame``), p_k the centre of fruit k, z_k^0 its rest
height (table top + ``FRUIT_REST_HEIGHT``), w the gripper opening width, c and n
the palm-surface centre and normal, t the sim time.

Stages (cumulative: a stage is only looked for once the previous one holds)

Identify   the first fruit with |p_T - p_k| <= approach_radius is the target.
           Otherwise ``wrong_target`` and nothing later can succeed.
Grasp      the target is *held* -- |p_T - p_target| <= hold_radius and
           z_target >= z_target^0 + lift_height -- continuously for hold_duration.
           Gripper *closed at the target*: |p_T - p_target| <= approach_radius and
           w <= w_max - close_width_drop (w_max: widest opening seen).  No lift
           within grasp_lift_timeout of the first close -> ``grasp_miss``.  Once
           the target has been lifted while held, its offset in the TCP frame,
           o = R_WT^T (p_target - p_T), moving by |o - o_lift| > drop_distance from
           where it sat at the lift, before the gripper has released it -> ``drop``
           (a held fruit keeps o however the gripper turns).  A thin fruit (the
           carrot, held at ~2 cm) falls out as soon as the grip force goes, the
           fingers parted by only a few mm: if it leaves while w > w_min +
           release_onset_width (the fingers parting; a squeezing hold's width
           varies by < 0.3 mm in the expert's demonstrations, and a fruit slipping
           out of a closed grip narrows it) or within release_slip_window after
           the fingers closed again (the slip shows only once the fruit has
           moved drop_distance, ~0.1 s of fall, and a policy may re-close the
           gripper meanwhile), it was released, not dropped; the release is then
           judged where it began (the first sample of the opening, or the last
           one with the fruit still held).
React      after Grasp, let d(t) = |p_T - c|.  From t_0 = max(palm visible, Grasp)
           with d_0 = d(t_0): React when d_0 - d(t) > react_motion_threshold with
           t - t_0 <= react_time_bound.  Before the palm is visible (human phase
           PALM_OPEN or DONE), d is measured to the scenario's handover position
           from its value at Grasp, and the same test is ``premature_move``.
Handover   *release*: after the lift, w > w_min + release_width_increase (w_min:
           narrowest width since the lift), or a thin fruit let go (Grasp, above).  At the release, with h = (p - c).n and
           r = |(p - c) - h n|, the target must lie in the zone r <= release_zone_radius,
           release_zone_min_height <= h <= release_zone_max_height, and the palm must
           be visible; otherwise ``premature_release``.  After a good release the
           target *rests*: r <= palm_footprint_radius, rest_min_height <= h <=
           rest_max_height, speed |dp/dt| (finite difference between samples) <=
           rest_max_speed, for rest_duration -> Handover (when React holds).

Flags also: ``human_contact`` (any point-pair or hydroelastic contact between a
robot and a human geometry), ``safety_stop`` / ``policy_error`` (input >= 0.5
at a sample), ``timeout`` (no Handover when ``results`` is asked; every failed
episode has it, ``failure`` names the earliest flag instead).  Events between
samples are missed, so keep update_period well below the motions' time scales;
a discrete plant's contact results are those of its last step (sampled ports).

Ports
  inputs   body_poses (AbstractValue list[RigidTransform], the plant's body poses),
           gripper_width (1), human_phase (AbstractValue HumanPhase),
           palm (AbstractValue PalmState), contact_results (AbstractValue ContactResults),
           safety_stop (1, optional), policy_error (1, optional),
           policy_compute_time (1, optional: seconds of the last chunk; a new
           sample whenever the value changes, NaN or < 0 = no chunk yet)
  outputs  metrics (AbstractValue EpisodeMetrics),
           robot_has_object (1: 1.0 while the confirmed grasp still holds the target),
           object_on_palm (1: 1.0 once the target has rested on the palm)
  -- the two vector outputs feed HumanActor's inputs of the same names.
"""

import copy
import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

from give_drake.station.human_actor import HumanPhase, PalmState
from give_drake.monitoring.config import MonitorConfig
from give_drake.scenario import FRUIT_REST_HEIGHT, Scenario
from give_drake.common.contexts import own_context

PALM_VISIBLE = (HumanPhase.PALM_OPEN, HumanPhase.DONE)
STAGES = ("identify", "grasp", "react", "handover")
FLAGS = ("wrong_target", "grasp_miss", "drop", "premature_move", "premature_release",
         "human_contact", "safety_stop", "policy_error")


@dc.dataclass
class EpisodeMetrics:
    """What the monitor has seen so far (times in sim seconds, None = not yet)."""

    identify: bool = False
    grasp: bool = False
    react: bool = False
    handover: bool = False
    wrong_target: bool = False
    grasp_miss: bool = False
    drop: bool = False
    premature_move: bool = False
    premature_release: bool = False
    human_contact: bool = False
    safety_stop: bool = False
    policy_error: bool = False
    flag_times: dict = dc.field(default_factory=dict)
    first_approached: str | None = None
    human_contact_pair: str | None = None
    # event times
    identify_time: float | None = None
    close_time: float | None = None      # gripper first closed at the target
    lift_time: float | None = None       # start of the hold that confirmed Grasp
    grasp_time: float | None = None      # Grasp confirmed (lift_time + hold_duration)
    palm_visible_time: float | None = None
    react_start_time: float | None = None  # t_0 of the React window
    react_time: float | None = None
    release_time: float | None = None
    released_in_zone: bool = False
    release_place: list | None = None    # [r, h] of the target at the release (palm coordinates, m)
    rest_start_time: float | None = None
    rested_on_palm: bool = False
    handover_time: float | None = None   # resting confirmed
    # tracking
    lifted: bool = False                 # target has been lifted while held
    lift_offset: list | None = None      # target in the TCP frame at the lift
    held_now: bool = False
    hold_start: float | None = None
    max_width: float = 0.0
    min_width_since_lift: float = math.inf
    opening_start: list | None = None    # [t, x, y, z, phase] where the fingers last began to part
    opening_end: float | None = None     # when they closed again (None: still parted)
    premove_reference: float | None = None
    react_reference: float | None = None
    previous_target: list | None = None
    previous_time: float | None = None
    last_time: float = 0.0
    compute_times: list = dc.field(default_factory=list)
    last_compute_time: float | None = None

    def __deepcopy__(self, memo):
        """Fields are scalars or flat containers of scalars; Drake copies the
        abstract state at every update, so a generic deepcopy would dominate."""
        clone = copy.copy(self)
        clone.flag_times = dict(self.flag_times)
        clone.compute_times = list(self.compute_times)
        for name in ("lift_offset", "previous_target"):
            value = getattr(self, name)
            setattr(clone, name, None if value is None else list(value))
        return clone

    def raise_flag(self, name: str, t: float) -> None:
        if not getattr(self, name):
            setattr(self, name, True)
            self.flag_times[name] = t


@dc.dataclass
class _Sample:
    t: float
    X_WT: RigidTransform
    tcp: np.ndarray
    fruits: dict
    width: float
    phase: HumanPhase
    palm: PalmState
    contact: ContactResults


def _palm_coordinates(p: np.ndarray, palm: PalmState) -> tuple[float, float]:
    """(r, h): distance from the palm axis and height along the palm normal."""
    n = np.asarray(palm.normal, float)
    n = n / np.linalg.norm(n)
    d = p - np.asarray(palm.centre, float)
    h = float(d @ n)
    return float(np.linalg.norm(d - h * n)), h


class EpisodeMonitor(LeafSystem):
    """Samples the episode and keeps the staged metrics (see the module docstring)."""

    def __init__(self, plant, scenario: Scenario, config: MonitorConfig | None = None):
        LeafSystem.__init__(self)
        config = config or MonitorConfig()
        config.validate()
        self._config = config
        self._target = scenario.target
        self._handover_position = np.asarray(scenario.human.handover_palm_position, float)
        self._resolve_plant(plant, scenario)

        self._metrics_index = self.DeclareAbstractState(AbstractValue.Make(EpisodeMetrics()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.update_period, 0.0, self._update)
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorInputPort("gripper_width", 1)
        self.DeclareAbstractInputPort("human_phase", AbstractValue.Make(HumanPhase.RELAXED))
        self.DeclareAbstractInputPort("palm", AbstractValue.Make(PalmState()))
        self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        for name in ("safety_stop", "policy_error", "policy_compute_time"):
            self.DeclareVectorInputPort(name, 1)
        state_only = {self.xa_ticket()}
        self.DeclareAbstractOutputPort("metrics", lambda: AbstractValue.Make(EpisodeMetrics()),
                                       self._calc_metrics, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("robot_has_object", 1, self._calc_has_object,
                                     prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("object_on_palm", 1, self._calc_on_palm,
                                     prerequisites_of_calc=state_only)

    # --- plant handles ------------------------------------------------------------

    def _resolve_plant(self, plant, scenario: Scenario) -> None:
        c = self._config
        if not plant.HasModelInstanceNamed(c.robot_model):
            raise ValueError(f"EpisodeMonitor: the plant has no model instance '{c.robot_model}'")
        robot = plant.GetModelInstanceByName(c.robot_model)
        if not plant.HasFrameNamed(c.tcp_frame, robot):
            raise ValueError(f"EpisodeMonitor: model '{c.robot_model}' has no frame "
                             f"'{c.tcp_frame}'")
        frame = plant.GetFrameByName(c.tcp_frame, robot)
        self._tcp_body = int(frame.body().index())
        self._X_BT = frame.GetFixedPoseInBodyFrame()
        if scenario.target not in [p.name for p in scenario.objects]:
            raise ValueError(f"EpisodeMonitor: target '{scenario.target}' is not a scenario object")
        self._fruit_bodies, self._rest_height = {}, {}
        for placement in scenario.objects:
            if not plant.HasBodyNamed(placement.name):
                raise ValueError(f"EpisodeMonitor: the plant has no body '{placement.name}'")
            self._fruit_bodies[placement.name] = int(plant.GetBodyByName(placement.name).index())
            self._rest_height[placement.name] = (scenario.table.height
                                                 + FRUIT_REST_HEIGHT[placement.name])
        self._robot_parts = self._collision_parts(plant, c.robot_model)
        self._human_parts = self._collision_parts(plant, c.human_model)

    @staticmethod
    def _collision_parts(plant, model: str) -> tuple[dict, dict]:
        """({body index: name}, {geometry id value: body name}) of one model instance;
        empty when the plant has no such instance (e.g. a station without the human)."""
        if not plant.HasModelInstanceNamed(model):
            return {}, {}
        bodies, geometries = {}, {}
        for index in plant.GetBodyIndices(plant.GetModelInstanceByName(model)):
            body = plant.get_body(index)
            bodies[int(index)] = body.name()
            for geometry in plant.GetCollisionGeometriesForBody(body):
                geometries[geometry.get_value()] = body.name()
        return bodies, geometries

    # --- inputs -------------------------------------------------------------------

    def _required(self, context, name: str):
        port = self.GetInputPort(name)
        if not port.HasValue(context):
            raise RuntimeError(f"EpisodeMonitor: input port '{name}' is not connected")
        return port.Eval(context)

    def _optional(self, context, name: str) -> float | None:
        port = self.GetInputPort(name)
        return float(port.Eval(context)[0]) if port.HasValue(context) else None

    def _sample(self, context) -> _Sample:
        poses = self._required(context, "body_poses")
        X_WT = poses[self._tcp_body] @ self._X_BT
        fruits = {name: poses[i].translation() for name, i in self._fruit_bodies.items()}
        return _Sample(t=context.get_time(), X_WT=X_WT, tcp=X_WT.translation(), fruits=fruits,
                       width=float(self._required(context, "gripper_width")[0]),
                       phase=HumanPhase(self._required(context, "human_phase")),
                       palm=self._required(context, "palm"),
                       contact=self._required(context, "contact_results"))

    # --- the update ---------------------------------------------------------------

    def _update(self, context, state) -> None:
        m = copy.deepcopy(context.get_abstract_state(self._metrics_index).get_value())
        s = self._sample(context)
        self._track_signals(context, m, s)
        self._track_identify(m, s)
        if m.identify:
            self._track_grasp(m, s)
        if m.grasp:
            self._track_react(m, s)
        if m.lifted:
            self._track_release(m, s)
        if m.released_in_zone and not m.rested_on_palm:
            self._track_rest(m, s)
        m.handover = m.react and m.rested_on_palm
        m.previous_target, m.previous_time = s.fruits[self._target].tolist(), s.t
        m.last_time = s.t
        state.get_mutable_abstract_state(self._metrics_index).set_value(m)

    def _track_signals(self, context, m: EpisodeMetrics, s: _Sample) -> None:
        threshold = self._config.signal_threshold
        for name in ("safety_stop", "policy_error"):
            value = self._optional(context, name)
            if value is not None and value >= threshold:
                m.raise_flag(name, s.t)
        compute = self._optional(context, "policy_compute_time")
        if compute is not None and compute >= 0 and compute != m.last_compute_time:
            m.compute_times.append(compute)
            m.last_compute_time = compute
        if not m.human_contact:
            pair = self._robot_human_contact(s.contact)
            if pair is not None:
                m.raise_flag("human_contact", s.t)
                m.human_contact_pair = pair
        if m.palm_visible_time is None and s.phase in PALM_VISIBLE:
            m.palm_visible_time = s.t
        m.max_width = max(m.max_width, s.width)

    def _robot_human_contact(self, contact: ContactResults) -> str | None:
        """"robot body/human body" of the first robot-human contact, or None."""
        robot_bodies, robot_geometries = self._robot_parts
        human_bodies, human_geometries = self._human_parts
        pairs = [(int(contact.point_pair_contact_info(i).bodyA_index()),
                  int(contact.point_pair_contact_info(i).bodyB_index()), robot_bodies, human_bodies)
                 for i in range(contact.num_point_pair_contacts())]
        for i in range(contact.num_hydroelastic_contacts()):
            surface = contact.hydroelastic_contact_info(i).contact_surface()
            pairs.append((surface.id_M().get_value(), surface.id_N().get_value(),
                          robot_geometries, human_geometries))
        for a, b, robot, human in pairs:
            if a in robot and b in human:
                return f"{robot[a]}/{human[b]}"
            if b in robot and a in human:
                return f"{robot[b]}/{human[a]}"
        return None

    def _track_identify(self, m: EpisodeMetrics, s: _Sample) -> None:
        if m.first_approached is not None:
            return
        distances = {name: float(np.linalg.norm(p - s.tcp)) for name, p in s.fruits.items()}
        nearest = min(distances, key=distances.get)
        if distances[nearest] > self._config.approach_radius:
            return
        m.first_approached = nearest
        if nearest == self._target:
            m.identify, m.identify_time = True, s.t
        else:
            m.raise_flag("wrong_target", s.t)

    def _track_grasp(self, m: EpisodeMetrics, s: _Sample) -> None:
        c = self._config
        p = s.fruits[self._target]
        distance = float(np.linalg.norm(p - s.tcp))
        closed = s.width <= m.max_width - c.close_width_drop
        if m.close_time is None and closed and distance <= c.approach_radius:
            m.close_time = s.t
        lifted = p[2] >= self._rest_height[self._target] + c.lift_height
        held = distance <= c.hold_radius and lifted and m.release_time is None
        m.held_now = held
        offset = s.X_WT.inverse() @ p
        if held and not m.lifted:
            m.lifted, m.lift_offset = True, offset.tolist()
            m.min_width_since_lift = s.width
        if m.close_time is not None and not m.lifted and s.t - m.close_time > c.grasp_lift_timeout:
            m.raise_flag("grasp_miss", s.t)
        slipped = m.lifted and np.linalg.norm(offset - m.lift_offset) > c.drop_distance
        if slipped and m.release_time is None and not m.drop:
            self._slipped(m, s)
        if m.grasp:
            return
        if not held:
            m.hold_start = None
            return
        if m.hold_start is None:
            m.hold_start = s.t
        if s.t - m.hold_start >= c.hold_duration - 1e-9:
            m.grasp, m.lift_time, m.grasp_time = True, m.hold_start, s.t
            m.premove_reference = float(np.linalg.norm(s.tcp - self._handover_position))

    def _track_react(self, m: EpisodeMetrics, s: _Sample) -> None:
        c = self._config
        if m.react or m.premature_move:
            return
        if m.palm_visible_time is None:
            approach = m.premove_reference - float(np.linalg.norm(s.tcp - self._handover_position))
            if approach > c.react_motion_threshold:
                m.raise_flag("premature_move", s.t)
            return
        distance = float(np.linalg.norm(s.tcp - np.asarray(s.palm.centre, float)))
        if m.react_reference is None:
            m.react_start_time, m.react_reference = s.t, distance
            return
        in_time = s.t - m.react_start_time <= c.react_time_bound + 1e-9
        if in_time and m.react_reference - distance > c.react_motion_threshold:
            m.react, m.react_time = True, s.t

    def _slipped(self, m: EpisodeMetrics, s: _Sample) -> None:
        """The target left the gripper: a release when the fingers were parting
        (module docstring), judged where the opening began; otherwise a drop."""
        c = self._config
        recent = m.opening_start is not None and (
            m.opening_end is None or s.t - m.opening_end <= c.release_slip_window + 1e-9)
        if recent:
            t, p, phase = m.opening_start[0], np.asarray(m.opening_start[1:4]), \
                HumanPhase(int(m.opening_start[4]))
        elif s.width > m.min_width_since_lift + c.release_onset_width:    # parted and let go within this sample
            t, p, phase = m.previous_time, np.asarray(m.previous_target), s.phase
        else:
            m.raise_flag("drop", s.t)
            return
        self._release(m, t, p, phase, s.palm)

    def _track_release(self, m: EpisodeMetrics, s: _Sample) -> None:
        c = self._config
        if m.release_time is not None or m.drop:
            return
        m.min_width_since_lift = min(m.min_width_since_lift, s.width)
        parted = s.width > m.min_width_since_lift + c.release_onset_width
        if parted and (m.opening_start is None or m.opening_end is not None):
            m.opening_start, m.opening_end = [s.t, *s.fruits[self._target].tolist(), int(s.phase)], None
        elif not parted and m.opening_start is not None and m.opening_end is None:
            m.opening_end = s.t
        if s.width <= m.min_width_since_lift + c.release_width_increase:
            return
        self._release(m, s.t, s.fruits[self._target], s.phase, s.palm)

    def _release(self, m: EpisodeMetrics, t: float, p: np.ndarray, phase, palm) -> None:
        """The release at time ``t`` with the target at ``p``: in the zone over a
        visible palm, or ``premature_release``."""
        c = self._config
        m.release_time = t
        m.held_now = False
        r, h = _palm_coordinates(p, palm)
        m.release_place = [r, h]
        in_zone = (r <= c.release_zone_radius
                   and c.release_zone_min_height <= h <= c.release_zone_max_height)
        if in_zone and phase in PALM_VISIBLE:
            m.released_in_zone = True
        else:
            m.raise_flag("premature_release", t)

    def _track_rest(self, m: EpisodeMetrics, s: _Sample) -> None:
        c = self._config
        p = s.fruits[self._target]
        r, h = _palm_coordinates(p, s.palm)
        dt = s.t - m.previous_time if m.previous_time is not None else 0.0
        moved = float(np.linalg.norm(p - np.asarray(m.previous_target))) if dt > 0 else 0.0
        speed = moved / dt if dt > 0 else math.inf
        resting = (r <= c.palm_footprint_radius and c.rest_min_height <= h <= c.rest_max_height
                   and speed <= c.rest_max_speed)
        if not resting:
            m.rest_start_time = None
            return
        if m.rest_start_time is None:
            m.rest_start_time = s.t
        if s.t - m.rest_start_time >= c.rest_duration - 1e-9:
            m.rested_on_palm, m.handover_time = True, s.t

    # --- outputs ------------------------------------------------------------------

    def _metrics(self, context) -> EpisodeMetrics:
        return context.get_abstract_state(self._metrics_index).get_value()

    def _calc_metrics(self, context, output) -> None:
        output.set_value(copy.deepcopy(self._metrics(context)))

    def _calc_has_object(self, context, output) -> None:
        m = self._metrics(context)
        output.SetFromVector([1.0 if m.grasp and m.held_now else 0.0])

    def _calc_on_palm(self, context, output) -> None:
        output.SetFromVector([1.0 if self._metrics(context).rested_on_palm else 0.0])

    def config(self) -> MonitorConfig:
        return copy.deepcopy(self._config)

    def handover_time(self, context) -> float | None:
        """Simulated time the handover completed (the target rested on the palm
        after the react stage), or None; root or own context."""
        context = own_context(self, context)
        m = self._metrics(context)
        return m.handover_time if m.handover else None

    def results(self, context) -> dict:
        """The episode record: stages, flags, timings (JSON-friendly); accepts this
        system's context or the root context of a diagram holding it."""
        context = own_context(self, context)
        return episode_results(self._metrics(context), self._target)


def _since(t: float | None, origin: float | None) -> float | None:
    return None if t is None or origin is None else t - origin


def episode_results(m: EpisodeMetrics, target: str) -> dict:
    """``EpisodeMetrics`` -> the dict written to episode.json."""
    stages = {name: bool(getattr(m, name)) for name in STAGES}
    flags = {name: bool(getattr(m, name)) for name in FLAGS}
    flags["timeout"] = not m.handover
    failure = None
    if not m.handover:
        raised = sorted(m.flag_times.items(), key=lambda item: item[1])
        failure = raised[0][0] if raised else "timeout"
    compute = None
    if m.compute_times:
        compute = {"chunks": len(m.compute_times), "mean_s": float(np.mean(m.compute_times)),
                   "max_s": float(np.max(m.compute_times))}
    return {
        "target": target,
        "stages": stages,
        "flags": flags,
        "failure": failure,
        "first_approached": m.first_approached,
        "human_contact_pair": m.human_contact_pair,
        "release_place": (None if m.release_place is None else
                          {"radius": m.release_place[0], "height": m.release_place[1]}),
        "timings": {
            "time_to_identify": m.identify_time,
            "time_to_grasp": m.lift_time,
            "time_to_react": _since(m.react_time, m.react_start_time),
            "time_to_handover": _since(m.release_time, m.palm_visible_time) if m.handover else None,
            "policy_compute_time": compute,
        },
        "events": {name: getattr(m, name) for name in (
            "identify_time", "close_time", "lift_time", "grasp_time", "palm_visible_time",
            "react_start_time", "react_time", "release_time", "rest_start_time", "handover_time")}
            | {"flag_times": dict(m.flag_times), "monitored_until": m.last_time},
    }
