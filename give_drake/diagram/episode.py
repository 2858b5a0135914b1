"""One trial of the experiment protocol, as data, and the function that runs it.

A ``TrialSpec`` names what varies between the paper's trials -- setting
(scenario file), target object, the location it sits at, participant, policy,
seed -- and ``trial_scenario`` turns it into a Scenario: the target goes to its
location and the two other fruits fill the remaining locations in a fixed order.

``run_trial(spec, out_dir=None)`` simulates it and returns the episode record
(the same dict ``python -m give_drake.simulate`` writes to ``episode.json``, by ``run_episode``);
with ``out_dir=None`` no media are written and the record keeps only the GIVE
summary and SIP queries (sweeps), otherwise the run folder gets the replay,
videos, keyframes and the full GIVE record too.  ``cameras=False`` skips rendering
(and with it perception and prompting): the privileged expert does not look
at the images, so its sweeps run several times faster without them.
"""

from __future__ import annotations

import contextlib
import hashlib
import dataclasses as dc
import json
import logging
import signal
import threading
import time
from pathlib import Path

from give_drake.common.paths import DIAGRAMS_DIR
from give_drake.common.records import jsonable, write_text_atomic
from give_drake.scenario import FRUITS, ObjectPlacement, Scenario, ScenarioError, load_scenario
from give_drake.scenario.loader import check_backends

SETTING_FILES = {1: "handover.yaml", 2: "setting2.yaml"}


@dc.dataclass
class TrialSpec:
    setting: int = 1
    target: str = "peach"
    location: str = "A"
    participant: str = "seen"
    policy: str = "expert"
    seed: int = 0
    far_hand: bool = False
    scenario_file: str = ""            # overrides the setting's default file
    cameras: bool = True               # False: no rendering (privileged policies only)
    overrides: list = dc.field(default_factory=list)   # "section.field=value" (--set), applied at load

    def key(self) -> str:
        """Stable identifier (used to resume interrupted sweeps)."""
        far = "-far" if self.far_hand else ""
        nocam = "" if self.cameras else "-nocam"
        overrides = f"-set{_digest(self.overrides)}" if self.overrides else ""
        return (f"s{self.setting}-{self.target}-{self.location}-{self.participant}"
                f"-{self.policy}{far}{nocam}{overrides}-seed{self.seed}")


def _digest(overrides: list) -> str:
    """Short stable digest of the overrides (they change the episode, so the key)."""
    return hashlib.sha1("\n".join(overrides).encode()).hexdigest()[:8]


def trial_scenario(spec: TrialSpec) -> Scenario:
    path = Path(spec.scenario_file) if spec.scenario_file else DIAGRAMS_DIR / SETTING_FILES[spec.setting]
    scenario = load_scenario(path, settings=spec.overrides)
    if spec.target not in FRUITS:
        raise ScenarioError(f"trial {spec.key()}: unknown target '{spec.target}'")
    if spec.location not in scenario.locations:
        raise ScenarioError(f"trial {spec.key()}: unknown location '{spec.location}'")
    others = [f for f in FRUITS if f != spec.target]
    free = [loc for loc in sorted(scenario.locations) if loc != spec.location]
    scenario.objects = [ObjectPlacement(spec.target, spec.location)] + [
        ObjectPlacement(name, loc) for name, loc in zip(others, free)]
    scenario.target = spec.target
    scenario.setting = spec.setting
    scenario.random_seed = spec.seed
    scenario.human.participant = spec.participant
    scenario.human.far_hand = spec.far_hand
    scenario.human_actor.far_hand = spec.far_hand
    scenario.policy.backend = spec.policy
    try:
        check_backends(scenario)
    except ScenarioError as e:
        raise ScenarioError(f"trial {spec.key()}: {e}") from None
    scenario.head_camera.enabled = scenario.wrist_camera.enabled = spec.cameras
    return scenario


def run_trial(spec: TrialSpec, out_dir: Path | None = None,
              duration: float | None = None) -> dict:
    """Simulate ``spec`` (for ``duration`` s, default the scenario's)."""
    scenario = trial_scenario(spec)
    if duration:
        scenario.duration = duration
    record = run_episode(scenario, out_dir)
    if out_dir is None:
        compact_record(record)
    record["trial"] = dc.asdict(spec)
    record["trial_key"] = spec.key()
    return record


