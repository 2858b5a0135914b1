"""Collect expert demonstrations as a LeRobot v2.1 dataset (the format openpi fine-tunes on).

The command is ``python -m give_drake.collect`` (``give_drake/collect.py``).

Attempt ``i`` is the trial ``conditions[perm_r[i mod n]]`` (round r = i div n,
``perm_r`` a permutation drawn from ``--seed`` and r) with the seed
``evaluation.suite.trial_seed(--seed, "collect", i)``; the conditions are the cross
product of settings x participants x locations x objects (default settings 1
and 2, seen participant), those of a suite file's blocks (``--suite``; trial
counts there are ignored), or one scenario file with only the seed varying
(``--scenario``).  Attempts run in ``K`` spawned processes and are committed in
attempt order, so the dataset does not depend on ``K``.  Only episodes whose
expert reached Handover (EpisodeMonitor) are kept unless ``--keep-all``; the
run stops when N episodes are kept or ``--max-attempts`` were tried (exit 1).
Rerunning the command resumes: kept and rejected attempts are skipped (kept
ones are listed in ``meta/episodes.jsonl``, rejected ones in
``meta/collect.json`` with the options, which must match).

Per frame (at ``--fps``, which also becomes both cameras' rate):

  observation.images.head            raw head RGB (640 x 480)
  observation.images.head_augmented  the diagram's ``augmented_image`` (VGP overlay
                                     from the scenario's perception backend)
  observation.images.wrist_right     right wrist RGB (320 x 240)
  observation.state    14: left arm q (6), left gripper width, right arm q (6),
                       right gripper width (RobotStateDemux ``state14``)
  action               10: right TCP x y z, rot6d (R[:,0], R[:,1]), gripper width:
                       the waypoint of the policy's current chunk due at this frame
                       (an empty chunk -- the expert waiting -- is the hold action:
                       the measured TCP pose and the smoother's gripper command)
  action.joints        7: right arm joint targets and gripper width out of the
                       safety filter (what the PD controllers are told)
  task_index           the phase instruction (``--instruction``):
                       ``phase`` (default): per phase as in the paper's data
                       (appendix): a phase starts on the first frame whose *true*
                       gesture is one of the prompt's ``trigger_gestures`` and
                       differs from the current phase's; its text is the rules
                       SIP backend's reply for that gesture (for pointing, the
                       side of the image where the true target projects),
                       composed with the base instruction; before the first
                       phase the base instruction alone.
                       ``sip``: the diagram's SemanticIntentSystem output, as
                       the policy sees it at run time (after its latency).
  human_phase, expert_stage   int annotations (HumanPhase, ExpertStage; -1 if none)
  hand.keypoints_px    42: the perception backend's 21 keypoints (u0 v0 u1 v1 ...,
                       head-image pixels) as the policy's overlay was drawn from
  hand.confidence      21: their confidences
  hand.present, hand.gesture   int: hand seen (0/1); gesture index in
                       hand_types.GESTURES
  ray.fixed_k_end_px   3: u v valid -- the paper's fixed-K ray end (the
                       scenario's ``vgp.extension_k``)
  ray.adaptive_end_px  3: u v valid -- the depth-adaptive ray end
  (so any variant's head image can be redrawn from the raw frame:
  give_drake/training/flow_data.py)

Per episode: ``task`` (the prompt's base instruction, object-agnostic), both
instruction texts a policy can read as ``instructions`` = {"base": runs, "sip":
runs} (runs are [[first frame, text], ...]; ``sip`` is the diagram's
SemanticIntentSystem output, base + SIP tuple after the SIP latency, as the
policy sees it), and the trial, its key, the monitor's stages, failure and
event times in ``meta/episodes.jsonl``.

Timing of a frame at t_k = k / fps.  The state, body poses and the human's
truth are read at t_k before that instant's discrete updates (the plant state
the cameras render); the images, the chunk and the safety filter's command are
read just after the updates at t_k and the hand-gesture update that follows at
``perception.update_offset`` (so the overlay belongs to this frame's image).
An episode ends ``--tail`` s after the expert is done with a successful
handover, or after ``--duration`` (default the scenario's).

Late starts (``--late-start S`` > 0): attempt i's expert waits
``start_delay`` ~ U(0, S) s (drawn from the trial seed, recorded in the
episode's row) after its decision before the grasp starts, whatever the hand
does meanwhile -- demonstrations of a robot still at home after the pointing
is over, which a learned policy that missed the gesture needs to recover.

Bad options exit 2 with one line naming what is wrong.
"""

