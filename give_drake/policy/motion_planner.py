"""The expert's motion planner, shared by every backend that plans like it.

``MotionPlanner`` turns a target object and a palm into timed plans of the
right arm (``plan_grasp``, ``plan_delivery``: ``planning.expert_plans.Timeline``)
and streams a plan as action chunks (``sample``) on a clock that follows the
arm (``advance_clock``).  What it is told comes in a ``PlanningView``: the
time, the arm's joint positions, object poses by name (the target and the
obstacles) and the palm.  The expert (``expert.py``) fills the view with the
simulator's truth; the grounded backend (``grounded/``) with what GIVE and the
head camera give it.  Plans (from the expert's description):

  grasp     free move to the pre-grasp pose above the target, straight
            descent, close, lift, rise to the staging pose (the transit
            height over the expected palm, turned for the release)
  delivery  free move to above the palm (gripper pitched forward-down),
            descend into the release zone, open, retreat

Free moves are straight lines in joint space (the carry may pass one via
point: up, then in over the palm) when the swept collision spheres keep
``clearance_margin`` beyond the safety filter's own margins from the chest,
head, table and the other objects (and, when delivering, above the filter's
above-palm crater); otherwise the Cartesian detour (out in front, across at a
safe height, down) is used.  TCP speeds are capped in the TOPP-RA timing:
``free_tcp_speed`` in free space, ``grasp_tcp_speed`` at the fruit, and near
the open hand ``ssm_fraction`` of what the filter's speed-and-separation
monitoring allows at the fruit's distance from the hand (``palm_tcp_speed``
inside the release funnel).

Grasp poses are top-down with the fingers closing along world y (every fruit
lies along x); the TCP never goes lower than ``pad_clearance`` above what the
finger pads need to clear the table.
"""


from __future__ import annotations

import dataclasses as dc

import numpy as np
import pinocchio as pin

from give_drake.policy.config import ExpertConfig, PolicyConfig
from planning.action_chunk import GRIPPER_MAX_WIDTH, ActionChunk
from planning.expert_plans import (ClearanceModel, PlanError, Timeline, cartesian_path, densify, ik_path,
                                   lifted_path, retime_with_tcp_speed, sampled_positions)
from planning.ik import IkConfig, IkSolver, solve_grasp, tilted_away
from planning.robot_model import ArmLimits, ArmModel
from planning.safety.constraints.above_palm import above_palm_value
from planning.safety.constraints.self_clearance import body_boxes
from planning.safety.constraints.speed_separation import (DIRECTION_SETS, polytope_circumradius,
                                                          speed_limit)
from planning.safety.constraints.table_clearance import table_box
from planning.safety.filter import SafetyFilterConfig
from planning.safety.geometry import Box
from planning.safety.inputs import PalmState as FilterPalm
from planning.safety.palm_funnel import ReleaseFunnel
from planning.safety.spheres import ARM_SPHERES, HAND_SIZED_SPHERES, RobotSpheres

GRASP_ROTATION = pin.utils.rotate("y", np.pi / 2)       # gripper +x down, fingers along y
HANDOVER_ROTATION = pin.utils.rotate("y", np.pi / 3)    # pitched 60 deg, forward-down
PAD_BELOW_TCP = 0.02                                    # finger pads reach 2 cm past the TCP
PALM_POINT_RADIUS = 0.045                               # the safety filter's palm-centre point
FINGER_POINT_RADIUS = 0.012                             # and its finger points (hand scale 1)
# Half extents (m) of each fruit's bounding box in its body frame (models/*.sdf).
FRUIT_HALF_SIZES = {"peach": (0.035, 0.035, 0.035), "mango": (0.05, 0.035, 0.035),
                    "carrot": (0.09, 0.015, 0.015)}


@dc.dataclass
class PlanningView:
    """What a plan is made from: time (s), right-arm q (6), object poses by name
    (RigidTransform-like: ``translation()``, ``rotation().matrix()``) and the
    palm (``centre``, ``normal``, ``is_open``; None before it opens)."""
    time: float
    arm_q: np.ndarray
    object_poses: dict
    palm: object = None


