"""HumanActor: the scripted participant's gesture timeline.

Timeline (``HumanPhase``; the phase changes only at the periodic update):

    RELAXED      relaxed hand in view, for initial_relaxed_duration + U(0, onset_delay_jitter)
    RAISING      raise the hand and form the pointing gesture (raise_duration)
    POINTING     hold: the index finger ray passes through the target, give or take
                 the trial's aim error (point_hold_duration)
    LOWERED      lower back to the relaxed pose (lower_duration), then wait while the
                 robot grasps: grasp_wait_duration more, or -- when ``robot_has_object``
                 is connected -- until it has read >= 0.5 for a reaction delay
                 (handover_reaction_delay + U(0, reaction_delay_jitter)); the phase
                 lasts at most grasp_wait_timeout
    TO_HANDOVER  move to the handover pose and open the palm, normal +z world
                 (move_to_handover_duration)
    PALM_OPEN    hold the open palm until ``object_on_palm`` (if connected) reads
                 >= 0.5, or palm_hold_timeout
    DONE         keep holding the open palm

Motion between poses is a minimum-jerk blend in joint space,
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = elapsed / duration, so position,
velocity and acceleration are continuous at every phase change; a small tremor
A sin(2 pi f_i t + phi_i) - A sin(phi_i) (per axis) is added to the hand position.

Poses come from the plant's own kinematics (a private plant context).  The forearm
rotation R maps two directions measured in the forearm frame F onto two world
directions: the primary one exactly, the secondary one as closely as possible
(Gram-Schmidt on both pairs, R = B A^T).  Pointing: the index MCP->tip direction
d_F onto u = (T - M) / |T - M| with M = P + R m_F the index MCP (P the wrist
position, m_F the MCP in F; a fixed point, iterated), the palm normal towards
``pointing_palm_normal``; then R is turned by the aim error (angle alpha =
min(|N(0, sigma)|, 3 sigma) about a random axis normal to u) about M.  Handover:
the palm normal onto +z world, the fingers towards ``handover_finger_direction``,
and the wrist placed so the ``palm_center`` frame is at the handover position.

Randomness (onset delay, reaction delay, aim error, tremor phases and
frequencies) is drawn once from ``seed`` at construction.

Ports
  inputs  robot_has_object (1, optional), object_on_palm (1, optional)
  outputs human_desired_state (2 n: [q_d, v_d] in human_joint_names order),
          phase (AbstractValue HumanPhase), true_gesture (AbstractValue str:
          "pointing" | "open_palm" | "other"; for metrics only),
          palm (AbstractValue PalmState, from the commanded pose)
The outputs depend only on time and the discrete state (no direct feedthrough).
"""

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.systems.framework import BasicVector, LeafSystem

from give_drake.station.human_model import (BASE_JOINTS, BASE_ROTATION_JOINTS, gesture_joint_positions,
                                    human_joint_names, human_position_indices,
                                    set_default_human_positions)
from give_drake.common.types import TRUE_GESTURE, HumanPhase, PalmState
from give_drake.station.config import HumanActorConfig
from give_drake.common.contexts import own_context










def minimum_jerk(tau: float) -> tuple[float, float]:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and ds/dtau, tau clamped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau)**2
    return s, ds


def rotation_aligning(primary_F, primary_W, secondary_F, secondary_W) -> np.ndarray:
    """R_WF with R primary_F = primary_W (unit) and R secondary_F as close to
    secondary_W as that allows."""
    def frame(a, b, label):
        e1 = np.asarray(a, float) / np.linalg.norm(a)
        e3 = np.asarray(b, float) - np.dot(b, e1) * e1
        if np.linalg.norm(e3) < 1e-9:
            raise ValueError(f"rotation_aligning: {label} directions are parallel")
        e3 /= np.linalg.norm(e3)
        return np.column_stack([e1, np.cross(e3, e1), e3])
    return frame(primary_W, secondary_W, "world") @ frame(primary_F, secondary_F, "body").T


def _as_point(value, label: str) -> np.ndarray:
    point = np.asarray(value, dtype=float).reshape(-1)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ValueError(f"HumanActor: {label} must be 3 finite numbers, got {value}")
    return point


def _unwrap(angle: float, reference: float) -> float:
    return reference + (angle - reference + np.pi) % (2 * np.pi) - np.pi