from __future__ import annotations

import dataclasses as dc
import itertools
import json
import os
import shutil
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

from give_drake.datasets.lerobot_format import (DatasetFormatError, LeRobotDatasetWriter, EpisodeRecorder,
                                       VideoSettings, read_jsonl, scalar_feature, video_feature,
                                       vector_feature, write_text_atomic)
from give_drake.common.dataset_keys import (HAND_CONFIDENCE, HAND_GESTURE,  # noqa: F401
                                            HAND_KEYPOINTS, HAND_PRESENT, HEAD, HEAD_AUGMENTED,
                                            RAY_ADAPTIVE, RAY_FIXED_K, WRIST)
from give_drake.common.process_pool import SpawnPool
from give_drake.scenario import FRUITS, ScenarioError

ROBOT_TYPE = "r1_lite"
INSTRUCTION_MODES = ("phase", "sip")
STATE_FILE = "meta/collect.json"
STAGING = ".staging"
READ_AFTER_UPDATE_S = 1e-4        # past an instant's events, well before the next step
MAX_CONSECUTIVE_ERRORS = 3        # then the fault is not the episode's: stop


class CollectError(ValueError):
    """Bad options, conditions or output folder; the message is one line."""


# --- what one frame holds ------------------------------------------------------

def state_names() -> list[str]:
    from planning.robot_model import arm_joint_names

    return [*arm_joint_names("left"), "left_gripper_width",
            *arm_joint_names("right"), "right_gripper_width"]


def action_names() -> list[str]:
    return ["tcp_x", "tcp_y", "tcp_z", "rot6d_r00", "rot6d_r10", "rot6d_r20",
            "rot6d_r01", "rot6d_r11", "rot6d_r21", "gripper_width"]


def joint_action_names() -> list[str]:
    from planning.robot_model import arm_joint_names

    return [*arm_joint_names("right"), "right_gripper_width"]


def dataset_features(scenario, fps: float, video: VideoSettings) -> dict:
    head, wrist = scenario.head_camera, scenario.wrist_camera
    return {HEAD: video_feature(head.height, head.width, fps, video),
            HEAD_AUGMENTED: video_feature(head.height, head.width, fps, video),
            WRIST: video_feature(wrist.height, wrist.width, fps, video),
            "observation.state": vector_feature(state_names()),
            "action": vector_feature(action_names()),
            "action.joints": vector_feature(joint_action_names()),
            "human_phase": scalar_feature("int64"),
            "expert_stage": scalar_feature("int64"),
            **hand_features()}


def hand_features() -> dict:
    """The per-frame hand record and both ray ends (module docstring)."""
    from give_drake.common.hand_types import KEYPOINT_NAMES

    return {HAND_KEYPOINTS: vector_feature([f"{n}_{a}" for n in KEYPOINT_NAMES for a in "uv"]),
            HAND_CONFIDENCE: vector_feature(list(KEYPOINT_NAMES)),
            HAND_PRESENT: scalar_feature("int64"), HAND_GESTURE: scalar_feature("int64"),
            RAY_FIXED_K: vector_feature(["u", "v", "valid"]),
            RAY_ADAPTIVE: vector_feature(["u", "v", "valid"])}


def hand_values(obs, fixed_k, adaptive) -> dict:
    """One frame's hand record from a HandObservation and two RayResults."""
    from give_drake.common.hand_types import GESTURES

    def end(ray):
        return [*ray.endpoint_px, 1.0] if ray.valid else [0.0, 0.0, 0.0]
    keypoints = np.nan_to_num(np.asarray(obs.keypoints_px, dtype=float), nan=-1.0)
    return {HAND_KEYPOINTS: keypoints.reshape(-1),
            HAND_CONFIDENCE: np.asarray(obs.confidence, dtype=float),
            HAND_PRESENT: int(bool(obs.hand_present)),
            HAND_GESTURE: GESTURES.index(obs.gesture) if obs.gesture in GESTURES else -1,
            RAY_FIXED_K: end(fixed_k), RAY_ADAPTIVE: end(adaptive)}


def text_runs(texts: list[str]) -> list[list]:
    """Per-frame texts as [[first frame, text], ...] runs."""
    runs = []
    for i, text in enumerate(texts):
        if not runs or runs[-1][1] != text:
            runs.append([i, text])
    return runs


