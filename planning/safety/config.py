"""The safety filter's configuration: every constraint's dataclass and the filter's own.

Dataclasses only (no numpy, pinocchio or OSQP), so a scenario file reads them
cheaply; each constraint module in ``constraints/`` implements the rows its
config describes.  Units: m, s, rad.
"""

from dataclasses import dataclass, field


@dataclass
class BarrierConfig:
    """Rate rule of one barrier family (units of the barrier: m, rates m/s)."""

    gamma: float = 5.0             # 1/s, exponential rate near the boundary
    brake_decel: float = 1.0       # m/s^2 the arm is assumed to manage along the barrier's gradient
    recover_speed: float = 0.05    # m/s, largest requested recovery once violated
    margin: float = 0.005          # m kept beyond the limit (covers linearisation and estimation)


@dataclass
class JointPositionLimitConfig:
    enabled: bool = True


@dataclass
class JointVelocityLimitConfig:
    enabled: bool = True


@dataclass
class JointAccelerationLimitConfig:
    enabled: bool = True


@dataclass
class HumanClearanceConfig:
    enabled: bool = True
    d_min: float = 0.05                    # m between sphere and body surfaces
    activation_distance: float = 0.40      # m, rows used below this distance
    points_per_sphere: int = 2
    exempt_in_release_funnel: bool = True
    anticipate: bool = True                # inflate each human sphere by its speed x the look-ahead
    # True: a human point moving away lets the arm close on it at that speed (the drift
    # term taken whole, as before session 15); False: only an approaching point moves the bound
    credit_retreat: bool = False
    barrier: BarrierConfig = field(default_factory=BarrierConfig)


@dataclass
class HumanLinkClearanceConfig:
    """The shoulder and upper arm on their exact URDF boxes against the human's
    spheres (constraints/human_link_clearance.py), with human_clearance's d_min,
    anticipation and barrier: the sphere cover cannot see these links' boxes
    sweep when they turn."""
    enabled: bool = True
    frames: list[str] = field(default_factory=lambda: ["arm_link1", "arm_link2"])
    points_per_box: int = 3                # rows per box, for its nearest human points
    activation_distance: float = 0.40      # m (to the anticipated human): rows used below it (0.15
                                           # measured no better than without the rows, BENCHMARKS.md)


@dataclass
class AbovePalmConfig:
    enabled: bool = True
    h_min: float = 0.10           # m above the palm plane outside the funnel
    rim_width: float = 0.08       # m of h_min beyond the funnel's radius at h_min
    outer_slope: float = 1.0      # m of height per m of lateral distance on the flank
    barrier: BarrierConfig = field(default_factory=BarrierConfig)


@dataclass
class TableClearanceConfig:
    enabled: bool = True
    top_z: float = 0.72
    x_range: list[float] = field(default_factory=lambda: [0.42, 1.02])
    y_range: list[float] = field(default_factory=lambda: [-0.70, 0.50])
    thickness: float = 0.05
    margin: float = 0.005                      # m between sphere and table surfaces
    groups: list[str] = field(default_factory=lambda: ["gripper"])
    barrier: BarrierConfig = field(default_factory=lambda: BarrierConfig(margin=0.002))


@dataclass
class SelfClearanceConfig:
    enabled: bool = True
    margin: float = 0.02
    groups: list[str] = field(default_factory=lambda: ["gripper", "fruit"])
    # Counted only in the least-shortfall QP (constraints/self_clearance.py),
    # with their own margin (their spheres overshoot the link boxes by 1-3 cm).
    last_resort_groups: list[str] = field(default_factory=lambda: ["arm"])
    arm_margin: float = 0.0
    barrier: BarrierConfig = field(default_factory=BarrierConfig)


@dataclass
class OwnArmClearanceConfig:
    """The wrist and gripper vs the same arm's shoulder and upper arm
    (exact URDF boxes, constraints/own_arm_clearance.py).  The home pose keeps
    6.2 mm between gripper and shoulder, so margin + barrier.margin stay below it."""

    enabled: bool = True
    margin: float = 0.002                  # m between the boxes
    influence: float = 0.05                # m: pairs surely farther apart get no row this step
    barrier: BarrierConfig = field(default_factory=lambda: BarrierConfig(margin=0.001))


@dataclass
class ArmBodyClearanceConfig:
    """The forearm and wrist keep off the chest and head, on the URDF's exact
    boxes (constraints/arm_body_clearance.py).  The expert's own motions bring
    link 4 within 2.0 mm and link 5 within 1.8 mm of the chest box, so
    margin + barrier.margin stay below that."""

    enabled: bool = True
    frames: list[str] = field(default_factory=lambda: ["arm_link4", "arm_link5", "arm_link6"])
    margin: float = 0.0005                 # m between the boxes
    influence: float = 0.05                # m: pairs surely farther apart get no row this step
    barrier: BarrierConfig = field(default_factory=lambda: BarrierConfig(margin=0.0005))