# Per-tick parts of the record a sweep does not keep (its results.json holds every
# episode): the GIVE summary and SIP queries stay.
PER_TICK_GIVE_FIELDS = ("perception", "vgp", "instructions")


def compact_record(record: dict) -> dict:
    """Drop the per-tick GIVE log and the trajectory (in place; returns it)."""
    record.pop("trajectory", None)
    for name in PER_TICK_GIVE_FIELDS:
        record.get("give", {}).pop(name, None)
    return record


# The replay's opening view: from the robot's right, looking at the table between
# the robot (x = 0) and the human's hand (x ~ 1.1 m).
REPLAY_CAMERA_POSITION = (0.69, -1.16, 1.32)
REPLAY_CAMERA_TARGET = (0.60, -0.15, 0.88)
PROGRESS_STEP_S = 0.1


def target_reach_problem(scenario) -> str | None:
    """Why no top-down grasp of the target exists (IK with the yaw free, from the
    home pose, at the expert's grasp height), or None when one does."""
    from give_drake.diagram.builder import target_position
    from give_drake.policy.motion_planner import GRASP_ROTATION, PAD_BELOW_TCP
    from planning.ik import IkSolver, grasp_reachability
    from planning.robot_model import ArmModel

    arm = ArmModel("right")
    target = target_position(scenario)
    target[2] = max(target[2], scenario.table.height + PAD_BELOW_TCP + 0.01)
    return grasp_reachability(IkSolver(arm), target, GRASP_ROTATION, arm.q_home)


def check_reach(scenario) -> str | None:
    """Warn (never refuse: a user may try an unreachable target on purpose) when
    the target has no grasp; returns the reason."""
    if scenario.policy.backend == "none":
        return None
    reason = target_reach_problem(scenario)
    if reason:
        print(f"warning: target '{scenario.target_placement().name}' looks unreachable: {reason}",
              flush=True)
    return reason


def run_episode(scenario, out_dir: Path | None, live_meshcat: bool = False,
                progress: bool = False, catch_interrupt: bool = False) -> dict:
    """Simulate ``scenario`` and return the episode record.

    With ``out_dir`` the run folder gets episode.json, hand.npz, replay.html,
    head.mp4, give.mp4 and keyframes; with ``None`` nothing is written and no
    Meshcat is started (sweeps).  Meshcat's server serves only with
    ``live_meshcat``; otherwise it listens on localhost, silently, just to record
    the replay.  ``progress``: a progress bar over simulated time (stderr).
    ``catch_interrupt``: Ctrl-C (SIGINT) stops the simulation at the next
    ``PROGRESS_STEP_S`` and everything recorded so far is still written, with
    ``"interrupted": true``; a second Ctrl-C raises KeyboardInterrupt.
    """
    from pydrake.systems.analysis import Simulator

    from give_drake.diagram.builder import MakeGiveDiagram
    from give_drake.station.builder import MESHCAT_PUBLISH_PERIOD_S

    unreachable = check_reach(scenario)
    recording = out_dir is not None
    if recording:
        out_dir.mkdir(parents=True, exist_ok=True)
    meshcat = make_meshcat(live_meshcat) if (recording or live_meshcat) else None
    recorders, give_video = _recorders(scenario, out_dir) if recording else (None, None)
    give = MakeGiveDiagram(scenario, meshcat=meshcat, recorders=recorders, give_video=give_video)
    simulator = Simulator(give.diagram)
    simulator.set_target_realtime_rate(1.0 if live_meshcat else 0.0)
    if meshcat is not None:
        meshcat.SetCameraPose(list(REPLAY_CAMERA_POSITION), list(REPLAY_CAMERA_TARGET))
        meshcat.StartRecording(frames_per_second=1.0 / MESHCAT_PUBLISH_PERIOD_S)
    simulator.Initialize()
    wall_start = time.perf_counter()
    with interrupt_flag(catch_interrupt) as interrupted:
        advance(simulator, scenario.duration, interrupted, progress,
                finished=handover_end(give, simulator, scenario.end_after_handover_s))
    wall = time.perf_counter() - wall_start
    context = simulator.get_context()
    sim_time = context.get_time()
    record = {
        "scenario": dc.asdict(scenario),
        "seed": scenario.random_seed,
        "sim_time_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else None,
        "interrupted": interrupted.is_set(),
        "ended_by": ("interrupt" if interrupted.is_set() else
                     "duration" if sim_time >= scenario.duration - 1e-9 else "handover"),
        "human_phases": give.human_actor.phase_log(context),
    }
    record.update(give.episode_results(context))
    _flag_unreachable(record, unreachable)
    if recording:
        _write_outputs(give, meshcat, record, out_dir)
    return record