def flat_pose(position, rotation, gripper: float) -> np.ndarray:
    """x y z | R[:,0] R[:,1] | gripper (ActionChunk.to_array's rot6d layout)."""
    r = np.asarray(rotation)
    return np.concatenate([np.asarray(position), r[:, 0], r[:, 1], [gripper]])


def chunk_action(chunk, t: float, hold: np.ndarray) -> np.ndarray:
    """The waypoint of ``chunk`` due at ``t`` (the nearest; clamped to the
    chunk), or ``hold`` when the chunk is empty."""
    if chunk is None or chunk.is_empty:
        return hold
    k = int(np.clip(round((t - chunk.start_time) / chunk.step), 0, chunk.horizon - 1))
    return chunk.to_array("rot6d")[k]


class PhaseInstruction:
    """The per-phase instruction of the ``phase`` mode (module docstring)."""

    def __init__(self, prompt, image_size: tuple[int, int]):
        from give_drake.prompt.sip_parser import compose_instruction

        self._prompt = prompt
        self._image_size = image_size
        self._gesture: str | None = None
        self.text = compose_instruction(prompt.base_instruction, None)

    def update(self, true_gesture: str, target_px) -> str:
        if true_gesture in self._prompt.trigger_gestures and true_gesture != self._gesture:
            from give_drake.prompt.sip_backends import RulesBackend, SipRequest
            from give_drake.prompt.sip_parser import compose_instruction, parse_reply, semantic_tuple

            self._gesture = true_gesture
            request = SipRequest(gesture=true_gesture, image_size=self._image_size,
                                 ray_endpoint_px=tuple(target_px) if target_px is not None
                                 else None)
            semantic = semantic_tuple(parse_reply(RulesBackend().query(request)))
            self.text = compose_instruction(self._prompt.base_instruction, semantic)
        return self.text


# --- one episode (runs in a worker) ----------------------------------------------

