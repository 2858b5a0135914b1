"""Mapping between the project's policy types and openpi's observation / action dicts.

Client side: ``openpi_observation`` turns a PolicyObservation into the dict a
policy server expects, ``chunk_from_actions`` turns the server's ``actions``
(H x D) into an ActionChunk, refusing a malformed reply with a one-line reason.
Server side: ``policy_observation`` and ``actions_from_chunk`` are the inverses.
With ``extras`` the observation also carries the GIVE extras (``give/`` keys,
give_extras.py) and the server decodes them into the PolicyObservation.

Images are letterboxed to ``image_size_hw``: scaled by s = min(H/h, W/w) and
centred on black, so the aspect ratio is kept (openpi's clients resize with pad).
A source the station does not have (``left_wrist``: only the right arm has a
camera), or has not rendered yet (the empty image before a camera's first frame),
travels as a black image, as openpi's ALOHA clients send absent cameras.

Action spaces (``OpenpiConfig.action_space``), row k of ``actions`` (due at
``t_obs + k * step``):

* ``joint_absolute``: q_k = a_k[right_arm_columns], the TCP target is FK(q_k);
* ``joint_delta``:    q_k = q_obs + a_k[right_arm_columns] (openpi's delta actions:
  relative to the observed state; the gripper stays absolute);
* ``tcp``:            a_k is an ActionChunk flat row (8, 10 or 13 wide).

The gripper column is an opening width in metres, as in the state.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from give_drake.policy.openpi import give_extras
from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.observation import PolicyObservation
from planning.action_chunk import FLAT_WIDTHS, GRIPPER_MAX_WIDTH, ActionChunk

STATE_DIM = 14
RIGHT_ARM_STATE = slice(7, 13)
RIGHT_GRIPPER_STATE = 13
GRIPPER_TOLERANCE = 0.005       # m past [0, GRIPPER_MAX_WIDTH] before a reply is refused
TCP_REACH = 2.0                 # m from the base: anything further is not a TCP target


class MalformedActions(ValueError):
    """A reply whose actions cannot be executed (one-line reason)."""


def letterbox(image: np.ndarray, size_hw) -> np.ndarray:
    """HWC uint8 image scaled to fit ``size_hw`` with its aspect kept, centred on black."""
    height, width = int(size_hw[0]), int(size_hw[1])
    h, w = image.shape[:2]
    if (h, w) == (height, width):
        return np.ascontiguousarray(image, dtype=np.uint8)
    scale = min(height / h, width / w)
    new_h, new_w = max(1, round(h * scale)), max(1, round(w * scale))
    resized = cv2.resize(np.ascontiguousarray(image), (new_w, new_h), interpolation=cv2.INTER_AREA)
    out = np.zeros((height, width, 3), dtype=np.uint8)
    top, left = (height - new_h) // 2, (width - new_w) // 2
    out[top:top + new_h, left:left + new_w] = resized
    return out


def _source_images(obs) -> dict:
    return {"head": obs.augmented_image, "right_wrist": obs.wrist_image, "left_wrist": None}


def openpi_observation(obs, config: OpenpiConfig, extras: bool = False) -> dict:
    """PolicyObservation -> openpi observation dict (images uint8, state float32);
    with ``extras`` also the GIVE fields that are present (``give/`` keys)."""
    if obs.robot_state is None:
        raise ValueError("the openpi backend needs the 14-d robot_state input connected")
    height, width = config.image_size_hw
    sources = _source_images(obs)
    images = {}
    for key, source in config.image_sources().items():
        image = sources[source]
        image = (np.zeros((height, width, 3), np.uint8) if image is None or image.size == 0
                 else letterbox(image[:, :, :3], config.image_size_hw))
        if config.image_layout == "CHW":
            image = np.ascontiguousarray(image.transpose(2, 0, 1))
        images[key] = image
    message = {config.images_key: images} if config.images_key else dict(images)
    message[config.state_key] = np.asarray(obs.robot_state, dtype=np.float32)
    message[config.prompt_key] = str(obs.instruction)
    if config.time_key:
        message[config.time_key] = float(obs.time)
    if extras:
        message.update(give_extras.give_extras(obs))
    return message


def chunk_from_actions(reply, obs, config: OpenpiConfig, arm, step: float) -> ActionChunk:
    """The reply's ``actions`` -> ActionChunk due from ``obs.time``; MalformedActions if unusable.

    ``arm`` is a planning.robot_model.ArmModel (FK and joint limits).
    """
    actions = _reply_actions(reply, config)
    if config.action_space == "tcp":
        return _tcp_chunk(actions, obs.time, step)
    q = actions[:, config.right_arm_columns].astype(float)
    if config.action_space == "joint_delta":
        q = q + np.asarray(obs.arm_q, dtype=float)
    _check_joint_range(q, arm, config.joint_limit_tolerance)
    gripper = _checked_gripper(actions[:, config.right_gripper_column])
    q = np.clip(q, arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
    poses = [arm.tcp_pose(qk) for qk in q]
    return ActionChunk(float(obs.time), float(step), np.array([p.translation for p in poses]),
                       np.array([p.rotation for p in poses]), gripper).validate()


def _reply_actions(reply, config: OpenpiConfig) -> np.ndarray:
    if not isinstance(reply, dict):
        raise MalformedActions(f"reply is a {type(reply).__name__}, not a dict")
    if config.actions_key not in reply:
        raise MalformedActions(f"reply has no '{config.actions_key}' (keys: {sorted(map(str, reply))})")
    actions = reply[config.actions_key]
    if not isinstance(actions, np.ndarray) or actions.dtype.kind not in "fiu":
        raise MalformedActions(f"'{config.actions_key}' is not a numeric array "
                               f"({type(actions).__name__})")
    if config.action_space == "tcp":
        widths = sorted(FLAT_WIDTHS.values())
        if actions.ndim != 2 or actions.shape[1] not in widths or actions.shape[0] == 0:
            raise MalformedActions(f"actions have shape {actions.shape}, "
                                   f"expected (H, {'|'.join(map(str, widths))})")
    elif actions.ndim != 2 or actions.shape[1] != config.action_dim or actions.shape[0] == 0:
        raise MalformedActions(f"actions have shape {actions.shape}, expected (H, {config.action_dim})")
    bad = np.argwhere(~np.isfinite(actions))
    if bad.size:
        raise MalformedActions(f"actions have a NaN/inf value at row {bad[0, 0]}, column {bad[0, 1]}")
    return actions


def _check_joint_range(q: np.ndarray, arm, tolerance: float) -> None:
    low = arm.model.lowerPositionLimit - tolerance
    high = arm.model.upperPositionLimit + tolerance
    bad = np.argwhere((q < low) | (q > high))
    if bad.size:
        k, j = bad[0]
        raise MalformedActions(
            f"action row {k}: {arm.joint_names[j]} target {q[k, j]:.3f} rad is outside "
            f"[{arm.model.lowerPositionLimit[j]:.3f}, {arm.model.upperPositionLimit[j]:.3f}] rad")


def _checked_gripper(width: np.ndarray) -> np.ndarray:
    bad = np.flatnonzero((width < -GRIPPER_TOLERANCE) | (width > GRIPPER_MAX_WIDTH + GRIPPER_TOLERANCE))
    if bad.size:
        k = int(bad[0])
        raise MalformedActions(f"action row {k}: gripper width {width[k]:.4f} m is outside "
                               f"[0, {GRIPPER_MAX_WIDTH}] m")
    return np.clip(width.astype(float), 0.0, GRIPPER_MAX_WIDTH)


def _tcp_chunk(actions: np.ndarray, t: float, step: float) -> ActionChunk:
    far = np.flatnonzero(np.linalg.norm(actions[:, :3], axis=1) > TCP_REACH)
    if far.size:
        raise MalformedActions(f"action row {far[0]}: TCP position {actions[far[0], :3].round(3).tolist()} "
                               f"is more than {TCP_REACH} m from the base")
    _checked_gripper(actions[:, -1])
    try:
        return ActionChunk.from_array(actions, t, step)
    except ValueError as e:
        raise MalformedActions(f"actions are not TCP poses: {e}") from None


# --- server side ---------------------------------------------------------------


def policy_observation(message: dict, config: OpenpiConfig, clock_start: float):
    """openpi observation dict -> PolicyObservation (no privileged fields), with the
    GIVE extras the message carries (give_extras.MalformedExtras when one is bad).

    Time: the message's ``time_key`` when present, else wall seconds since
    ``clock_start`` (a client that is not give_drake sends no simulation time).
    """
    if not isinstance(message, dict):
        raise ValueError(f"observation is a {type(message).__name__}, not a dict")
    state = np.asarray(message.get(config.state_key, np.zeros(0)), dtype=float).reshape(-1)
    if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)):
        raise ValueError(f"observation '{config.state_key}' must be {STATE_DIM} finite numbers, "
                         f"got shape {state.shape}")
    images = message.get(config.images_key, {}) if config.images_key else message
    by_source = {source: _hwc(images.get(key), config.image_layout)
                 for key, source in config.image_sources().items()}
    t = message.get(config.time_key) if config.time_key else None
    return PolicyObservation(
        time=float(t) if t is not None else time.monotonic() - clock_start,
        arm_q=state[RIGHT_ARM_STATE].copy(), arm_v=np.zeros(6), robot_state=state,
        augmented_image=by_source.get("head"), wrist_image=by_source.get("right_wrist"),
        instruction=str(message.get(config.prompt_key, "")),
        **give_extras.observation_fields(message))


def _hwc(image, layout: str):
    if image is None:
        return None
    image = np.asarray(image)
    if image.ndim != 3 or image.dtype != np.uint8:
        raise ValueError(f"images must be uint8 with 3 dimensions, got {image.dtype} {image.shape}")
    return np.ascontiguousarray(image.transpose(1, 2, 0)) if layout == "CHW" else image


def actions_from_chunk(chunk: ActionChunk, state: np.ndarray, config: OpenpiConfig, ik,
                       horizon: int = 0) -> np.ndarray:
    """ActionChunk -> (H, D) float32 actions in ``config.action_space``.

    Joint spaces solve IK for every waypoint (``ik``: planning.ik.IkSolver), warm
    started from the observed right arm; a waypoint without a solution repeats the
    last solved one.  Columns the chunk does not drive (left arm, left gripper,
    chassis) hold the observed state (zero for deltas and the chassis) when the
    action is at least 14 wide: its first 14 columns follow the state layout, as in
    the R1-Lite convention; narrower actions carry only the right arm and gripper.
    An empty (hold) chunk becomes one row that holds the observed state.
    """
    state = np.asarray(state, dtype=float).reshape(STATE_DIM)
    q_now = state[RIGHT_ARM_STATE]
    if chunk.is_empty:
        positions = rotations = None
        gripper = np.array([state[RIGHT_GRIPPER_STATE]])
    else:
        positions, rotations, gripper = chunk.tcp_positions, chunk.tcp_rotations, chunk.gripper
    if horizon and not chunk.is_empty:
        positions, rotations, gripper = positions[:horizon], rotations[:horizon], gripper[:horizon]
    if config.action_space == "tcp":
        if chunk.is_empty:
            pose = ik.arm.tcp_pose(q_now)
            positions, rotations = pose.translation[None], pose.rotation[None]
        flat = ActionChunk(0.0, 1.0, positions, rotations, gripper).to_array("rot6d")
        return flat.astype(np.float32)
    q = np.tile(q_now, (len(gripper), 1)) if chunk.is_empty else ik.solve_chunk(positions, rotations, q_now).q
    rows = np.zeros((len(gripper), config.action_dim))
    follows_state = config.action_dim >= STATE_DIM and config.action_space == "joint_absolute"
    if follows_state:
        rows[:, :STATE_DIM] = state
    elif config.action_dim >= STATE_DIM:             # deltas: no motion, grippers absolute
        rows[:, [6, RIGHT_GRIPPER_STATE]] = state[[6, RIGHT_GRIPPER_STATE]]
    rows[:, config.right_arm_columns] = q - (q_now if config.action_space == "joint_delta" else 0.0)
    rows[:, config.right_gripper_column] = gripper
    return rows.astype(np.float32)