def make_meshcat(live: bool):
    """Drake's Meshcat: serving on every interface and announcing its URL when
    ``live``; otherwise bound to localhost with its start-up message silenced
    (Drake's Meshcat always runs a server -- recording needs one -- but nobody is
    told to connect)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    if live:
        meshcat = Meshcat()
        print(f"Meshcat live view: {meshcat.web_url()}", flush=True)
        return meshcat
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost", show_stats_plot=False))
    finally:
        drake_log.setLevel(level)


@contextlib.contextmanager
def interrupt_flag(enabled: bool):
    """A ``threading.Event`` set by the first SIGINT while inside (when
    ``enabled`` and on the main thread); the previous handler is back after it."""
    flag = threading.Event()
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = signal.getsignal(signal.SIGINT)

    def on_interrupt(signum, frame):
        flag.set()
        signal.signal(signal.SIGINT, previous)

    signal.signal(signal.SIGINT, on_interrupt)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def advance(simulator, duration: float, stop: threading.Event, progress: bool,
            finished=lambda: False) -> None:
    """AdvanceTo(duration) in steps of PROGRESS_STEP_S, stopping early once
    ``stop`` is set or ``finished()`` is true; a tqdm bar over simulated seconds
    when ``progress``."""
    from tqdm import tqdm

    t = simulator.get_context().get_time()
    with tqdm(total=duration, disable=not progress, leave=True,
              bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]") as bar:
        while t < duration - 1e-9 and not stop.is_set() and not finished():
            simulator.AdvanceTo(min(t + PROGRESS_STEP_S, duration))
            t = simulator.get_context().get_time()
            bar.n = min(t, duration)
            bar.refresh()


def handover_end(give, simulator, linger_s: float):
    """``finished()`` for ``advance``: true ``linger_s`` after the monitor saw the
    handover complete (never with a negative ``linger_s`` or no monitor)."""
    if linger_s < 0 or give.monitor is None:
        return lambda: False

    def finished() -> bool:
        context = simulator.get_context()
        t_handover = give.monitor.handover_time(context)
        return t_handover is not None and context.get_time() >= t_handover + linger_s - 1e-9
    return finished


def _write_outputs(give, meshcat, record: dict, out_dir: Path) -> None:
    meshcat.StopRecording()
    meshcat.PublishRecording()
    write_text_atomic(out_dir / "replay.html", meshcat.StaticHtml())
    give.close_recorders()
    head, give_video = give.sinks.get("head_rgb"), give.sinks.get("give")
    record["head_video"] = head.record() if head else None
    record["give_video"] = give_video.record() if give_video else None
    if give.scenario.head_camera.enabled:
        give.give_log.save_keypoints(out_dir / "hand.npz")
    write_text_atomic(out_dir / "episode.json", json.dumps(record, indent=2, default=jsonable))


def _flag_unreachable(record: dict, reason: str | None) -> None:
    """The ``unreachable`` flag and its reason; a failed episode with an
    unreachable target fails as ``unreachable`` (printed on the console)."""
    record["unreachable"] = reason
    metrics = record.get("metrics")
    if not metrics or "flags" not in metrics:
        return
    metrics["flags"]["unreachable"] = reason is not None
    if reason is not None and metrics.get("failure"):
        metrics["failure"] = "unreachable"
        print(f"episode failed: unreachable ({reason})", flush=True)


def _recorders(scenario, out_dir: Path):
    """({station port: (period, sink)}, give video sink) for a run folder."""
    from give_drake.diagram.head_video import GiveVideoSink, HeadVideoSink

    if not scenario.head_camera.enabled:
        return {}, None
    rate = scenario.head_camera.rate_hz
    return {"head_rgb": (1.0 / rate, HeadVideoSink(out_dir, rate))}, GiveVideoSink(out_dir, rate)
