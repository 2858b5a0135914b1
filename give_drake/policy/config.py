"""The scenario's ``policy`` and ``expert`` sections (dataclasses only).

Policy backends are chosen by name through ``POLICY_BACKENDS`` (name ->
"module:factory"); ``give_drake.policy.factory`` imports a backend's module
only when it is asked for, so reading a scenario never loads a model.
"""

import dataclasses as dc

from give_drake.policy.flow.config import FlowBackendConfig
from give_drake.policy.openpi.config import OpenpiConfig

POLICY_BACKENDS = {
    "expert": "give_drake.policy.expert:make_expert",
    "hold": "give_drake.policy.hold.backend:make_hold",
    "openpi": "give_drake.policy.openpi.backend:make_openpi",
    "flow": "give_drake.policy.flow.flow_backend:make_flow_backend",
    "grounded": "give_drake.policy.grounded.backend:make_grounded",
}
# Backends that read the privileged ports (true object poses, human phase, palm).
PRIVILEGED_BACKENDS = ("expert",)
# Backends that look at the right wrist image; for the others it is not rendered.
WRIST_IMAGE_READERS = ("flow", "openpi")
# Backends that read GIVE's outputs (raw head RGB-D, camera pose, hand, VGP ray); served
# over openpi's protocol they ask the client for the GIVE extras (policy/openpi/give_extras.py).
GIVE_EXTRAS_READERS = ("grounded",)
# Backends that read the head depth image in every frame (grounded: its localisation;
# openpi: the raw head RGB-D it sends a server that asks for GIVE extras).
DEPTH_EVERY_FRAME = ("grounded", "openpi")


@dc.dataclass
class PolicyConfig:
    backend: str = "expert"
    replan_period: float = 0.5      # s between chunks
    horizon: int = 16               # waypoints per chunk
    step: float = 0.1               # s between waypoints
    # The head image a learned policy sees (diagram output ``policy_head_image``):
    # the VGP-augmented head frame letterboxed to [height, width], no second render.
    image_size_hw: list[int] = dc.field(default_factory=lambda: [224, 224])
    openpi: OpenpiConfig = dc.field(default_factory=OpenpiConfig)   # backend "openpi"
    flow: FlowBackendConfig = dc.field(default_factory=FlowBackendConfig)   # backend "flow"


@dc.dataclass
class ExecutionNoiseConfig:
    """DART noise on the expert's executed TCP positions while collecting
    (``execution_noise.py``); the dataset records the unperturbed action."""
    std: float = 0.0                   # m per axis at each knot; 0 = off
    period: float = 0.5                # s between knots (and the ramp-in)
    limit: float = 0.03                # m per axis at most
    stages: list[str] = dc.field(default_factory=lambda: ["deliver"])   # ExpertStage names


@dc.dataclass
class ExpertConfig:
    decision_delay: float = 1.0        # s of stable pointing before moving (SIP's 1.0 s)
    start_delay: float = 0.0           # s more before the grasp starts, pointing or not (a slow
                                       # demonstrator: late-start demonstrations, collect --late-start)
    reaction_delay: float = 0.3        # s after the palm opens
    velocity_scale: float = 0.8        # of the arm's velocity limits
    acceleration_scale: float = 0.5
    free_tcp_speed: float = 0.45       # m/s, TCP cap on the free moves (approach, carry)
    grasp_tcp_speed: float = 0.25      # m/s, TCP cap descending onto the fruit and lifting it
    palm_tcp_speed: float = 0.15       # m/s, TCP cap lowering onto the palm and retreating
    hand_radius: float = 0.12          # m, disc around the palm centre covering the open hand
    ssm_fraction: float = 0.9          # of the filter's speed-separation limit near the hand
    joint_space_moves: bool = True     # free moves straight in joint space when clear
    clearance_margin: float = 0.01     # m beyond the safety filter's margins (joint moves)
    pregrasp_height: float = 0.12      # above the grasp point (m)
    lift_height: float = 0.15
    pad_clearance: float = 0.006       # finger pads above the table (m)
    close_duration: float = 0.8
    release_height: float = 0.075      # TCP above the palm centre when releasing
    transit_height: float = 0.14       # over the palm before descending
    transit_raises: list[float] = dc.field(default_factory=lambda: [0.0, 0.04, 0.07])
                                       # m added to it, tried in turn for a joint-space carry
    open_duration: float = 0.4
    release_hold: float = 1.0
    retreat: list[float] = dc.field(default_factory=lambda: [-0.12, 0.0, 0.10])
    tracking_tolerance: float = 0.05   # m: beyond this lag the plan's clock waits for the arm
    min_rate: float = 0.1              # slowest plan rate (plan s per s) after a lag
    rate_recovery: float = 1.0         # 1/s: plan rate regained per second while keeping up
    # Long fruits are released lying across the palm (the gripper rolled 90 deg
    # about its axis): held along the pitched gripper they would touch the
    # fingers with one end first and roll off the palm sideways.
    across_palm_objects: list[str] = dc.field(default_factory=lambda: ["carrot"])
    execution_noise: ExecutionNoiseConfig = dc.field(default_factory=ExecutionNoiseConfig)


@dc.dataclass
class GroundedConfig:
    """The ``grounded`` backend: intent from GIVE's outputs, the head RGB-D image
    and the robot state only (motions: the expert's planner and timings)."""
    # Table-object segmentation from the head depth image (localisation.py).
    min_height: float = 0.008          # m above the table top: part of an object
    max_height: float = 0.12           # m: anything higher (a hand) is not on the table
    table_margin: float = 0.02         # m inside the table's edge
    min_pixels: int = 40               # smallest object segment
    visible_bias: float = 0.1          # x half height: centre behind the visible surface
    # Target choice (targeting.py).
    max_pixel_distance: float = 80.0   # px: farther from the grounded point, no object
    max_hit_distance: float = 0.10     # m: depth-adaptive 3D hit to an object's centre
    # Phases (phases.py).
    stable_time: float = 1.0           # s a gesture holds before it counts (SIP backend none)
    min_votes: int = 1                 # pointing frames that grounded an object
    # s between grounding votes while the hand points: every head-camera frame
    # (10 Hz), not every replan.  A far hand's ray lands on the object in one
    # frame and passes over it the next; sampled at the 2 Hz replan the policy
    # saw only the misses (BENCHMARKS.md, far-hand block).
    vote_period: float = 0.1
    # Palm from the 21 keypoints lifted with depth (palm.py).
    palm_frames: int = 5               # latest open-palm estimates averaged
    # Prior height of the palm above the table top before the palm is seen: the
    # lifted fruit is staged at the planner's transit height over it (a prior of
    # the task, not the scenario's handover position, which the policy never reads).
    palm_height_prior: float = 0.22
    # While it waits for the open palm the held object is raised at most this
    # far (m) above its lift point: held up at the transit height it sits on the
    # head camera's line of sight to the palm and hides the gesture it waits for.
    wait_raise_max: float = 0.0