class FrameSampler:
    """Reads dataset frames out of a running GIVE diagram (timing in the module docstring)."""

    def __init__(self, give, scenario, instruction_mode: str):
        from give_drake.diagram.builder import head_camera_pose_and_info
        from give_drake.prompt.vgp import CameraIntrinsics
        from planning.robot_model import ArmModel

        self.give = give
        self.diagram = give.diagram
        for port in ("head_rgb", "head_depth", "wrist_rgb", "augmented_image",
                     "hand_observation", "instruction"):
            if not self.diagram.HasOutputPort(port):
                raise CollectError(f"the diagram has no '{port}' output (collect needs both "
                                   "cameras enabled and the visual prompt)")
        if instruction_mode == "sip" and not self.diagram.HasOutputPort("instruction"):
            raise CollectError("--instruction sip: the diagram has no 'instruction' output")
        self.mode = instruction_mode
        self.policy = give.system("policy")
        self.smoother = give.system("chunk_smoother")
        self.safety = give.system("safety_filter")
        self.arm = ArmModel("right")
        X_WC, info = head_camera_pose_and_info(scenario, give.plant)
        self._X_CW = X_WC.inverse()
        self._camera = CameraIntrinsics.from_camera_info(info)
        self._target_body = int(give.plant.GetBodyByName(scenario.target).index())
        self.phase_instruction = PhaseInstruction(scenario.prompt, (info.width(), info.height()))
        self._X_WC = X_WC.GetAsMatrix4()
        self._vgp = scenario.vgp
        self.sip_texts: list[str] = []
        has_perception = self.diagram.HasSubsystemNamed("hand_gesture")
        self.read_delay = (scenario.perception.update_offset if has_perception else 0.0) \
            + READ_AFTER_UPDATE_S

    def _port(self, name: str, context):
        return self.diagram.GetOutputPort(name).Eval(context)

    def _sub(self, system, port: str, context):
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(context))

    def target_px(self, body_poses) -> np.ndarray | None:
        p_C = self._X_CW.multiply(body_poses[self._target_body].translation())
        return self._camera.project(p_C)[0] if p_C[2] > 0 else None

    def before_updates(self, context) -> dict:
        """State and truth at t_k (what the cameras render)."""
        from give_drake.station.human_actor import HumanPhase

        demux = self.give.state_demux
        phase = self._port("human_phase", context)
        gesture = self._port("human_true_gesture", context)
        body_poses = self._port("body_poses", context)
        instruction = self.phase_instruction.update(
            gesture, self.target_px(body_poses) if gesture == "pointing" else None)
        return {"observation.state": self._sub(demux, "state14", context).copy(),
                "arm_q": self._sub(demux, "arm_state", context)[:6].copy(),
                "human_phase": int(HumanPhase(int(phase))), "phase_instruction": instruction}

    def after_updates(self, context, t: float, before: dict) -> tuple[dict, dict, str]:
        """Images, commands and the instruction just after the updates at t_k."""
        images = {HEAD: _rgb(self._port("head_rgb", context)),
                  HEAD_AUGMENTED: _rgb(self._port("augmented_image", context)),
                  WRIST: _rgb(self._port("wrist_rgb", context))}
        pose = self.arm.tcp_pose(before["arm_q"])
        gripper_command = float(self._sub(self.smoother, "gripper_command", context)[0])
        hold = flat_pose(pose.translation, pose.rotation, gripper_command)
        # The expert's intended chunk: with execution noise (DART) the executed one differs.
        chunk = getattr(self.policy.backend, "intended_chunk", None) or self._sub(self.policy, "action_chunk", context)
        joints = np.concatenate([self._sub(self.safety, "arm_desired_state", context)[:6],
                                 self._sub(self.safety, "gripper_desired", context)])
        stage = getattr(self.policy.backend, "stage", None)
        values = {"observation.state": before["observation.state"],
                  "action": chunk_action(chunk, t, hold), "action.joints": joints,
                  "human_phase": before["human_phase"],
                  "expert_stage": -1 if stage is None else int(stage)}
        values.update(self.hand_record(context))
        sip_text = self._port("instruction", context)
        self.sip_texts.append(sip_text)
        instruction = sip_text if self.mode == "sip" else before["phase_instruction"]
        return images, values, instruction

    def hand_record(self, context) -> dict:
        """The hand observation the overlay was drawn from and both rays' ends."""
        from give_drake.prompt.vgp import depth_adaptive_ray, fixed_k_ray

        obs = self._port("hand_observation", context)
        depth = self._port("head_depth", context).data
        return hand_values(obs, fixed_k_ray(obs, self._vgp),
                           depth_adaptive_ray(obs, depth, self._camera, self._vgp, self._X_WC))

    def finished(self, context) -> bool:
        """Handover reached and (for the expert) its plan done."""
        from give_drake.policy.expert import ExpertStage

        stage = getattr(self.policy.backend, "stage", None)
        if stage is not None and stage != ExpertStage.DONE:
            return False
        monitor = self.give.monitor
        return bool(monitor.GetOutputPort("metrics").Eval(
            monitor.GetMyContextFromRoot(context)).handover)


def _rgb(image) -> np.ndarray:
    return np.ascontiguousarray(image.data[:, :, :3])


def episode_scenario(job: dict):
    """The trial's Scenario with the collection's duration, frame rate and perception."""
    from give_drake.diagram.episode import TrialSpec, trial_scenario

    scenario = trial_scenario(TrialSpec(**job["trial"]))
    if job["duration"] > 0:
        scenario.duration = job["duration"]
    fps = job["fps"]
    scenario.head_camera.rate_hz = scenario.wrist_camera.rate_hz = fps
    scenario.wrist_camera.only_when_consumed = False      # the dataset records it
    scenario.head_camera.depth_on_demand = False          # and the depth of every frame
    scenario.perception.update_period = 1.0 / fps
    if job["perception"]:
        scenario.perception.backend = job["perception"]
    if job.get("execution_noise"):
        scenario.expert.execution_noise.std = job["execution_noise"]
    if job.get("start_delay"):                            # else the scenario's own
        scenario.expert.start_delay = job["start_delay"]
    return scenario


def record_episode(job: dict) -> dict:
    """Worker entry point: simulate one attempt into ``job['staging']``; returns
    its summary (``kept`` false: the staging folder is gone)."""
    start = time.perf_counter()
    try:
        return _record_episode(job, start)
    except Exception as e:  # noqa: BLE001 -- one failed episode must not end the collection
        shutil.rmtree(job["staging"], ignore_errors=True)
        return {"attempt": job["attempt"], "trial_key": job["trial_key"], "kept": False,
                "failure": f"error: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
                "length": 0, "wall_s": time.perf_counter() - start, "sim_s": 0.0}