@dataclass
class PinchGuardConfig:
    """No closing of a gap between an arm link's box and the chest or head while
    part of the person is in it (constraints/pinch_guard.py)."""

    enabled: bool = True
    frames: list[str] = field(default_factory=lambda: ["arm_link1", "arm_link2", "arm_link3", "arm_link4",
                                                       "arm_link5", "arm_link6", "gripper_link"])
    occupancy: float = 0.03                # m: a human sphere this near both boxes occupies the gap


@dataclass
class SpeedSeparationConfig:
    enabled: bool = True
    v_min: float = 0.05              # m/s at d = d_stop
    k: float = 1.0                   # 1/s, speed gained per metre of separation
    d_stop: float = 0.10             # m
    v_cap: float = 1.0               # m/s
    directions: str = "axes_diagonals"
    slack_weight: float = 20.0       # quadratic cost on sigma (fallback QP; larger slows OSQP)
    slack_linear_weight: float = 1.0


@dataclass
class GripperInterlockConfig:
    enabled: bool = True
    max_width: float = 0.10          # m, full opening
    open_tolerance: float = 0.002    # m of opening ignored (noise)
    hold_width_min: float = 0.01     # m
    release_max_height: float = 0.15 # m: the TCP at most this high over the palm to release (the
                                     # funnel reaches higher; a fruit let go there falls, not lands)
    squeeze_tolerance: float = 0.003 # m
    guard_jaws: bool = True          # no closing while part of the person is between the pads (jaws.py)
    jaws_margin: float = 0.01        # m: a human sphere this near the space between the pads is in it


@dataclass
class PalmFunnelConfig:
    floor_height: float = 0.05       # m above the palm plane: lowest point of the held fruit's centre
    floor_radius: float = 0.04       # m, funnel radius at the floor
    half_angle_deg: float = 35.0     # cone half-angle
    top_height: float = 0.25         # m, top of the release zone


@dataclass
class OsqpConfig:
    eps_abs: float = 1.0e-4
    eps_rel: float = 1.0e-4
    max_iter: int = 1000
    check_termination: int = 10           # iterations between convergence checks (each costs about an iteration)
    rho: float = 0.1
    adaptive_rho: bool = True
    polishing: bool = False
    alpha: float = 1.6
    scaling: int = 10
    sigma: float = 1.0e-6
    adaptive_rho_interval: int = 25       # iterations; 0 would let OSQP pick it from timings (not reproducible)
    accept_violation: float = 1.0e-4


@dataclass
class SafetyFilterConfig:
    dt: float = 0.01
    kp: float = 10.0                       # 1/s, position error feedback into v_ref
    correction_max: float = 0.5            # rad/s, cap on that feedback
    weights: list[float] = field(default_factory=lambda: [1.0] * 6)
    regularization: float = 1.0e-3     # pull towards the previous velocity
    resync_tolerance: float = 0.2          # rad, measured vs own command state
    yield_to_push: bool = True             # adopt the measured state when the human pushed the arm clear
    yield_tolerance: float = 0.005         # rad of tracking error before a push is looked for
    fruit_radius: float = 0.035            # m, held-object sphere at the TCP
    max_human_speed: float = 2.0           # m/s, cap on the estimated human point speed
    human_velocity_time_constant: float = 0.01   # s, low-pass on the differenced human velocity (0: none)
    stop_when_human_unknown: bool = False
    least_shortfall: bool = True           # a last-resort QP (the human rows softened) before a safe stop
    per_row_shortfall: bool = True         # there a slack per human row (L1); false: one shared by all
    joint_position: JointPositionLimitConfig = field(default_factory=JointPositionLimitConfig)
    joint_velocity: JointVelocityLimitConfig = field(default_factory=JointVelocityLimitConfig)
    joint_acceleration: JointAccelerationLimitConfig = field(default_factory=JointAccelerationLimitConfig)
    human_clearance: HumanClearanceConfig = field(default_factory=HumanClearanceConfig)
    human_link_clearance: HumanLinkClearanceConfig = field(default_factory=HumanLinkClearanceConfig)
    above_palm: AbovePalmConfig = field(default_factory=AbovePalmConfig)
    table_clearance: TableClearanceConfig = field(default_factory=TableClearanceConfig)
    self_clearance: SelfClearanceConfig = field(default_factory=SelfClearanceConfig)
    own_arm_clearance: OwnArmClearanceConfig = field(default_factory=OwnArmClearanceConfig)
    pinch_guard: PinchGuardConfig = field(default_factory=PinchGuardConfig)
    arm_body_clearance: ArmBodyClearanceConfig = field(default_factory=ArmBodyClearanceConfig)
    speed_separation: SpeedSeparationConfig = field(default_factory=SpeedSeparationConfig)
    gripper_interlock: GripperInterlockConfig = field(default_factory=GripperInterlockConfig)
    funnel: PalmFunnelConfig = field(default_factory=PalmFunnelConfig)
    osqp: OsqpConfig = field(default_factory=OsqpConfig)
    prune_rows: bool = True                # free the rows the joint-velocity box already implies
