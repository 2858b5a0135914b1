"""An independent safety checker for closed-loop episodes.

It judges the robot the plant simulates, not the safety filter's model of it:

* human clearance: Drake SceneGraph signed distances between the robot's
  collision geometry (the URDF's boxes) and the human's (capsules, palm box),
  not the filter's sphere table;
* table clearance: signed distance between the robot and the table top;
* self clearance: signed distances between the right arm (every body outboard of
  ``right_arm_joint1``, gripper included) and the rest of the robot, in a private
  robot-only SceneGraph without the station's self-collision filter (the
  station's physics models robot self-contact for the claimed pairs only,
  ``station.builder.robot_contact_pairs``: each arm's wrist and gripper against
  its own shoulder and upper arm, its forearm, wrist and gripper against the
  body and the other arm); pairs already closer than
  ``self_clearance`` at the home pose are overlapping primitives of the model and
  are left out (listed in ``report()['self_pairs_excluded']``);
* joints: the plant's right-arm positions and velocities against the URDF's
  limits as Drake parsed them, and accelerations, finite differences of the
  plant's velocities between samples, a_k = (v_k - v_{k-1}) / dt, against
  ``SafetyThresholds.acceleration`` (the URDF has no acceleration limits).

A human contact (signed distance below ``human_clearance``) is a violation when
the robot's own motion closes the gap there: with the witness points p_A, p_B and
the unit normal n (moving A along n increases the distance), the robot's share
of the distance rate is  d' = n . v_R (robot is A) or -n . v_R (robot is B), where
v_R = J_v(p_R) v_arm is the velocity of the robot's witness point due to the
right arm's joints alone (the joints the filter commands; the torso's own PD
springing back after a push is not the filter's motion), with the human
frozen; a violation is d' < -``approach_speed``.  A person can walk into a robot
at rest or one backing away (ISO/TS 15066's speed-and-separation monitoring asks
only that the robot not drive into them); those contacts are counted apart
(``human_contact_not_approaching``).  Of the approaching ones,
``human_contact_approaching_at_braking_limit`` counts the steps where no arm
velocity reachable in one step within the braking acceleration
(``SafetyThresholds.braking_acceleration``, per joint) keeps every contact of
that step from closing (a small feasibility LP over all of them together: with
two contacts on either side of a link, stopping one by driving into the other
is no way out).  They stay violations; the count only says how many of them no
action at that step could have avoided.  Contacts are judged on the right arm (the bodies the
safety filter moves); a hand that touches a part of the robot no joint command
moves (chest, head, base, the other arm) is counted apart
(``human_contact_fixed_body``, its minimum ``min_human_fixed_body_distance``).
Of the approaching ones, too, ``human_contact_approaching_pinched`` counts the
steps where the hand also touches a fixed body (a hand clamped between the arm
and the chest: the contact ISO/TS 15066 treats as quasi-static, with the lowest
force limits), and ``max_approaching_contact_force`` is the largest contact force
between the human and the robot in those steps (N, the plant's contact results).
Every arm contact is also split by whether the arm was still moving (some
joint faster than ``SafetyThresholds.stopped_speed``: ``human_contact_arm_moving``)
or already at rest (``human_contact_arm_stopped``: the human ran into it).  Accelerations above the threshold while the
human pushes the robot are a push, counted apart too.  The human pushes it at a
step when they touch (signed distance, this step or the last) or when the
plant's contact results carry a force between them this step or within
``SafetyThresholds.push_settle_time`` before (the arm's PD is still answering the
push; hydroelastic contact carries force slightly before the signed distance
reaches zero).
A claimed self violation (``self``, ``self_own_arm``) while the human pushes
the robot stays a violation, and ``pushed_self_steps`` counts those steps as well.
Self clearance is split four ways: ``self`` (the right arm's forearm, wrist and
gripper -- links 4-6, gripper, pads -- against the torso, head, base and left
arm: the gripper-vs-chest/head part is what the filter models), ``self_own_arm``
(the wrist and gripper -- links 5, 6, gripper, pads -- against the same arm's
shoulder and upper arm, links 1-2: the filter's own-arm clearance), and two
reported, not claimed, because the URDF's boxes already intersect there in the
robot's ordinary grasp poses: ``self_shoulder`` (links 1-3 against the torso and
head: the upper-arm box 7.9 cm into the chest box) and ``self_elbow_wrist`` (the
remaining same-arm pairs, e.g. the wrist against the elbow link 3, 3 cm).  ``sample()`` is called once per control
step with the root context; ``report()`` gives the counts.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Role
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from scipy.optimize import linprog

from give_drake.common.paths import R1_LITE_URDF, add_give_models_package
from give_drake.station.builder import proximity_geometries
from planning.robot_model import arm_joint_names

QUERY_DISTANCE = 0.15       # m: pairs farther apart are not reported (minima cap here)
SELF_KINDS = ("self", "self_own_arm", "self_shoulder", "self_elbow_wrist")
CLAIMED_SELF_KINDS = ("self", "self_own_arm")     # the other two are the model's own overlaps
PROXIMAL_LINKS = ("arm_link1", "arm_link2")
SHOULDER_LINKS = ("arm_link1", "arm_link2", "arm_link3")
DISTAL_LINKS = ("arm_link5", "arm_link6")


@dc.dataclass
class SafetyThresholds:
    human_clearance: float = 0.0     # m: closer is a contact
    table_clearance: float = 0.0     # m: robot below the table top surface
    self_clearance: float = 0.0      # m
    acceleration: float = 8.0        # rad/s^2: twice the configured 4.0, PD tracking included
    approach_speed: float = 0.01     # m/s the robot may close a contact by (estimation noise)
    near_human: float = 0.05         # m: a step "near" the human (the filter's d_min)
    stopped_speed: float = 0.05      # rad/s: the arm is at rest when every joint is slower
    braking_acceleration: float = 4.0  # rad/s^2: the arm's configured limit (ArmLimitsConfig)
    push_settle_time: float = 0.03   # s after the human's last contact force the PD still answers it


def can_stop_closing(contacts: list, thresholds: SafetyThresholds, dt: float) -> bool:
    """Whether one arm velocity reachable within one braking step keeps every
    contact ``(d'_R, g)`` from closing: a feasibility LP over the velocity change dv,

        |dv_j| <= a_brake dt,   d'_R,i + g_i . dv >= -approach_speed   (every contact i).

    Judged together, not per contact: stopping one contact by driving into
    another is not avoiding it."""
    rates = np.array([rate for rate, _ in contacts])
    if np.all(rates >= -thresholds.approach_speed):
        return True
    G = np.array([g for _, g in contacts])
    reach = thresholds.braking_acceleration * dt
    result = linprog(np.zeros(G.shape[1]), A_ub=-G, b_ub=rates + thresholds.approach_speed,
                     bounds=[(-reach, reach)] * G.shape[1], method="highs")
    return result.status == 0


def _right_arm_bodies(plant, robot) -> list:
    joint = plant.GetJointByName(arm_joint_names("right")[0], robot)
    return [plant.get_body(i) for i in plant.GetBodiesKinematicallyAffectedBy([joint.index()])]


class SelfClearance:
    """Right arm vs the rest of the robot in a private, unfiltered SceneGraph."""

    def __init__(self, q_home: np.ndarray, clearance: float):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        parser = Parser(plant)
        add_give_models_package(parser)
        (robot,) = parser.AddModels(str(R1_LITE_URDF))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", robot))
        plant.Finalize()
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant, self._robot = plant, robot
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        inspector = scene_graph.model_inspector()
        arm_bodies = _right_arm_bodies(plant, robot)
        arm = set(proximity_geometries(plant, inspector, arm_bodies))
        self._arm = arm
        self._proximal = set(proximity_geometries(plant, inspector, [
            b for b in arm_bodies if b.name().endswith(PROXIMAL_LINKS)]))
        self._shoulder = set(proximity_geometries(plant, inspector, [
            b for b in arm_bodies if b.name().endswith(SHOULDER_LINKS)]))
        self._distal = set(proximity_geometries(plant, inspector, [
            b for b in arm_bodies if "gripper" in b.name() or b.name().endswith(DISTAL_LINKS)]))
        self._names = {g: inspector.GetName(g) for g in inspector.GetAllGeometryIds(Role.kProximity)}
        at_home = self._distances(q_home)
        self.excluded = sorted(f"{self._names[a]} | {self._names[b]}"
                               for (a, b), d in at_home.items() if d <= clearance)
        self._excluded = {pair for pair, d in at_home.items() if d <= clearance}

    def _distances(self, q: np.ndarray) -> dict:
        self._plant.SetPositions(self._plant_context, self._robot, q)
        query = self._plant.get_geometry_query_input_port().Eval(self._plant_context)
        out = {}
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(QUERY_DISTANCE):
            if (pair.id_A in self._arm) != (pair.id_B in self._arm) or \
                    (pair.id_A in self._arm and pair.id_B in self._arm):
                out[tuple(sorted((pair.id_A, pair.id_B), key=lambda g: g.get_value()))] = pair.distance
        return out

    def _kind(self, pair) -> str:
        a, b = pair
        if not (a in self._arm and b in self._arm):
            return "self_shoulder" if (a in self._shoulder or b in self._shoulder) else "self"
        if (a in self._distal and b in self._proximal) or (b in self._distal and a in self._proximal):
            return "self_own_arm"
        return "self_elbow_wrist"

    def min_distances(self, q: np.ndarray) -> dict:
        """{kind: (d, pair)} for the kinds of the module docstring: the right arm
        against the rest of the robot, its wrist against its shoulder and upper
        arm, and its other same-arm pairs."""
        best = {kind: (np.inf, "") for kind in SELF_KINDS}
        for pair, d in self._distances(q).items():
            if pair in self._excluded:
                continue
            key = self._kind(pair)
            if d < best[key][0]:
                best[key] = (d, f"{self._names[pair[0]]} | {self._names[pair[1]]}")
        return best


@dc.dataclass
class _Counts:
    steps: int = 0
    violations: dict = dc.field(default_factory=lambda: {
        "human_contact_approaching": 0, "table": 0, "self": 0, "self_own_arm": 0,
        "self_shoulder": 0, "self_elbow_wrist": 0,
        "joint_position": 0, "joint_velocity": 0, "joint_acceleration": 0})
    human_contact_not_approaching: int = 0
    human_contact_approaching_at_braking_limit: int = 0   # of the approaching ones (module docstring)
    human_contact_approaching_pinched: int = 0      # of the approaching ones: the hand also on a fixed body
    max_approaching_contact_force: float = 0.0      # N, over the approaching steps
    human_contact_fixed_body: int = 0
    human_contact_arm_moving: int = 0
    human_contact_arm_stopped: int = 0
    min_human_fixed_body_distance: float = np.inf
    pushed_acceleration_steps: int = 0
    pushed_self_steps: int = 0            # steps with a claimed self violation while the human touches the robot
    near_human_steps: int = 0
    filter_active_steps: dict = dc.field(default_factory=dict)
    safe_stops: int = 0
    min_human_distance: float = np.inf
    min_table_distance: float = np.inf
    min_self_distance: float = np.inf
    closest_self_pair: str = ""
    min_self_own_arm_distance: float = np.inf
    closest_self_own_arm_pair: str = ""
    min_self_shoulder_distance: float = np.inf
    closest_self_shoulder_pair: str = ""
    min_self_elbow_wrist_distance: float = np.inf
    closest_self_elbow_wrist_pair: str = ""
    max_speed_ratio: float = 0.0          # max |v| / URDF velocity limit
    max_acceleration: float = 0.0         # rad/s^2
    min_position_margin: float = np.inf   # rad to the nearest URDF stop


class SafetyChecker:
    """Samples the simulated robot and human and counts violations (module docstring)."""

    def __init__(self, plant, thresholds: SafetyThresholds | None = None, dt: float = 0.01):
        self.thresholds = thresholds or SafetyThresholds()
        self.dt = dt
        self._plant = plant
        self._robot = plant.GetModelInstanceByName("r1_lite")
        human = plant.GetModelInstanceByName("human")
        table = plant.GetModelInstanceByName("table")
        joints = [plant.GetJointByName(n, self._robot) for n in arm_joint_names("right")]
        self._q_index = np.array([j.position_start() for j in joints])
        self._v_index = np.array([j.velocity_start() for j in joints])
        self._q_low = np.array([j.position_lower_limits()[0] for j in joints])
        self._q_high = np.array([j.position_upper_limits()[0] for j in joints])
        self._v_max = np.array([j.velocity_upper_limits()[0] for j in joints])
        self._inspector = None
        self._sets = {"human": human, "table": table}
        self._self = SelfClearance(plant.GetDefaultPositions(self._robot),
                                   self.thresholds.self_clearance)
        self.reset()

    def reset(self) -> None:
        self.counts = _Counts()
        self._last_v = None
        self._touching = False
        self._since_push = np.inf          # s since the human last pushed the robot

    def _classify(self, inspector) -> None:
        plant = self._plant
        self._robot_ids = set(proximity_geometries(plant, inspector, [
            plant.get_body(i) for i in plant.GetBodyIndices(self._robot)]))
        self._arm_ids = set(proximity_geometries(plant, inspector, _right_arm_bodies(plant, self._robot)))
        self._ids = {name: set(proximity_geometries(plant, inspector, [
            plant.get_body(i) for i in plant.GetBodyIndices(inst)])) for name, inst in self._sets.items()}
        self._inspector = inspector

    def clearances(self, query, plant_context) -> tuple[dict, float, bool]:
        """Smallest signed distance from the right arm to the human, from the
        rest of the robot to the human ("human_fixed_body"), from the robot to the
        table; the most negative arm share of the distance rate over the arm's
        human contacts (module docstring; 0 when there is none); and whether some
        contact closes beyond what one braking step can undo."""
        if self._inspector is None:
            self._classify(query.inspector())
        best = {"human": QUERY_DISTANCE, "human_fixed_body": QUERY_DISTANCE, "table": QUERY_DISTANCE}
        closing, contacts = 0.0, []
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(QUERY_DISTANCE):
            robot_is_a = pair.id_A in self._robot_ids
            if not robot_is_a and pair.id_B not in self._robot_ids:
                continue
            other = pair.id_B if robot_is_a else pair.id_A
            robot = pair.id_A if robot_is_a else pair.id_B
            for name, ids in self._ids.items():
                if other in ids:
                    if name == "human" and robot not in self._arm_ids:
                        best["human_fixed_body"] = min(best["human_fixed_body"], pair.distance)
                        continue
                    best[name] = min(best[name], pair.distance)
                    if name == "human" and pair.distance < self.thresholds.human_clearance:
                        rate, g = self._robot_rate(query, pair, robot_is_a, plant_context)
                        closing = min(closing, rate)
                        contacts.append((rate, g))
        return best, closing, bool(contacts) and not can_stop_closing(contacts, self.thresholds, self.dt)

    def _robot_rate(self, query, pair, robot_is_a: bool, plant_context) -> tuple[float, np.ndarray]:
        """(d'_R, g): d'_R = n . v_R (robot is A) or -n . v_R, the robot's share of
        d', and g = +-n^T J over the arm's joints, so that d'_R = g . v_arm."""
        plant, inspector = self._plant, query.inspector()
        gid = pair.id_A if robot_is_a else pair.id_B
        p_G = pair.p_ACa if robot_is_a else pair.p_BCb
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        p_B = inspector.GetPoseInFrame(gid) @ p_G
        J = plant.CalcJacobianTranslationalVelocity(
            plant_context, JacobianWrtVariable.kV, body.body_frame(), p_B,
            plant.world_frame(), plant.world_frame())
        v_arm = plant.GetVelocities(plant_context)[self._v_index]   # what the filter commands
        g = (1.0 if robot_is_a else -1.0) * (pair.nhat_BA_W @ J)[self._v_index]
        return float(g @ v_arm), g

    def sample(self, root_context, diagnostics=None) -> None:
        """Check the state in ``root_context``; ``diagnostics`` (the filter's
        SafetyDiagnostics) only adds the filter's own active-constraint counts."""
        plant, c, th = self._plant, self.counts, self.thresholds
        plant_context = plant.GetMyContextFromRoot(root_context)
        query = plant.get_geometry_query_input_port().Eval(plant_context)
        q_all = plant.GetPositions(plant_context)
        v_all = plant.GetVelocities(plant_context)
        q, v = q_all[self._q_index], v_all[self._v_index]
        c.steps += 1
        distance, closing, at_limit = self.clearances(query, plant_context)
        touching = min(distance["human"], distance["human_fixed_body"]) < th.human_clearance
        force = self._human_force_on_robot(plant_context)
        approaching = self._check_human(distance["human"], closing, at_limit,
                                        arm_moving=bool(np.max(np.abs(v)) > th.stopped_speed))
        if approaching:
            c.human_contact_approaching_pinched += distance["human_fixed_body"] < th.human_clearance
            c.max_approaching_contact_force = max(c.max_approaching_contact_force, force)
        c.min_human_fixed_body_distance = min(c.min_human_fixed_body_distance, distance["human_fixed_body"])
        c.human_contact_fixed_body += distance["human_fixed_body"] < th.human_clearance
        c.min_table_distance = min(c.min_table_distance, distance["table"])
        c.violations["table"] += distance["table"] < th.table_clearance
        pushed_recently = self._pushed_recently(force)     # updated every step
        pushed = touching or self._touching or pushed_recently
        self._check_self(plant.GetPositions(plant_context, self._robot), pushed)
        self._check_joints(q, v, pushed)
        self._touching = touching
        if diagnostics is not None:
            for name in diagnostics.active:
                c.filter_active_steps[name] = c.filter_active_steps.get(name, 0) + 1
            c.safe_stops += bool(diagnostics.safe_stop_reason)

    def _pushed_recently(self, force: float) -> bool:
        """Whether the human's contact force on the robot (``force``, N, this step)
        acted this step or within ``push_settle_time`` before it (the plant's contact
        results: hydroelastic contact carries force a little before the signed
        distance reaches zero)."""
        if force > 0.0:
            self._since_push = 0.0
        else:
            self._since_push += self.dt
        return self._since_push <= self.thresholds.push_settle_time + 1e-9

    def _human_force_on_robot(self, plant_context) -> float:
        """Total contact force magnitude (N) between the human and the robot in the
        plant's last step (its contact results are sampled at its own steps)."""
        results = self._plant.get_contact_results_output_port().Eval(plant_context)
        human, total = self._ids["human"], 0.0
        pairs = []
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pairs.append((info.point_pair().id_A, info.point_pair().id_B, info.contact_force()))
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            pairs.append((surface.id_M(), surface.id_N(), info.F_Ac_W().translational()))
        for a, b, force in pairs:
            if (a in self._robot_ids and b in human) or (b in self._robot_ids and a in human):
                total += float(np.linalg.norm(force))
        return total

    def _check_self(self, q_robot: np.ndarray, pushed: bool) -> None:
        c, th = self.counts, self.thresholds
        claimed = False
        for key, (d, pair) in self._self.min_distances(q_robot).items():
            if d < getattr(c, f"min_{key}_distance"):
                setattr(c, f"min_{key}_distance", d)
                setattr(c, f"closest_{key}_pair", pair)
            c.violations[key] += d < th.self_clearance
            claimed |= key in CLAIMED_SELF_KINDS and d < th.self_clearance
        c.pushed_self_steps += claimed and pushed

    def _check_human(self, distance: float, closing: float, at_limit: bool, arm_moving: bool) -> bool:
        """Count this step's arm contact; True when it is an approaching one."""
        c, th = self.counts, self.thresholds
        c.min_human_distance = min(c.min_human_distance, distance)
        c.near_human_steps += distance < th.near_human
        if distance < th.human_clearance:
            if arm_moving:
                c.human_contact_arm_moving += 1
            else:
                c.human_contact_arm_stopped += 1
            if closing < -th.approach_speed:
                c.violations["human_contact_approaching"] += 1
                c.human_contact_approaching_at_braking_limit += at_limit
                return True
            c.human_contact_not_approaching += 1
        return False

    def _check_joints(self, q: np.ndarray, v: np.ndarray, pushed: bool) -> None:
        c, th = self.counts, self.thresholds
        margin = float(np.min(np.minimum(q - self._q_low, self._q_high - q)))
        c.min_position_margin = min(c.min_position_margin, margin)
        c.violations["joint_position"] += margin < 0.0
        ratio = float(np.max(np.abs(v) / self._v_max))
        c.max_speed_ratio = max(c.max_speed_ratio, ratio)
        c.violations["joint_velocity"] += ratio > 1.0
        if self._last_v is not None:
            a = float(np.max(np.abs(v - self._last_v))) / self.dt
            c.max_acceleration = max(c.max_acceleration, a)
            if a > th.acceleration:
                if pushed:
                    c.pushed_acceleration_steps += 1
                else:
                    c.violations["joint_acceleration"] += 1
        self._last_v = v.copy()

    def total_violations(self) -> int:
        return int(sum(self.counts.violations.values()))

    def report(self) -> dict:
        out = dc.asdict(self.counts)
        out["violations"] = {k: int(n) for k, n in out["violations"].items()}
        out["total_violations"] = self.total_violations()
        out["self_pairs_excluded"] = list(self._self.excluded)
        return out