def _record_episode(job: dict, start: float) -> dict:
    from pydrake.systems.analysis import Simulator

    from give_drake.diagram.builder import MakeGiveDiagram

    scenario = episode_scenario(job)
    fps = job["fps"]
    give = MakeGiveDiagram(scenario)
    sampler = FrameSampler(give, scenario, job["instruction"])
    if sampler.read_delay >= 1.0 / fps:
        raise CollectError(f"--fps {fps}: frames are closer than the perception update offset")
    simulator = Simulator(give.diagram)
    simulator.set_target_realtime_rate(0.0)
    simulator.Initialize()
    context = simulator.get_context()
    recorder = EpisodeRecorder(job["staging"], job["features"], fps, VideoSettings(**job["video"]))
    try:
        sim_end = _run_frames(simulator, context, sampler, recorder, scenario, job)
        metrics = give.episode_results(context).get("metrics", {})
        success = bool(metrics.get("stages", {}).get("handover"))
        summary = {"attempt": job["attempt"], "trial_key": job["trial_key"],
                   "success": success, "failure": metrics.get("failure"),
                   "stages": metrics.get("stages"), "kept": success or job["keep_all"],
                   "length": recorder.length, "sim_s": sim_end}
        if not summary["kept"]:
            recorder.abort()
        else:
            extra = {"attempt": job["attempt"], "trial_key": job["trial_key"],
                     "trial": job["trial"], "task": _episode_task(scenario),
                     "instructions": {"base": [[0, _episode_task(scenario)]],
                                      "sip": text_runs(sampler.sip_texts)},
                     "success": success, "failure": summary["failure"],
                     "stages": summary["stages"], "events": metrics.get("events")}
            if job.get("start_delay"):
                extra["start_delay"] = job["start_delay"]
            recorder.finish(extra)
    except BaseException:
        recorder.abort()
        raise
    summary["wall_s"] = time.perf_counter() - start
    return summary


def _episode_task(scenario) -> str:
    from give_drake.prompt.sip_parser import compose_instruction

    return compose_instruction(scenario.prompt.base_instruction, None)


def _run_frames(simulator, context, sampler, recorder, scenario, job) -> float:
    """Advance frame by frame, recording; returns the simulated end time."""
    fps = job["fps"]
    frames = int(round(scenario.duration * fps))
    end_frame = frames
    for k in range(frames):
        t = k / fps
        simulator.AdvanceTo(t)
        before = sampler.before_updates(context)
        simulator.AdvanceTo(t + sampler.read_delay)
        images, values, instruction = sampler.after_updates(context, t, before)
        recorder.add_frame(images, values, instruction)
        if end_frame == frames and job["tail"] >= 0 and sampler.finished(context):
            end_frame = k + int(round(job["tail"] * fps))
        if k >= end_frame:
            break
    return context.get_time()


# --- the attempt sequence ----------------------------------------------------------

def block_conditions(block) -> list[dict]:
    """TrialSpec fields (all but the seed) of every cell of a suite block."""
    from give_drake.evaluation.suite import block_overrides, diagonal_cells

    cells = diagonal_cells(block.locations, block.objects)
    return [{"setting": s, "participant": p, "location": loc, "target": obj,
             "far_hand": block.far_hand, "scenario_file": block.scenario_file,
             "overrides": block_overrides(block, p)}
            for s, p in itertools.product(block.settings, block.participants)
            for loc, obj in cells]


def default_conditions() -> list[dict]:
    from give_drake.evaluation.suite import SuiteBlock

    return block_conditions(SuiteBlock(name="collect", settings=[1, 2], participants=["seen"],
                                       objects=list(FRUITS), trials=1))


def load_conditions(scenario: Path | None, suite: Path | None) -> list[dict]:
    from give_drake.evaluation.suite import EvaluateError, load_suite, scenario_as_suite

    try:
        if suite is not None:
            blocks = [b for b in load_suite(suite).blocks if not b.optional]
        elif scenario is not None:
            blocks = scenario_as_suite(scenario, 1).blocks
        else:
            return default_conditions()
    except EvaluateError as e:
        raise CollectError(str(e)) from None
    conditions = []
    for block in blocks:
        conditions += [c for c in block_conditions(block) if c not in conditions]
    return conditions