# Lower lifts tried, in order, when the full lift is out of reach (m).
LIFT_HEIGHTS = (0.10, 0.06)
# Tilts of the grasp (the gripper's top leaning away from the torso), tried in
# turn where the upright gripper would sit inside the safety filter's chest
# clearance over the pre-grasp, the grasp or the lift (a fruit in front of the
# chest): there the filter holds the arm back and the episode stalls.
GRASP_TILTS = tuple(np.deg2rad((0.0, 10.0, 20.0, 30.0)))
# Beyond the filter's chest clearance (margin + barrier margin) the planner's
# poses keep this much more: at the barrier itself the filter slows the arm.
BODY_SLACK = 0.005
# How much farther out in front of the pre-grasp the last approach detour
# crosses (m): crossing in front of the chest at the pre-grasp's own depth
# grazes the filter's chest clearance for targets next to the chest.
APPROACH_OUT = 0.12


class MotionPlanner:
    """Plans and streams the expert's motions; ``target`` names the object to pick."""

    def __init__(self, scenario, policy: PolicyConfig, config: ExpertConfig | None = None):
        self.config = config or ExpertConfig()
        self.policy = policy
        self.target = scenario.target
        self.table_height = scenario.table.height
        self.expected_palm = np.asarray(scenario.human.handover_palm_position, float)
        self.safety = getattr(scenario, "safety", None) or SafetyFilterConfig()
        self.arm = ArmModel("right")
        # The planner's clearance heuristic keeps the hand-sized table: with the
        # filter's exact URDF cover the open finger pads already sit inside the
        # chest margin at home, every joint-space approach fails its check and
        # the plans detour (2.6 s slower).  The filter enforces the exact cover.
        self.spheres = RobotSpheres(self.arm, HAND_SIZED_SPHERES,
                                    fruit_radius=self.safety.fruit_radius)
        # Where the filter will hold the gripper back: its exact cover against
        # the chest and head, for the poses a plan must be able to reach.
        self._filter_body = ClearanceModel.of_body(
            self.arm, RobotSpheres(self.arm, ARM_SPHERES, fruit_radius=self.safety.fruit_radius),
            self.safety.self_clearance.groups)
        sc = self.safety.self_clearance
        self._body_required = sc.margin + sc.barrier.margin + BODY_SLACK
        self._torso_xy = body_boxes(self.arm)[0].centre[:2]
        self.ik = IkSolver(self.arm, IkConfig(restarts=4, seed=scenario.random_seed))
        # A second solver for the poses a grasp is only checked at: its random
        # restarts leave the plans' own IK stream (and so their joint branches)
        # as they were wherever the check admits the first grasp tried.
        self._probe_ik = IkSolver(self.arm, IkConfig(restarts=4, seed=scenario.random_seed))
        lim = self.arm.limits
        self.limits = ArmLimits(lim.q_min, lim.q_max, lim.v_max * self.config.velocity_scale,
                                lim.a_max * self.config.acceleration_scale, lim.j_max)
        self.reset()

    def reset(self) -> None:
        self.timeline: Timeline | None = None
        self._clock = 0.0                  # time along the current timeline
        self._rate = 1.0                   # plan seconds streamed per second
        self._last_time: float | None = None
        self.move_kinds: dict[str, str] = {}    # free move label -> "joint" or "detour"
        self._delivery_rotation = HANDOVER_ROTATION
        self.hold_at = np.inf              # the plan's clock stops here (a backend waiting)

    @property
    def plan_finished(self) -> bool:
        """Whether the current plan's clock has reached its end."""
        return self.timeline is not None and self._clock >= self.timeline.end_time

    def chunk(self, t: float) -> ActionChunk:
        """The next chunk of the current plan (an empty one, holding, before any)."""
        if self.timeline is None:
            return ActionChunk.empty(t)
        return self.sample(self.timeline, self._clock, t)

    def start_plan(self, timeline: Timeline, t: float) -> None:
        self.timeline = timeline
        self._clock = t
        self._rate = 1.0

    def advance_clock(self, obs) -> None:
        """Advance the plan's clock with the arm, and the plan's rate with it.

        The last chunk moved the plan from clock c at rate r (plan seconds per
        second).  If after dt the measured TCP is within ``tracking_tolerance``
        of the plan at c + r dt, the arm kept up: the clock goes there and the
        rate recovers towards 1 (by ``rate_recovery`` per second).  Otherwise
        the safety filter has slowed the arm (a person close by): the clock
        moves only to the latest plan time in [c, c + r dt] whose TCP is
        (within 5 mm) closest to the measured TCP, and the rate becomes the
        progress made, (clock - c) / dt, at least ``min_rate``.  So the plan
        never runs ahead -- the gripper opens only once the fruit is where the
        plan releases it -- and the next chunk streams the plan no faster than
        the arm could follow, so the arm keeps to the planned path instead of
        cutting toward a reference far ahead.  The clock never passes
        ``hold_at``.
        """
        dt = 0.0 if self._last_time is None else obs.time - self._last_time
        self._last_time = obs.time
        if self.timeline is None or dt <= 0:
            return
        c = self.config
        actual = self.measured_tcp(obs)
        start = self._clock
        candidates = np.minimum(start + np.linspace(0.0, self._rate * dt, 11), self.hold_at)
        errors = np.array([np.linalg.norm(
            self.arm.tcp_pose(self.timeline.q_at(t)).translation - actual) for t in candidates])
        if errors[-1] <= c.tracking_tolerance:
            self._clock = float(candidates[-1])
            self._rate = min(1.0, self._rate + c.rate_recovery * dt)
        else:
            self._clock = float(candidates[errors <= errors.min() + 0.005][-1])
            self._rate = max(c.min_rate, (self._clock - start) / dt)

    def measured_tcp(self, obs) -> np.ndarray:
        """The TCP position the plan's clock compares with the plan (the expert
        takes away the execution noise it added: that is not lag)."""
        return self.arm.tcp_pose(obs.arm_q).translation

    # --- plans -----------------------------------------------------------------
    def plan_grasp(self, obs) -> Timeline:
        c = self.config
        centre = np.array(obs.object_poses[self.target].translation())
        z = max(centre[2], self.table_height + PAD_BELOW_TCP + c.pad_clearance)
        q0 = obs.arm_q
        rotation = self._grasp_rotation(np.array([centre[0], centre[1], z]), q0)
        grasp = self._above_table_limit(np.array([centre[0], centre[1], z]), rotation, q0)
        pre = grasp + [0, 0, c.pregrasp_height]
        p0 = self.arm.tcp_pose(q0)
        timeline = Timeline(obs.time, q0, GRIPPER_MAX_WIDTH, arm=self.arm)
        self._add_free_move(timeline, self._approach_path(p0, pre, rotation, q0), obs, "approach")
        descend = lifted_path(pre, rotation, grasp, rotation, pre[2])
        timeline.add_motion(ik_path(self.ik, descend, timeline.final_q), self.limits, "descend",
                            tcp_speed=c.grasp_tcp_speed)
        timeline.add_hold(c.close_duration, "close", gripper_to=0.0)
        lifted, lift_q = self._lift_path(grasp, rotation, timeline.final_q)
        timeline.add_motion(lift_q, self.limits, "lift", tcp_speed=c.grasp_tcp_speed)
        # Wait for the palm risen to the transit height over the expected palm,
        # already turned for the release: clear of the hand coming to the
        # handover pose (a fruit lifted at a near location would sit under its
        # fingers), and never closer to it (moving toward the handover before
        # the palm is shown is a premature move).
        self._delivery_rotation = self._release_rotation(timeline.final_q, lifted)
        staging, staged_rotation = self._staging_pose(lifted, rotation, timeline.final_q, obs)
        self._add_free_move(timeline, self._stage_path(lifted, rotation, staging, staged_rotation,
                                                       timeline.final_q),
                            obs, "stage", holding=True)
        return timeline

    def _approach_path(self, p0, pre: np.ndarray, rotation: np.ndarray, q0: np.ndarray) -> np.ndarray:
        """Joint path of the Cartesian detour to the pre-grasp: out in front
        first, then across (going straight across from the home pose sweeps the
        gripper past the chest).  Across at the home height first; where the
        grasp's orientation is out of reach up there (targets near the robot's
        centre line put joint 4 at its limit), down to the pre-grasp height in
        front, then across; then the same crossing ``APPROACH_OUT`` farther out
        and back in (for a target next to the chest the nearer crossings graze
        the filter's chest clearance); last, the pre-grasp alone (a joint-space
        move).  The first that IK follows and that keeps the chest clearance,
        else the first that IK follows."""
        start = p0.translation
        forward = np.array([max(pre[0], start[0]), start[1], start[2]])
        low = np.array([forward[0], forward[1], pre[2]])
        out = np.array([forward[0] + APPROACH_OUT, forward[1], pre[2]])
        options = (
            lambda: cartesian_path(start, p0.rotation, forward, rotation)
            + lifted_path(forward, rotation, pre, rotation, pre[2]),
            lambda: cartesian_path(start, p0.rotation, forward, rotation)
            + cartesian_path(forward, rotation, low, rotation)
            + cartesian_path(low, rotation, pre, rotation),
            lambda: cartesian_path(start, p0.rotation, out, rotation)
            + cartesian_path(out, rotation, out + [0, pre[1] - out[1], 0], rotation)
            + cartesian_path(out + [0, pre[1] - out[1], 0], rotation, pre, rotation),
            lambda: [(pre, rotation)],
        )
        floor = self._filter_body.clearance(q0[None, :])[0]
        return self._first_reachable(
            options, q0, accept=lambda path: self._clear_of_body(np.vstack([q0, path]), False, floor))[1]

    def _first_reachable(self, options, q: np.ndarray, accept=None) -> tuple[int, np.ndarray]:
        """(index, joint path) of the first pose list in ``options`` (callables)
        that IK follows from ``q`` and that ``accept(path)`` admits; when it
        admits none, the first that IK follows; the first option's PlanError
        when none does."""
        error, reachable = None, None
        for index, poses in enumerate(options):
            try:
                path = ik_path(self.ik, poses(), q)
            except PlanError as e:
                error = error or e
                continue
            if accept is None or accept(path):
                return index, path
            reachable = reachable or (index, path)
        if reachable is None:
            raise error
        return reachable

    def _stage_path(self, lifted, rotation, staging, turned, q) -> np.ndarray:
        """Lifted fruit to the staging point, turning to ``turned`` (the release
        rotation, or the grasp's where turned it would not clear the chest)
        while it rises; else turning on the way across (near the chest the
        turned gripper is out of reach at the lift point); else the staging
        pose alone, turned or, failing that, not turned (the delivery then
        turns it on the way to the palm: it starts from the gripper's rotation)."""
        return self._first_reachable((
            lambda: lifted_path(lifted, rotation, staging, turned, staging[2], turn_while_rising=True),
            lambda: lifted_path(lifted, rotation, staging, turned, staging[2]),
            lambda: [(staging, turned)],
            lambda: lifted_path(lifted, rotation, staging, rotation, staging[2])), q)[1]

    def _lift_path(self, grasp: np.ndarray, rotation: np.ndarray, q: np.ndarray):
        """(lifted point, joint path): straight up by ``lift_height``, or by
        less where the grasp's orientation is out of reach that high (a fruit
        close to the robot's chest), but never below ``LIFT_HEIGHTS``' last."""
        heights = [self.config.lift_height] + [h for h in LIFT_HEIGHTS if h < self.config.lift_height]
        points = [grasp + [0, 0, h] for h in heights]
        index, path = self._first_reachable(
            [lambda p=p: lifted_path(grasp, rotation, p, rotation, grasp[2]) for p in points], q)
        return points[index], path

    def _grasp_rotation(self, grasp: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        """The top-down grasp turned about the vertical to a yaw IK reaches
        (``planning.ik.solve_grasp``; the nominal GRASP_ROTATION where it
        works) and, where upright it would leave the gripper inside the
        filter's chest clearance, tilted away from the torso by the least of
        ``GRASP_TILTS`` that clears it; the upright grasp when none does."""
        away = grasp[:2] - self._torso_xy
        for tilt in GRASP_TILTS:
            admitted = []

            def clear(result, rotation):
                admitted.append(self._grasp_clear_of_body(grasp, rotation, result.q))
                return admitted[-1]

            result, rotation = solve_grasp(self.ik, grasp, tilted_away(GRASP_ROTATION, tilt, away),
                                           q_seed, accept=clear)
            if result.success and admitted and admitted[-1]:
                return rotation
        return solve_grasp(self.ik, grasp, GRASP_ROTATION, q_seed)[1]

    def _grasp_clear_of_body(self, grasp: np.ndarray, rotation: np.ndarray,
                             q_grasp: np.ndarray) -> bool:
        """Whether the gripper keeps the filter's chest clearance (plus
        BODY_SLACK) at the grasp, the pre-grasp and the highest reachable lift."""
        c = self.config
        pre = self._probe_ik.solve(grasp + [0, 0, c.pregrasp_height], rotation, q_grasp)
        if not (pre.success and self._clear_of_body(np.array([q_grasp, pre.q]), holding=False)):
            return False
        for height in [c.lift_height] + [h for h in LIFT_HEIGHTS if h < c.lift_height]:
            lift = self._probe_ik.solve(grasp + [0, 0, height], rotation, q_grasp)
            if lift.success:
                return self._clear_of_body(lift.q[None, :], holding=True)
        return False

    def _clear_of_body(self, q_path: np.ndarray, holding: bool, floor: float = np.inf) -> bool:
        """Whether ``q_path`` keeps the filter's chest clearance plus BODY_SLACK
        (or, where ``floor`` is lower, does not go below ``floor``)."""
        clearance = self._filter_body.clearance(np.atleast_2d(q_path), holding)[0]
        return clearance >= min(self._body_required, floor) - 1e-6

    def _above_table_limit(self, grasp: np.ndarray, rotation: np.ndarray,
                           q_seed: np.ndarray) -> np.ndarray:
        """The grasp point raised, if needed, to where the safety filter's table
        clearance lets the gripper spheres go (it would hold the arm there)."""
        table = ClearanceModel(self.arm, self.spheres)
        cfg = self.safety.table_clearance
        table.add_box("table", table_box(cfg), cfg.groups)
        required = cfg.margin + cfg.barrier.margin + 0.001
        result = self.ik.solve(grasp, rotation, q_seed)
        if not result.success:
            return grasp
        clearance = table.clearance(result.q[None, :])[0]
        return grasp + [0.0, 0.0, max(0.0, required - clearance)]

    def plan_delivery(self, obs) -> Timeline:
        c = self.config
        start_q = self.timeline.final_q
        start = self.arm.tcp_pose(start_q)
        palm = np.asarray(obs.palm.centre, float)
        release = palm + [0, 0, c.release_height]
        rotation = self._delivery_rotation
        timeline = Timeline(obs.time, start_q, 0.0, arm=self.arm)
        # Straight in joint space to over the palm, as low as keeps the fruit
        # above the filter's crater around the palm on the way; else the
        # detour: up (turning the gripper to the release pitch on the way),
        # across at the transit height, then down -- the fruit comes from above
        # the palm and the arm stays clear of the fingers, which point toward
        # the robot.
        options = []                           # (joint path after the start, point over the palm)
        for height in c.transit_height + np.asarray(c.transit_raises, float):
            over = palm + [0, 0, height]
            target = self.ik.solve(over, rotation, start_q)
            if target.success:
                options.append((target.q[None, :], over))
        over = palm + [0, 0, c.transit_height]
        via = start.translation + 0.5 * (over - start.translation)
        via[2] = over[2]                       # rise first, then in over the palm
        via_q = self.ik.solve(via, rotation, start_q)
        over_q = self.ik.solve(over, rotation, via_q.q)
        if via_q.success and over_q.success:
            options.append((np.array([via_q.q, over_q.q]), over))
        near_hand = self._speed_near_hand(obs.palm)
        try:
            detour = self._carry_detour(start, over, rotation, start_q)
        except PlanError as error:
            detour = error                     # raised only if no joint-space carry is clear
        chosen = self._free_move(timeline, [path for path, _ in options], detour, obs,
                                 "carry", holding=True, tcp_speed=near_hand)
        above = over if chosen is None else options[chosen][1]
        lower = lifted_path(above, rotation, release, rotation, above[2])
        timeline.add_motion(ik_path(self.ik, lower, timeline.final_q), self.limits, "lower",
                            tcp_speed=near_hand)
        timeline.add_hold(c.open_duration, "release", gripper_to=GRIPPER_MAX_WIDTH)
        timeline.add_hold(c.release_hold, "let_go")
        back = release + np.asarray(c.retreat)
        retreat = lifted_path(release, rotation, back, rotation, back[2])
        timeline.add_motion(ik_path(self.ik, retreat, timeline.final_q), self.limits, "retreat",
                            tcp_speed=c.palm_tcp_speed)
        return timeline

    def staging_allowed(self, point: np.ndarray, lifted: np.ndarray) -> bool:
        """Whether the held object may wait at ``point`` above its lift point
        ``lifted`` (a hook: always here)."""
        return True

    def _staging_pose(self, lifted: np.ndarray, rotation: np.ndarray, q_seed: np.ndarray,
                      obs) -> tuple[np.ndarray, np.ndarray]:
        """(point, rotation) where the held object waits: the highest point over
        the lift, up to the transit height over the expected palm, where the
        gripper turned for the release (else, next to the chest, still in the
        grasp's rotation ``rotation``) keeps ``clearance_margin`` beyond the
        filter's margins from the body and the table, and the filter's own
        chest clearance; the lift point, unturned, when none does."""
        top = max(lifted[2], self.expected_palm[2] + self.config.transit_height)
        heights = np.linspace(top, lifted[2], max(2, int(np.ceil((top - lifted[2]) / 0.02)) + 1))
        for staged_rotation in (self._delivery_rotation, rotation):
            for z in heights:
                point = np.array([lifted[0], lifted[1], z])
                if not self.staging_allowed(point, lifted):
                    continue
                result = self.ik.solve(point, staged_rotation, q_seed)
                if result.success and self._clear_of_body(result.q[None, :], holding=True) and all(
                        model.clearance(result.q[None, :], holding=True)[0]
                        >= required + self.config.clearance_margin
                        for model, required in self._obstacle_models(obs)[:2]):
                    return point, staged_rotation
        return lifted, rotation

    def _release_rotation(self, start_q: np.ndarray, above: np.ndarray) -> np.ndarray:
        """HANDOVER_ROTATION, rolled 90 deg about the gripper axis for the
        ``across_palm_objects`` (the roll direction that turns the wrist less)."""
        if self.target not in self.config.across_palm_objects:
            return HANDOVER_ROTATION
        best, best_turn = HANDOVER_ROTATION, np.inf
        for sign in (1.0, -1.0):
            rotation = HANDOVER_ROTATION @ pin.utils.rotate("x", sign * np.pi / 2)
            result = self.ik.solve(above, rotation, start_q)
            turn = np.max(np.abs(result.q - start_q)) if result.success else np.inf
            if turn < best_turn:
                best, best_turn = rotation, turn
        return best

    # --- free moves ------------------------------------------------------------
    def _add_free_move(self, timeline: Timeline, detour_q: np.ndarray, obs, label: str,
                       holding: bool = False) -> None:
        """Straight in joint space to the detour's end when that is clear, else
        along the detour."""
        self._free_move(timeline, [detour_q[-1:]], detour_q, obs, label, holding)

    def _free_move(self, timeline: Timeline, options: list, detour_q: np.ndarray, obs,
                   label: str, holding: bool, tcp_speed=None) -> int | None:
        """The first of the joint paths ``options`` (waypoints after the
        timeline's end, joined by TOPP-RA's spline) whose sweep is clear, else
        the Cartesian detour ``detour_q`` (a joint path, or the PlanError that
        planning it raised, raised now); TCP speed capped at
        ``tcp_speed`` (default ``free_tcp_speed``).  Returns the index of the
        option taken (None: the detour)."""
        c = self.config
        speed = c.free_tcp_speed if tcp_speed is None else tcp_speed
        if c.joint_space_moves:
            for index, path in enumerate(options):
                trajectory = retime_with_tcp_speed(np.vstack([timeline.final_q, path]),
                                                   self.limits, self.arm, speed)
                if self._is_clear(sampled_positions(trajectory), obs, holding):
                    timeline.add_trajectory(trajectory, label)
                    self.move_kinds[label] = "joint"
                    return index
        if isinstance(detour_q, PlanError):
            raise detour_q
        timeline.add_motion(detour_q, self.limits, label, tcp_speed=speed)
        self.move_kinds[label] = "detour"
        return None

    def _carry_detour(self, start, over: np.ndarray, rotation: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Joint path of the carry's Cartesian detour to ``over`` the palm: up
        while turning to the release rotation, then across; else up, then
        turning on the way across (next to the chest the turned gripper is out
        of reach at the start); else the pose over the palm alone."""
        return self._first_reachable((
            lambda: lifted_path(start.translation, start.rotation, over, rotation, over[2],
                                turn_while_rising=True),
            lambda: lifted_path(start.translation, start.rotation, over, rotation, over[2]),
            lambda: [(over, rotation)]), q)[1]

    def _speed_near_hand(self, palm):
        """TCP speed cap (a function of the TCP position) near the open hand:
        ``palm_tcp_speed`` inside the release funnel (where the filter exempts
        the gripper and the fruit), else ``ssm_fraction`` of what the filter's
        speed-and-separation monitoring allows at the held fruit's gap to the
        hand -- the nearer of a disc of ``hand_radius`` around the palm centre
        (finger points) and the palm-centre point -- on the polytope's worst
        direction; never above ``free_tcp_speed``."""
        c, ssm = self.config, self.safety.speed_separation
        filter_palm = FilterPalm(np.asarray(palm.centre, float), np.asarray(palm.normal, float),
                                 True, True)
        funnel = ReleaseFunnel(filter_palm, self.safety.funnel)
        worst_direction = 1.0 / polytope_circumradius(DIRECTION_SETS[ssm.directions])
        fruit = self.safety.fruit_radius

        def speed(p):
            if funnel.contains(p):
                return c.palm_tcp_speed
            h, rho, _ = funnel.height_and_lateral(p)
            gap = min(np.hypot(h, max(rho - c.hand_radius, 0.0)) - FINGER_POINT_RADIUS,
                      np.hypot(h, rho) - PALM_POINT_RADIUS) - fruit
            allowed = c.ssm_fraction * worst_direction * speed_limit(gap, ssm)
            return float(np.clip(allowed, 0.05, c.free_tcp_speed))
        return speed

    def _is_clear(self, q_path: np.ndarray, obs, holding: bool) -> bool:
        """Whether the joint path keeps ``clearance_margin`` beyond the safety
        filter's margins from the obstacles (no worse than at its start when
        that is already closer) and, when holding with an open palm, above the
        filter's above-palm crater."""
        margin = self.config.clearance_margin
        for model, required in self._obstacle_models(obs):
            start = model.clearance(q_path[:1], holding)[0]
            if model.clearance(q_path, holding)[0] < min(required + margin, start) - 1e-6:
                return False
        if holding and obs.palm is not None and obs.palm.is_open:
            funnel = ReleaseFunnel(FilterPalm(np.asarray(obs.palm.centre, float),
                                              np.asarray(obs.palm.normal, float), True, True),
                                   self.safety.funnel)
            cfg = self.safety.above_palm
            heights = [above_palm_value(funnel, self.arm.tcp_pose(q).translation, cfg)
                       for q in densify(q_path, 0.02)]
            if min(heights) < cfg.barrier.margin + margin:
                return False
        return True

    def _obstacle_models(self, obs) -> list[tuple[ClearanceModel, float]]:
        """(model, required clearance) for the body, the table and the other fruits."""
        s = self.safety
        body = ClearanceModel.of_body(self.arm, self.spheres, s.self_clearance.groups)
        table = ClearanceModel(self.arm, self.spheres)
        table.add_box("table", table_box(s.table_clearance), s.table_clearance.groups)
        fruits = ClearanceModel(self.arm, self.spheres)
        for name, pose in obs.object_poses.items():
            if name != self.target and name in FRUIT_HALF_SIZES:
                fruits.add_box(name, Box(np.array(pose.translation()), np.array(pose.rotation().matrix()),
                                         np.array(FRUIT_HALF_SIZES[name])), ("gripper", "fruit"))
        return [(body, s.self_clearance.margin + s.self_clearance.barrier.margin),
                (table, s.table_clearance.margin + s.table_clearance.barrier.margin),
                (fruits, s.table_clearance.margin)]

    def sample(self, timeline: Timeline, clock: float, t: float) -> ActionChunk:
        times = np.minimum(clock + self._rate * self.policy.step * np.arange(self.policy.horizon),
                           self.hold_at)
        poses = [self.arm.tcp_pose(timeline.q_at(tk)) for tk in times]
        return ActionChunk(start_time=t, step=self.policy.step,
                           tcp_positions=np.array([p.translation for p in poses]),
                           tcp_rotations=np.array([p.rotation for p in poses]),
                           gripper=np.clip([timeline.gripper_at(tk) for tk in times],
                                           0.0, GRIPPER_MAX_WIDTH))
