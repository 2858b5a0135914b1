"""GIVE extras: what the ``grounded`` backend reads, carried beside openpi's convention.

openpi's R1-Lite convention carries the (augmented, letterboxed) head image, the
wrist images, the state and the prompt.  A backend that grounds the instruction
itself also reads GIVE's intermediate outputs; they travel as optional top-level
keys with the prefix ``give/`` (a real openpi server neither asks for nor reads
them):

============================  =======================================================
key                           value
============================  =======================================================
``give/head_rgb``             (H, W, 3) uint8, the raw head image at its own size
``give/head_depth``           (H, W) float32, metres (Drake's ImageDepth32F as is)
``give/head_camera_pose``     (4, 4) float64, X_WC
``give/hand``                 map: ``hand_present`` bool, ``keypoints_px`` (21, 2),
                              ``confidence`` (21,), ``gesture`` str,
                              ``gesture_confidence`` float, ``time`` float, and when
                              lifted ``keypoints_camera`` / ``keypoints_world`` (21, 3)
                              (float64 arrays)
``give/ray_end_px``           (2,) float64, (u, v) of the drawn ray's end
``give/ray_hit_W``            (3,) float64, the depth-adaptive ray's hit, world frame
============================  =======================================================

A field the station does not have (no camera, no ray drawn) is omitted, and the
server leaves it None.  Depth travels as float32 metres, not a compact uint16 of
millimetres: it is lossless (the grounded policy decides on exactly what it would
see in-process, and a depth beyond range stays +inf instead of a sentinel), and
its 1.2 MB at 640 x 480 costs a few ms on loopback (BENCHMARKS.md).

The server's metadata says what the client must agree with: ``give_extras: true``
when its backend reads these keys, and ``give_scenario`` (``shared_scenario``),
the scenario fields that backend depends on (head camera intrinsics, table, VGP
mode, prompt backend, waypoint step); ``scenario_mismatch`` names the first field
that differs.
"""

from __future__ import annotations

import math

import numpy as np

from give_drake.common.hand_types import GESTURES, NUM_KEYPOINTS, HandObservation

PREFIX = "give/"
KEYS = tuple(PREFIX + k for k in ("head_rgb", "head_depth", "head_camera_pose", "hand",
                                  "ray_end_px", "ray_hit_W"))
HAND_ARRAYS = {"keypoints_px": (NUM_KEYPOINTS, 2), "confidence": (NUM_KEYPOINTS,),
               "keypoints_camera": (NUM_KEYPOINTS, 3), "keypoints_world": (NUM_KEYPOINTS, 3)}
HAND_OPTIONAL = ("keypoints_camera", "keypoints_world")
VECTORS = {"head_camera_pose": (4, 4), "ray_end_px": (2,), "ray_hit_W": (3,)}
SCENARIO_TOLERANCE = 1e-9


class MalformedExtras(ValueError):
    """A ``give/`` key of an observation that cannot be decoded (one-line reason)."""


# --- client side -----------------------------------------------------------------


def give_extras(obs) -> dict:
    """The GIVE fields of a PolicyObservation that are present, under ``give/`` keys."""
    extras = {}
    if obs.head_rgb is not None:
        extras[PREFIX + "head_rgb"] = np.ascontiguousarray(obs.head_rgb[:, :, :3], dtype=np.uint8)
    if obs.head_depth is not None:
        extras[PREFIX + "head_depth"] = np.ascontiguousarray(obs.head_depth, dtype=np.float32)
    for name in VECTORS:
        value = getattr(obs, name)
        if value is not None:
            extras[PREFIX + name] = np.asarray(value, dtype=np.float64)
    if obs.hand is not None:
        extras[PREFIX + "hand"] = hand_message(obs.hand)
    return extras


def hand_message(hand: HandObservation) -> dict:
    """HandObservation -> a map of plain values and float64 arrays (lifted keypoints if any)."""
    message = {"hand_present": bool(hand.hand_present), "gesture": str(hand.gesture),
               "gesture_confidence": float(hand.gesture_confidence), "time": float(hand.time)}
    for name in HAND_ARRAYS:
        value = getattr(hand, name)
        if value is not None:
            message[name] = np.asarray(value, dtype=np.float64)
    return message


def wants_extras(mode: str, metadata: dict | None) -> bool:
    """Whether to send the extras: ``always``, ``never``, or (``auto``) when the server asks."""
    if mode == "auto":
        return bool((metadata or {}).get("give_extras", False))
    return mode == "always"


# --- server side -----------------------------------------------------------------


def observation_fields(message: dict) -> dict:
    """The ``give/`` keys of an observation -> PolicyObservation keyword arguments.

    Raises MalformedExtras naming the key and what is wrong with it.
    """
    unknown = sorted(k for k in message if isinstance(k, str) and k.startswith(PREFIX)
                     and k not in KEYS)
    if unknown:
        raise MalformedExtras(f"observation has unknown GIVE extras {unknown} "
                              f"(known: {', '.join(KEYS)})")
    fields = {}
    if PREFIX + "head_rgb" in message:
        fields["head_rgb"] = _image(message[PREFIX + "head_rgb"])
    if PREFIX + "head_depth" in message:
        fields["head_depth"] = _depth(message[PREFIX + "head_depth"], fields.get("head_rgb"))
    for name, shape in VECTORS.items():
        if PREFIX + name in message:
            fields[name] = _finite_array(message[PREFIX + name], shape, PREFIX + name)
    if PREFIX + "hand" in message:
        fields["hand"] = hand_observation(message[PREFIX + "hand"])
    return fields