def attempt_trial(conditions: list[dict], seed: int, attempt: int) -> dict:
    """TrialSpec fields of attempt ``attempt`` (formula in the module docstring)."""
    from give_drake.evaluation.suite import trial_seed

    n = len(conditions)
    rng = np.random.default_rng([seed & 0xFFFFFFFF, attempt // n])
    cell = conditions[int(rng.permutation(n)[attempt % n])]
    return {**cell, "policy": "expert", "seed": trial_seed(seed, "collect", attempt)}


# --- options and the output folder ---------------------------------------------------

@dc.dataclass
class CollectOptions:
    episodes: int
    out: Path
    seed: int = 0
    scenario: Path | None = None
    suite: Path | None = None
    workers: int = 1
    fps: float = 10.0
    duration: float = 0.0                 # 0 = the scenario's
    tail: float = 1.0                     # < 0: always the whole duration
    keep_all: bool = False
    max_attempts: int = 0                 # 0 = max(2 N, N + 10)
    instruction: str = "phase"
    perception: str = ""                  # "" = the scenario's backend
    execution_noise: float = 0.0          # m: DART noise on the expert's executed TCP (execution_noise.py)
    late_start: float = 0.0               # s: the expert's start_delay ~ U(0, late_start) per attempt
    quiet: bool = False                   # no progress bar

    @property
    def attempt_limit(self) -> int:
        return self.max_attempts or max(2 * self.episodes, self.episodes + 10)

    def recorded_config(self, conditions: list[dict]) -> dict:
        """What must not change when a collection is resumed."""
        return {"seed": self.seed, "fps": self.fps, "duration": self.duration, "tail": self.tail,
                "keep_all": self.keep_all, "instruction": self.instruction,
                "perception": self.perception, "video": dc.asdict(VideoSettings()),
                "conditions": conditions} | (
                    {"execution_noise": self.execution_noise} if self.execution_noise else {}) | (
                    {"late_start": self.late_start} if self.late_start else {})


def check_options(opts: CollectOptions) -> None:
    if opts.episodes < 1:
        raise CollectError(f"--episodes must be >= 1, got {opts.episodes}")
    if opts.workers < 1:
        raise CollectError(f"--workers must be >= 1, got {opts.workers}")
    if not (np.isfinite(opts.execution_noise) and 0.0 <= opts.execution_noise <= 0.05):
        raise CollectError(f"--execution-noise must be in [0, 0.05] m, got {opts.execution_noise}")
    if not (np.isfinite(opts.late_start) and 0.0 <= opts.late_start <= 30.0):
        raise CollectError(f"--late-start must be in [0, 30] s, got {opts.late_start}")
    if not (np.isfinite(opts.fps) and opts.fps > 0):
        raise CollectError(f"--fps must be a positive number, got {opts.fps}")
    if not np.isfinite(opts.duration) or opts.duration < 0:
        raise CollectError(f"--duration must be >= 0 seconds (0: the scenario's), "
                           f"got {opts.duration}")
    if not np.isfinite(opts.tail):
        raise CollectError(f"--tail must be a number of seconds, got {opts.tail}")
    if opts.max_attempts and opts.max_attempts < opts.episodes:
        raise CollectError(f"--max-attempts {opts.max_attempts} is below --episodes "
                           f"{opts.episodes}")
    if opts.instruction not in INSTRUCTION_MODES:
        raise CollectError(f"--instruction must be one of {', '.join(INSTRUCTION_MODES)}, "
                           f"got '{opts.instruction}'")
    for flag, path in (("--scenario", opts.scenario), ("--suite", opts.suite)):
        if path is not None and not Path(path).is_file():
            raise CollectError(f"{flag}: no such file: {path}")
    if opts.out.exists() and not opts.out.is_dir():
        raise CollectError(f"--out {opts.out} exists and is not a folder")


def check_scenarios(conditions: list[dict], opts: CollectOptions):
    """Build each distinct scenario once (names, files, frame rate); returns the
    first one, which sizes the cameras."""
    from give_drake.perception.config import BACKENDS
    from give_drake.scenario.participants import load_participants
    from give_drake.common.paths import DIAGRAMS_DIR

    if opts.perception and opts.perception not in BACKENDS:
        raise CollectError(f"--perception must be one of {', '.join(BACKENDS)}, "
                           f"got '{opts.perception}'")
    first, sizes = None, set()
    seen = set()
    for condition in conditions:
        key = (condition["setting"], condition["scenario_file"], condition["participant"],
               *condition["overrides"])
        if key in seen:
            continue
        seen.add(key)
        job = {"trial": {**condition, "seed": 0}, "duration": opts.duration, "fps": opts.fps,
               "perception": opts.perception}
        try:
            scenario = episode_scenario(job)
        except ScenarioError as e:
            raise CollectError(str(e)) from None
        known = load_participants(DIAGRAMS_DIR / scenario.human.participants_file)
        if condition["participant"] not in known:
            raise CollectError(f"unknown participant '{condition['participant']}' "
                               f"(known: {', '.join(known)})")
        steps = 1.0 / (opts.fps * scenario.time_step)
        if abs(steps - round(steps)) > 1e-6:
            raise CollectError(f"--fps {opts.fps}: the frame period must be a multiple of the "
                               f"plant time step {scenario.time_step} s")
        if scenario.duration * opts.fps < 1:
            raise CollectError(f"--duration {scenario.duration} s is shorter than one frame")
        sizes.add((scenario.head_camera.width, scenario.head_camera.height,
                   scenario.wrist_camera.width, scenario.wrist_camera.height))
        first = first or scenario
    if len(sizes) > 1:
        raise CollectError("the conditions' scenarios have different camera sizes")
    return first


class CollectState:
    """``meta/collect.json``: the options that made the dataset and the rejected
    attempts (kept ones are in ``meta/episodes.jsonl``)."""

    def __init__(self, root: Path, config: dict):
        self.path = root / STATE_FILE
        self.config = config
        self.rejected: list[dict] = []
        if self.path.exists():
            self._load(root)
        elif root.exists() and any(p.name != STAGING for p in root.iterdir()):
            raise CollectError(f"--out {root} is not empty and holds no collection "
                               f"({STATE_FILE} missing); choose another folder")

    def _load(self, root: Path) -> None:
        try:
            data = json.loads(self.path.read_text())
        except ValueError:
            raise CollectError(f"{self.path}: not valid JSON") from None
        recorded = data.get("config", {})
        for key, value in self.config.items():
            if recorded.get(key) != value:
                shown = value if key != "conditions" else "these conditions"
                raise CollectError(f"--out {root} was collected with {key} = "
                                   f"{recorded.get(key) if key != 'conditions' else 'others'}, "
                                   f"not {shown}; use the same options or another --out")
        self.rejected = data.get("rejected", [])

    def reject(self, summary: dict) -> None:
        self.rejected.append({k: summary.get(k) for k in ("attempt", "trial_key", "failure")})
        self.save()

    def save(self) -> None:
        write_text_atomic(self.path, json.dumps({"config": self.config,
                                                 "rejected": self.rejected}, indent=2))


# --- running attempts ----------------------------------------------------------------

class InProcessRunner:
    """Runs attempts one at a time in this process (``--workers 1``)."""

    def __init__(self):
        self._queue: deque = deque()

    def submit(self, job: dict) -> None:
        self._queue.append(job)

    def next_done(self) -> dict:
        return record_episode(self._queue.popleft())

    def close(self) -> None:
        self._queue.clear()


class PoolRunner:
    """Runs attempts in spawned worker processes (``give_drake.common.process_pool``)."""

    def __init__(self, workers: int):
        self._pool = SpawnPool(workers)

    def submit(self, job: dict) -> None:
        self._pool.submit(record_episode, job, job)

    def next_done(self) -> dict:
        job, summary, error = self._pool.next_done()
        if error is not None:            # the worker process itself died
            shutil.rmtree(job["staging"], ignore_errors=True)
            return {"attempt": job["attempt"], "trial_key": job["trial_key"], "kept": False,
                    "failure": f"error: {type(error).__name__}: {error}", "length": 0,
                    "wall_s": 0.0, "sim_s": 0.0}
        return summary

    def close(self) -> None:
        self._pool.close()


@dc.dataclass
class CollectResult:
    kept: int                       # episodes in the dataset
    attempts: int                   # attempts resolved in this run
    rejected: int                   # of them, not kept (failed or errored)
    errors: int
    frames: int                     # frames recorded in this run
    wall_s: float
    complete: bool
    first_error: str = ""
    consecutive_errors: int = 0


def collect(opts: CollectOptions, progress: bool = True) -> CollectResult:
    """Run the collection (resuming what ``opts.out`` already holds)."""
    check_options(opts)
    conditions = load_conditions(opts.scenario, opts.suite)
    first = check_scenarios(conditions, opts)
    state = CollectState(opts.out, opts.recorded_config(conditions))
    features = dataset_features(first, opts.fps, VideoSettings())
    try:
        writer = LeRobotDatasetWriter(opts.out, features, opts.fps, ROBOT_TYPE)
    except DatasetFormatError as e:
        raise CollectError(str(e)) from None
    state.save()
    staging = opts.out / STAGING
    shutil.rmtree(staging, ignore_errors=True)      # an interrupted run's half episodes
    resolved = {e["attempt"] for e in writer.episodes} | {r["attempt"] for r in state.rejected}
    todo = (i for i in range(opts.attempt_limit) if i not in resolved)
    runner = InProcessRunner() if opts.workers == 1 else PoolRunner(opts.workers)
    bar = _progress_bar(opts.episodes, len(writer.episodes), progress)
    start = time.perf_counter()
    result = CollectResult(len(writer.episodes), 0, 0, 0, 0, 0.0, False)
    order: deque = deque()              # attempts in flight or finished, in attempt order
    finished: dict[int, dict] = {}
    try:
        while len(writer.episodes) < opts.episodes:
            waiting_kept = sum(1 for s in finished.values() if s["kept"])
            while (len(writer.episodes) + len(order) - len(finished) + waiting_kept
                   < opts.episodes and len(order) - len(finished) < opts.workers):
                attempt = next(todo, None)
                if attempt is None:
                    break
                runner.submit(_job(opts, conditions, features, attempt, staging))
                order.append(attempt)
            if len(order) == len(finished):
                break                     # the attempt limit is reached
            summary = runner.next_done()
            finished[summary["attempt"]] = summary
            while order and order[0] in finished and len(writer.episodes) < opts.episodes:
                _commit(finished.pop(order.popleft()), writer, state, result, staging)
                bar.update(result.kept - bar.n)
                bar.set_postfix(attempts=result.attempts, rejected=result.rejected)
            if result.consecutive_errors >= MAX_CONSECUTIVE_ERRORS:
                raise CollectError(f"{result.consecutive_errors} attempts in a row failed; "
                                   f"first: {result.first_error}")
    finally:
        runner.close()
        bar.close()
        shutil.rmtree(staging, ignore_errors=True)
    result.kept = len(writer.episodes)
    result.complete = result.kept >= opts.episodes
    result.wall_s = time.perf_counter() - start
    return result


def _job(opts: CollectOptions, conditions, features, attempt: int, staging: Path) -> dict:
    from give_drake.diagram.episode import TrialSpec

    trial = attempt_trial(conditions, opts.seed, attempt)
    return {"attempt": attempt, "trial": trial, "trial_key": TrialSpec(**trial).key(),
            "duration": opts.duration, "fps": opts.fps, "tail": opts.tail,
            "keep_all": opts.keep_all, "instruction": opts.instruction,
            "perception": opts.perception, "execution_noise": opts.execution_noise, "features": features,
            "start_delay": late_start_delay(opts.late_start, trial["seed"]),
            "video": dc.asdict(VideoSettings()), "staging": str(staging / f"attempt_{attempt:06d}")}


def late_start_delay(late_start: float, trial_seed: int) -> float:
    """The expert's start delay of one attempt: U(0, ``late_start``) s from its seed."""
    if late_start <= 0:
        return 0.0
    rng = np.random.default_rng([int(trial_seed) & 0xFFFFFFFF, 0x1A7E])
    return round(float(rng.uniform(0.0, late_start)), 3)


def _commit(summary: dict, writer, state: CollectState, result: CollectResult,
            staging: Path) -> None:
    result.attempts += 1
    is_error = str(summary.get("failure") or "").startswith("error:")
    result.consecutive_errors = result.consecutive_errors + 1 if is_error else 0
    if is_error:
        result.errors += 1
        result.first_error = result.first_error or f"{summary['trial_key']}: {summary['failure']}"
    if summary["kept"]:
        writer.add_episode(staging / f"attempt_{summary['attempt']:06d}")
        result.frames += summary["length"]
    else:
        result.rejected += 1
        state.reject(summary)
    result.kept = len(writer.episodes)


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="episode", desc="collect",
                disable=not enabled, dynamic_ncols=True)


def dataset_size_mb(root: Path) -> float:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6