class HumanActor(LeafSystem):
    """Scripted participant: points at the target, waits, then offers an open palm."""

    def __init__(self, plant, human_instance, config: HumanActorConfig,
                 pointing_hand_position_W, target_position_W, handover_palm_position_W,
                 seed: int = 0, set_plant_defaults: bool = True):
        """``pointing_hand_position_W``: wrist position while pointing (before the
        far-hand offset); ``handover_palm_position_W``: palm-surface centre during
        the handover.  With ``set_plant_defaults`` the plant's default human
        positions become this actor's initial command, so a simulation starts at rest.
        """
        LeafSystem.__init__(self)
        config.validate()
        self._config = config
        self._plant = plant
        self._instance = human_instance
        self._names = human_joint_names(plant, human_instance)
        if len(self._names) == 0:
            raise ValueError("HumanActor: the human model instance has no actuators")
        self._position_indices = human_position_indices(plant, human_instance)
        self._context = plant.CreateDefaultContext()
        self._target_W = _as_point(target_position_W, "target_position_W")
        pointing_W = _as_point(pointing_hand_position_W, "pointing_hand_position_W")
        if config.far_hand:
            pointing_W = pointing_W + np.asarray(config.far_hand_offset)
        self._pointing_wrist_W = pointing_W
        self._handover_W = _as_point(handover_palm_position_W, "handover_palm_position_W")
        self._draw_randomness(np.random.default_rng(seed))
        self._build_poses()
        if set_plant_defaults:
            set_default_human_positions(plant, human_instance,
                                        dict(zip(self._names, self._poses["relaxed"])))

        n = len(self._names)
        x0 = np.full(3 + len(HumanPhase), -1.0)
        x0[0], x0[1], x0[3 + HumanPhase.RELAXED] = HumanPhase.RELAXED, 0.0, 0.0
        self._state = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(config.update_period, 0.0, self._update)
        self.DeclareVectorInputPort("robot_has_object", 1)
        self.DeclareVectorInputPort("object_on_palm", 1)
        depends = {self.time_ticket(), self.xd_ticket()}
        self.DeclareVectorOutputPort("human_desired_state", 2 * n, self._calc_desired_state,
                                     prerequisites_of_calc=depends)
        self.DeclareAbstractOutputPort("phase", lambda: AbstractValue.Make(HumanPhase.RELAXED),
                                       self._calc_phase, prerequisites_of_calc=depends)
        self.DeclareAbstractOutputPort("true_gesture", lambda: AbstractValue.Make("other"),
                                       self._calc_true_gesture, prerequisites_of_calc=depends)
        self.DeclareAbstractOutputPort("palm", lambda: AbstractValue.Make(PalmState()),
                                       self._calc_palm, prerequisites_of_calc=depends)

    # --- randomness and poses --------------------------------------------------

    def _draw_randomness(self, rng) -> None:
        c = self._config
        self._relaxed_duration = c.initial_relaxed_duration + rng.uniform(0, c.onset_delay_jitter)
        self._reaction_delay = c.handover_reaction_delay + rng.uniform(0, c.reaction_delay_jitter)
        sigma = np.radians(c.aim_error_std_deg)
        self._aim_error = min(abs(rng.normal(0.0, 1.0)) * sigma, 3 * sigma)
        self._aim_azimuth = rng.uniform(0, 2 * np.pi)
        self._tremor_phase = rng.uniform(0, 2 * np.pi, 3)
        self._tremor_omega = 2 * np.pi * c.tremor_frequency * rng.uniform(0.8, 1.2, 3)

    def _set_hand(self, gesture: str) -> None:
        """Base at the world origin, hand in ``gesture``: then world == forearm frame."""
        angles = dict.fromkeys(BASE_JOINTS, 0.0) | gesture_joint_positions(gesture)
        self._set_q(np.array([angles[n] for n in self._names]))

    def _set_q(self, q: np.ndarray) -> None:
        q_all = self._plant.GetPositions(self._context)
        q_all[self._position_indices] = q
        self._plant.SetPositions(self._context, q_all)

    def _frame_in_world(self, name: str):
        frame = self._plant.GetFrameByName(name, self._instance)
        return frame.CalcPoseInWorld(self._context)

    def _joint_vector(self, R_WF: np.ndarray, p_WF: np.ndarray, gesture: str,
                      reference: np.ndarray | None) -> np.ndarray:
        rpy = RollPitchYaw(RotationMatrix(R_WF))
        base = {"base_x": p_WF[0], "base_y": p_WF[1], "base_z": p_WF[2],
                "base_yaw": rpy.yaw_angle(), "base_pitch": rpy.pitch_angle(),
                "base_roll": rpy.roll_angle()}
        angles = base | gesture_joint_positions(gesture)
        q = np.array([angles[n] for n in self._names])
        if reference is not None:        # take the short way round from the reference
            for name in BASE_ROTATION_JOINTS:
                i = self._names.index(name)
                q[i] = _unwrap(q[i], reference[i])
        return q

    def _build_poses(self) -> None:
        c = self._config
        self._set_hand("relaxed")
        X_FP = self._frame_in_world("palm")
        R_rel = rotation_aligning(X_FP.rotation().col(0), c.relaxed_finger_direction,
                                  X_FP.rotation().col(2), c.pointing_palm_normal)
        q_relaxed = self._joint_vector(R_rel, self._pointing_wrist_W + np.asarray(c.relaxed_offset),
                                       "relaxed", None)
        q_point = self._pointing_pose(q_relaxed)
        self._set_hand("open_palm")
        X_FC = self._frame_in_world("palm_center")
        R_hand = rotation_aligning(X_FC.rotation().col(2), [0.0, 0.0, 1.0],
                                   X_FC.rotation().col(0), c.handover_finger_direction)
        p_hand = self._handover_W - R_hand @ X_FC.translation()
        q_handover = self._joint_vector(R_hand, p_hand, "open_palm", q_relaxed)
        self._poses = {"relaxed": q_relaxed, "pointing": q_point, "handover": q_handover}
        hold = self._poses
        self._segments = {
            HumanPhase.RELAXED: (hold["relaxed"], hold["relaxed"], 1.0),
            HumanPhase.RAISING: (hold["relaxed"], hold["pointing"], c.raise_duration),
            HumanPhase.POINTING: (hold["pointing"], hold["pointing"], 1.0),
            HumanPhase.LOWERED: (hold["pointing"], hold["relaxed"], c.lower_duration),
            HumanPhase.TO_HANDOVER: (hold["relaxed"], hold["handover"],
                                     c.move_to_handover_duration),
            HumanPhase.PALM_OPEN: (hold["handover"], hold["handover"], 1.0),
            HumanPhase.DONE: (hold["handover"], hold["handover"], 1.0),
        }

    def _pointing_pose(self, q_relaxed: np.ndarray) -> np.ndarray:
        self._set_hand("pointing")
        m_F = self._frame_in_world("kp_05_index_mcp").translation()
        d_F = self._frame_in_world("kp_08_index_tip").translation() - m_F
        n_F = self._frame_in_world("palm").rotation().col(2)
        normal_W = self._config.pointing_palm_normal
        P = self._pointing_wrist_W
        R = np.eye(3)
        for _ in range(10):              # M depends on R only weakly (|m_F| << |T - P|)
            mcp_W = P + R @ m_F
            u = self._target_W - mcp_W
            if np.linalg.norm(u) < 0.05:
                raise ValueError("HumanActor: pointing_hand_position_W is within 5 cm "
                                 "of the target")
            R = rotation_aligning(d_F, u, n_F, normal_W)
        u /= np.linalg.norm(u)
        R = self._aim_rotation(u) @ R
        self._pointing_origin_W = mcp_W
        self._pointing_direction_W = R @ d_F / np.linalg.norm(d_F)
        return self._joint_vector(R, mcp_W - R @ m_F, "pointing", q_relaxed)

    def _aim_rotation(self, u: np.ndarray) -> np.ndarray:
        e1 = np.cross(u, [0.0, 0.0, 1.0])
        if np.linalg.norm(e1) < 1e-6:
            e1 = np.cross(u, [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        axis = np.cos(self._aim_azimuth) * e1 + np.sin(self._aim_azimuth) * np.cross(u, e1)
        return AngleAxis(self._aim_error, axis).rotation()

    # --- public accessors -------------------------------------------------------

    def joint_names(self) -> list[str]:
        return list(self._names)

    def pose_positions(self, pose: str) -> np.ndarray:
        """Joint positions of the "relaxed", "pointing" or "handover" pose (no tremor)."""
        if pose not in self._poses:
            raise ValueError(f"unknown pose '{pose}' (known: {', '.join(self._poses)})")
        return self._poses[pose].copy()

    def initial_positions(self) -> np.ndarray:
        return self._poses["relaxed"].copy()

    def pointing_direction_W(self) -> np.ndarray:
        """Unit index MCP->tip direction of the commanded pointing pose (with aim error)."""
        return self._pointing_direction_W.copy()

    def pointing_origin_W(self) -> np.ndarray:
        """Index MCP position of the commanded pointing pose."""
        return self._pointing_origin_W.copy()

    def pointing_wrist_position_W(self) -> np.ndarray:
        return self._pointing_wrist_W.copy()

    def aim_error_deg(self) -> float:
        """Angle between the pointing ray and the ray through the target centre."""
        return float(np.degrees(self._aim_error))

    def relaxed_duration(self) -> float:
        """Time in RELAXED for this seed (initial duration + onset delay)."""
        return self._relaxed_duration

    def phase_log(self, context) -> list[dict]:
        """``[{"phase": name, "time": entry time}, ...]`` in order; accepts this
        system's context or the root context of a diagram holding it."""
        context = own_context(self, context)
        entries = context.get_discrete_state(self._state).value()[3:]
        log = [{"phase": HumanPhase(i).name, "time": float(t)}
               for i, t in enumerate(entries) if t >= 0]
        return sorted(log, key=lambda e: e["time"])

    # --- timeline ---------------------------------------------------------------

    def _next_phase(self, context, phase: HumanPhase, elapsed: float, x: np.ndarray):
        c = self._config
        if phase == HumanPhase.RELAXED and elapsed >= self._relaxed_duration:
            return HumanPhase.RAISING
        if phase == HumanPhase.RAISING and elapsed >= c.raise_duration:
            return HumanPhase.POINTING
        if phase == HumanPhase.POINTING and elapsed >= c.point_hold_duration:
            return HumanPhase.LOWERED
        if phase == HumanPhase.LOWERED and elapsed >= c.lower_duration:
            return HumanPhase.TO_HANDOVER if self._grasp_done(context, elapsed, x) else None
        if phase == HumanPhase.TO_HANDOVER and elapsed >= c.move_to_handover_duration:
            return HumanPhase.PALM_OPEN
        if phase == HumanPhase.PALM_OPEN:
            port = self.GetInputPort("object_on_palm")
            landed = port.HasValue(context) and port.Eval(context)[0] >= 0.5
            if landed or elapsed >= c.palm_hold_timeout:
                return HumanPhase.DONE
        return None

    def _grasp_done(self, context, elapsed: float, x: np.ndarray) -> bool:
        """Whether the human stops waiting for the grasp; latches x[2], the time
        ``robot_has_object`` was first seen."""
        port = self.GetInputPort("robot_has_object")
        if not port.HasValue(context):
            return elapsed >= self._config.lower_duration + self._config.grasp_wait_duration
        t = context.get_time()
        if x[2] < 0 and port.Eval(context)[0] >= 0.5:
            x[2] = t
        reacted = x[2] >= 0 and t - x[2] >= self._reaction_delay
        return reacted or elapsed >= self._config.grasp_wait_timeout

    def _update(self, context, discrete_state) -> None:
        x = context.get_discrete_state(self._state).value().copy()
        t = context.get_time()
        phase = HumanPhase(int(round(x[0])))
        next_phase = self._next_phase(context, phase, t - x[1], x)
        if next_phase is not None:
            x[0], x[1] = next_phase, t
            x[3 + next_phase] = t
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _phase_and_elapsed(self, context) -> tuple[HumanPhase, float]:
        x = context.get_discrete_state(self._state).value()
        return HumanPhase(int(round(x[0]))), context.get_time() - x[1]

    def _commanded(self, context) -> tuple[np.ndarray, np.ndarray]:
        phase, elapsed = self._phase_and_elapsed(context)
        q_from, q_to, duration = self._segments[phase]
        s, ds = minimum_jerk(elapsed / duration)
        q = q_from + s * (q_to - q_from)
        v = (ds / duration) * (q_to - q_from)
        t = context.get_time()
        a = self._config.tremor_amplitude
        angle = self._tremor_omega * t + self._tremor_phase
        q[:3] += a * (np.sin(angle) - np.sin(self._tremor_phase))    # zero at t = 0
        v[:3] += a * self._tremor_omega * np.cos(angle)
        return q, v

    def _calc_desired_state(self, context, output) -> None:
        q, v = self._commanded(context)
        output.SetFromVector(np.concatenate([q, v]))

    def _calc_phase(self, context, output) -> None:
        output.set_value(self._phase_and_elapsed(context)[0])

    def _calc_true_gesture(self, context, output) -> None:
        output.set_value(TRUE_GESTURE[self._phase_and_elapsed(context)[0]])

    def _calc_palm(self, context, output) -> None:
        phase = self._phase_and_elapsed(context)[0]
        self._set_q(self._commanded(context)[0])
        X_WC = self._frame_in_world("palm_center")
        output.set_value(PalmState(centre=X_WC.translation().copy(),
                                   normal=X_WC.rotation().col(2).copy(), valid=True,
                                   is_open=phase in (HumanPhase.PALM_OPEN, HumanPhase.DONE)))