def _image(value) -> np.ndarray:
    if not (isinstance(value, np.ndarray) and value.dtype == np.uint8 and value.ndim == 3
            and value.shape[2] == 3):
        raise MalformedExtras(f"observation '{PREFIX}head_rgb' must be an (H, W, 3) uint8 image, "
                              f"got {_describe(value)}")
    return value


def _depth(value, rgb) -> np.ndarray:
    if not (isinstance(value, np.ndarray) and value.dtype.kind == "f" and value.ndim == 2):
        raise MalformedExtras(f"observation '{PREFIX}head_depth' must be an (H, W) float image "
                              f"in metres, got {_describe(value)}")
    if rgb is not None and value.shape != rgb.shape[:2]:
        raise MalformedExtras(f"observation '{PREFIX}head_depth' is {value.shape[0]} x "
                              f"{value.shape[1]} but '{PREFIX}head_rgb' is {rgb.shape[0]} x "
                              f"{rgb.shape[1]}")
    return value.astype(np.float32, copy=False)


def _finite_array(value, shape: tuple, key: str) -> np.ndarray:
    if not (isinstance(value, np.ndarray) and value.dtype.kind in "fiu" and value.shape == shape
            and np.all(np.isfinite(value))):
        raise MalformedExtras(f"observation '{key}' must be {shape} finite numbers, "
                              f"got {_describe(value)}")
    return value.astype(np.float64, copy=False)


def hand_observation(value) -> HandObservation:
    """A ``give/hand`` map -> HandObservation; MalformedExtras on a missing or bad entry."""
    key = PREFIX + "hand"
    if not isinstance(value, dict):
        raise MalformedExtras(f"observation '{key}' must be a map, got {_describe(value)}")
    required = ("hand_present", "gesture", "gesture_confidence", "time", "keypoints_px",
                "confidence")
    missing = [name for name in required if name not in value]
    if missing:
        raise MalformedExtras(f"observation '{key}' lacks {', '.join(missing)}")
    if not isinstance(value["hand_present"], (bool, np.bool_)):
        raise MalformedExtras(f"observation '{key}.hand_present' must be a bool, "
                              f"got {_describe(value['hand_present'])}")
    if value["gesture"] not in GESTURES:
        raise MalformedExtras(f"observation '{key}.gesture' {value['gesture']!r} is not one of "
                              f"{', '.join(GESTURES)}")
    arrays = {name: _finite_array(value[name], shape, f"{key}.{name}")
              for name, shape in HAND_ARRAYS.items()
              if name in value and not (name in HAND_OPTIONAL and value[name] is None)}
    return HandObservation(hand_present=bool(value["hand_present"]), gesture=value["gesture"],
                           gesture_confidence=_number(value["gesture_confidence"],
                                                      f"{key}.gesture_confidence"),
                           time=_number(value["time"], f"{key}.time"), **arrays)


def _number(value, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise MalformedExtras(f"observation '{key}' must be a finite number, got {_describe(value)}")
    return float(value)


def _describe(value) -> str:
    if isinstance(value, np.ndarray):
        return f"{value.dtype} array of shape {value.shape}"
    return f"{type(value).__name__} {value!r}"[:80]


# --- what client and server must agree on -----------------------------------------


def shared_scenario(scenario, policy_step: float) -> dict:
    """The scenario fields a backend reading the extras depends on, as flat ``section.field`` keys.

    The grounded backend back-projects the head depth with the intrinsics of
    ``head_camera``, segments objects on ``table``, grounds by ``vgp.mode``, waits
    for SIP instructions when ``prompt.backend`` is not ``none``, and its actions
    are rows ``policy.step`` s apart.
    """
    camera, table = scenario.head_camera, scenario.table
    return {"head_camera.width": int(camera.width), "head_camera.height": int(camera.height),
            "head_camera.fov_y_deg": float(camera.fov_y_deg),
            "table.height": float(table.height), "table.center_xy": [float(v) for v in table.center_xy],
            "table.size_xy": [float(v) for v in table.size_xy],
            "vgp.mode": str(scenario.vgp.mode), "prompt.backend": str(scenario.prompt.backend),
            "policy.step": float(policy_step)}


def scenario_mismatch(ours: dict, theirs: dict) -> str | None:
    """One line naming the first field of ``ours`` the server's ``theirs`` sets differently."""
    for name, value in ours.items():
        if name not in theirs:
            continue
        other = theirs[name]
        if isinstance(value, str) or isinstance(other, str):
            same = value == other
        else:
            try:
                same = np.allclose(np.asarray(value, float), np.asarray(other, float),
                                   rtol=0.0, atol=SCENARIO_TOLERANCE)
            except (TypeError, ValueError):
                same = False
        if not same:
            return f"{name} is {other!r} on the server but {value!r} here"
    return None
