"""Training samples for the flow policy, drawn from a collected LeRobot dataset.

``reader`` is a ``give_drake.datasets.lerobot_format.LeRobotDatasetReader``
(opened by the command: datasets and training are sibling layers); only its
``episodes``, ``features``, ``episode_arrays``, ``episode_tasks`` and
``decode_video`` are used.

One collection serves every variant: the head image a variant sees is redrawn
here from the raw head frame and the per-frame hand record (keypoints,
confidences, gesture, presence) and ray end pixels the collection stored,
with the same drawing functions (``vgp.draw_prompt``) the run-time
VisualPromptSystem uses, at the camera's resolution, then area-resized to the
policy's input size.  The instruction is the episode's base task text
(``base`` variants) or the per-frame SIP text the diagram's
SemanticIntentSystem produced (``sip`` variants; datasets collected before
that was recorded fall back to the frame's task text).

A sample is frame k of an episode: its images, state and tokens, and the
action chunk ``action[k : k + H]`` (the last action repeated past the end:
the demonstrator holds when the episode is over).

Cue-aligned starts (``cue_lead_frames`` = L > 0, ``cue_aligned_chunks``): the
demonstrator waits a fixed time after a gesture appears before it moves (its
decision and reaction delays), and one frame does not show how much of that
wait is left.  So the chunk of a held frame k shortly before a start m says
"hold m - k more steps, then move", and a policy asked again inside the wait
says it again and never moves.  With L > 0, a held frame k with
m - L <= k < m whose recorded gesture is the cue the start waited on
(pointing or open palm, the same gesture at every frame k .. m) gets the
start's chunk, ``chunk(m)``: it begins at the same pose, so the policy starts
as soon as it sees the cue.

Late starts (``semantic_cue_chunks``, with L > 0 too): a demonstrator that
starts after the pointing is over (``collect --late-start``) leaves the arm
at home while the hand rests and the SIP reading of the gesture has arrived.
Its first start m0, when the SIP text at m0 is not the base instruction,
gives ``chunk(m0)`` to every held frame before it since that text arrived:
the recorded wait was the demonstrator's slowness, and what tells a policy
that missed the gesture to go is the SIP text that outlives it.

Target mark (``FlowPolicyConfig.target_mark_hold_s`` > 0, beyond the paper):
the ring that ``prompt/target_mark.py`` keeps at the end of the latest
pointing run is redrawn from the recorded rays, frame by frame, as the
run-time VisualPromptSystem draws it (a run-time scenario sets
``vgp.target_mark_hold_s`` to the same value; the flow backend checks).
With L > 0 too, a late first start (its gesture no longer a cue) whose
frame shows the mark also gives ``chunk(m0)`` to the held frames before it
back to the end of the cue gesture, where the mark is shown
(``mark_cue_chunks``): the pointing is over, the ring still shows the target,
and the wait was the demonstrator's slowness.

Every variant gets the same labels (they come from the recorded perception
and SIP texts, not from the variant's inputs), except the mark's relabel,
which only variants drawing the mark get.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from give_drake.common.dataset_keys import (ACTION, HAND_CONFIDENCE, HAND_GESTURE, HAND_KEYPOINTS,
                                            HAND_PRESENT, HEAD, RAY_ADAPTIVE, RAY_FIXED_K, STATE,
                                            WRIST)
from give_drake.common.hand_types import GESTURES, NUM_KEYPOINTS, HandObservation
from give_drake.policy.flow.configuration_flow import FlowPolicyConfig
from give_drake.policy.flow.processor_flow import WordVocabulary, resize_rgb
from give_drake.prompt.target_mark import marks_over_frames
from give_drake.prompt.vgp import RayResult, VgpConfig, draw_prompt

RAY_FEATURES = {"ray": RAY_FIXED_K, "depth_adaptive": RAY_ADAPTIVE}
CUE_GESTURES = ("pointing", "open_palm")   # what the demonstrator's starts wait on
HOLD_TOLERANCE = 1e-6                        # |a_{k+1} - a_k| per entry of a held action


class FlowDataError(ValueError):
    """A dataset that cannot train this variant; one line naming the folder."""


@dc.dataclass
class FlowSamples:
    """Every frame of some episodes, ready to batch (T frames in all)."""

    head: np.ndarray          # (T, h, w, 3) uint8, drawn for the variant
    wrist: np.ndarray         # (T, h', w', 3) uint8
    state: np.ndarray         # (T, 14) float32
    tokens: np.ndarray        # (T, L) int64
    chunks: np.ndarray        # (T, H, 10) float32
    episodes: list[int]
    overlay: np.ndarray | None = None   # (T, h, w) bool: head pixels the variant's overlay drew

    def __len__(self) -> int:
        return len(self.state)

    def batch(self, index: np.ndarray) -> dict:
        out = {"head": self.head[index], "wrist": self.wrist[index], "state": self.state[index],
               "tokens": self.tokens[index], "actions": self.chunks[index]}
        if self.overlay is not None:
            out["overlay"] = self.overlay[index]
        return out


def hand_observation(arrays: dict, k: int) -> HandObservation:
    """The recorded hand observation of frame ``k``."""
    gesture = int(arrays[HAND_GESTURE][k])
    return HandObservation(hand_present=bool(arrays[HAND_PRESENT][k]),
                           keypoints_px=arrays[HAND_KEYPOINTS][k].reshape(NUM_KEYPOINTS, 2),
                           confidence=arrays[HAND_CONFIDENCE][k],
                           gesture=GESTURES[gesture] if 0 <= gesture < len(GESTURES) else "none")


def recorded_ray(arrays: dict, k: int, overlay: str, obs: HandObservation) -> RayResult:
    """The ray the collection computed for this overlay (none for none/keypoints)."""
    key = RAY_FEATURES.get(overlay)
    if key is None:
        return RayResult()
    u, v, valid = arrays[key][k]
    if valid < 0.5:
        return RayResult()
    return RayResult(start_px=np.asarray(obs.keypoints_px[8], dtype=float),
                     endpoint_px=np.array([u, v], dtype=float))


def variant_head_image(raw: np.ndarray, obs: HandObservation, ray: RayResult, overlay: str,
                       size: tuple[int, int], vgp: VgpConfig | None = None,
                       mark_px=None) -> np.ndarray:
    """The head image a variant sees: the overlay (and target mark) drawn on the
    raw frame, resized."""
    image = np.ascontiguousarray(raw[:, :, :3]).copy()
    config = dc.replace(vgp or VgpConfig(), mode=overlay)
    draw_prompt(image, obs, ray, config, mark_px)
    return resize_rgb(image, size)


def recorded_marks(arrays: dict, overlay: str, vgp: VgpConfig, fps: float) -> list:
    """Every frame's target mark (``prompt/target_mark.py``) from the recorded
    rays of this overlay; all None when the mark is off or the overlay has no ray."""
    key = RAY_FEATURES.get(overlay)
    n = len(arrays[ACTION])
    if key is None or vgp.target_mark_hold_s <= 0:
        return [None] * n
    ends = [(u, v) if valid >= 0.5 else None for u, v, valid in arrays[key]]
    return marks_over_frames(ends, fps, vgp.target_mark_hold_s, vgp.target_mark_gap_s,
                             vgp.target_mark_min_rays)


def chunk_windows(actions: np.ndarray, horizon: int) -> np.ndarray:
    """(N, A) -> (N, H, A): row k holds actions k .. k+H-1, the last one repeated."""
    padded = np.concatenate([actions, np.repeat(actions[-1:], horizon - 1, axis=0)])
    windows = np.lib.stride_tricks.sliding_window_view(padded, horizon, axis=0)
    return np.ascontiguousarray(windows.transpose(0, 2, 1)).astype(np.float32)


def held_frames_and_starts(actions: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """(held, starts) of (N, A) actions: held[k] when a_{k+1} = a_k (N - 1 entries);
    a start m is a held frame after which the action changes (a_m = a_{m-1},
    a_{m+1} != a_m)."""
    held = np.all(np.abs(np.diff(actions, axis=0)) <= HOLD_TOLERANCE, axis=1)
    return held, [m for m in range(1, len(actions) - 1) if held[m - 1] and not held[m]]


def cue_aligned_chunks(chunks: np.ndarray, actions: np.ndarray, gestures: np.ndarray,
                       lead_frames: int) -> np.ndarray:
    """Chunks with each start's lead relabelled (module docstring, "Cue-aligned starts").

    ``actions`` (N, A), ``chunks`` = ``chunk_windows(actions, H)``, ``gestures`` (N,)
    indices into ``GESTURES``; starts as in ``held_frames_and_starts``."""
    out = chunks.copy()
    if lead_frames <= 0 or len(actions) < 3:
        return out
    held, starts = held_frames_and_starts(actions)
    cues = [GESTURES.index(g) for g in CUE_GESTURES]
    for m in starts:
        if int(gestures[m]) not in cues:
            continue
        k = m - 1
        while k >= max(0, m - lead_frames) and held[k] and gestures[k] == gestures[m]:
            out[k] = chunks[m]
            k -= 1
    return out


def semantic_cue_chunks(chunks: np.ndarray, actions: np.ndarray, sip_texts: list[str],
                        base_text: str) -> np.ndarray:
    """Chunks with a late first start's wait relabelled (module docstring, "Late
    starts"): held frames k < m0 with ``sip_texts[k] == sip_texts[m0] != base_text``
    get ``chunks[m0]``."""
    out = chunks.copy()
    if len(actions) < 3:
        return out
    held, starts = held_frames_and_starts(actions)
    if not starts or sip_texts[starts[0]] == base_text:
        return out
    m0 = starts[0]
    k = m0 - 1
    while k >= 0 and held[k] and sip_texts[k] == sip_texts[m0]:
        out[k] = chunks[m0]
        k -= 1
    return out


def mark_cue_chunks(chunks: np.ndarray, actions: np.ndarray, gestures: np.ndarray,
                    marked: np.ndarray) -> np.ndarray:
    """Chunks with a late first start's wait relabelled from the target mark
    (module docstring, "Target mark"): when the gesture at the first start m0
    is not a cue and the mark is shown at m0, the held frames k < m0 back to
    the last cue frame, all with the mark shown, get ``chunks[m0]``."""
    out = chunks.copy()
    if len(actions) < 3:
        return out
    held, starts = held_frames_and_starts(actions)
    cues = [GESTURES.index(g) for g in CUE_GESTURES]
    if not starts or int(gestures[starts[0]]) in cues or not marked[starts[0]]:
        return out
    m0 = starts[0]
    k = m0 - 1
    while k >= 0 and held[k] and marked[k] and int(gestures[k]) not in cues:
        out[k] = chunks[m0]
        k -= 1
    return out


def expand_segments(segments: list[list], length: int) -> list[str]:
    """[[first frame, text], ...] runs -> one text per frame."""
    texts = [""] * length
    for start, text in segments:
        texts[int(start):] = [text] * (length - int(start))
    return texts


def episode_texts(reader, e: int, mode: str) -> list[str]:
    """Per-frame instruction texts of episode ``e`` for ``base`` or ``sip``."""
    episode = reader.episodes[e]
    n = episode["length"]
    recorded = episode.get("instructions", {})
    if mode in recorded:
        return expand_segments(recorded[mode], n)
    if mode == "base":
        return [episode.get("task", reader.episode_tasks(e)[0])] * n
    return reader.episode_tasks(e)


def all_texts(reader, episodes: list[int], mode: str) -> list[str]:
    return sorted({t for e in episodes for t in episode_texts(reader, e, mode)})


def check_dataset(reader, overlay: str, cue_aligned: bool = False) -> None:
    if not reader.episodes:
        raise FlowDataError(f"{reader.root}: the dataset has no episodes")
    needed = [HEAD, WRIST, STATE, ACTION]
    if cue_aligned:
        needed.append(HAND_GESTURE)
    if overlay != "none":
        needed += [HAND_KEYPOINTS, HAND_CONFIDENCE, HAND_PRESENT, HAND_GESTURE]
    if overlay in RAY_FEATURES:
        needed.append(RAY_FEATURES[overlay])
    missing = [k for k in needed if k not in reader.features]
    if missing:
        purpose = f"overlay '{overlay}'" + (" and cue-aligned starts" if cue_aligned else "")
        raise FlowDataError(f"{reader.root}: dataset lacks feature(s) {', '.join(missing)} "
                            f"needed for {purpose} (collect it with this version of "
                            "python -m give_drake.collect)")


def load_samples(reader, episodes: list[int], config: FlowPolicyConfig,
                 vocabulary: WordVocabulary, vgp: VgpConfig | None = None,
                 progress=None, cue_lead_frames: int = 0) -> FlowSamples:
    """Decode, redraw and resize every frame of ``episodes`` for the config's variant
    (chunks cue-aligned over ``cue_lead_frames``, module docstring)."""
    variant = config.variant_inputs
    check_dataset(reader, variant.overlay, cue_lead_frames > 0)
    parts = []
    for e in episodes:
        parts.append(_episode_samples(reader, e, config, vocabulary, vgp, cue_lead_frames))
        if progress is not None:
            progress(e)
    fields = ("head", "wrist", "state", "tokens", "chunks")
    return FlowSamples(*(np.concatenate([p[f] for p in parts]) for f in fields),
                       episodes=list(episodes),
                       overlay=np.concatenate([p["overlay"] for p in parts]))


def _episode_samples(reader, e: int, config: FlowPolicyConfig, vocabulary: WordVocabulary,
                     vgp: VgpConfig | None, cue_lead_frames: int = 0) -> dict:
    overlay = config.variant_inputs.overlay
    arrays = reader.episode_arrays(e)
    raw_head = reader.decode_video(e, HEAD)
    vgp = dc.replace(vgp or VgpConfig(), target_mark_hold_s=config.target_mark_hold_s)
    marks = recorded_marks(arrays, overlay, vgp, reader.fps)
    heads, drawn = [], []
    for k, raw in enumerate(raw_head):
        plain = resize_rgb(raw, config.head_size)
        if overlay == "none":
            heads.append(plain)
            drawn.append(np.zeros(plain.shape[:2], dtype=bool))
            continue
        obs = hand_observation(arrays, k)
        heads.append(variant_head_image(raw, obs, recorded_ray(arrays, k, overlay, obs),
                                        overlay, config.head_size, vgp, marks[k]))
        drawn.append(np.any(heads[-1] != plain, axis=-1))
    wrist = np.stack([resize_rgb(w, config.wrist_size) for w in reader.decode_video(e, WRIST)])
    texts = episode_texts(reader, e, config.variant_inputs.instruction)
    return {"head": np.stack(heads), "overlay": np.stack(drawn), "wrist": wrist,
            "state": arrays[STATE].astype(np.float32),
            "tokens": np.stack([vocabulary.encode(t, config.max_words) for t in texts]),
            "chunks": _chunks(reader, e, arrays, config.horizon, cue_lead_frames, marks)}


def _chunks(reader, e: int, arrays: dict, horizon: int, cue_lead_frames: int,
            marks: list) -> np.ndarray:
    chunks = chunk_windows(arrays[ACTION], horizon)
    if cue_lead_frames <= 0:
        return chunks
    chunks = cue_aligned_chunks(chunks, arrays[ACTION], arrays[HAND_GESTURE], cue_lead_frames)
    marked = np.array([m is not None for m in marks])
    chunks = mark_cue_chunks(chunks, arrays[ACTION], arrays[HAND_GESTURE], marked)
    return semantic_cue_chunks(chunks, arrays[ACTION], episode_texts(reader, e, "sip"),
                               episode_texts(reader, e, "base")[0])


def split_episodes(num_episodes: int, val_fraction: float) -> tuple[list[int], list[int]]:
    """(train, held-out): every round(1/f)-th episode is held out (at least one when
    there are two or more), spread over the collection's conditions."""
    if num_episodes < 2 or val_fraction <= 0:
        return list(range(num_episodes)), []
    stride = max(2, int(round(1.0 / val_fraction)))
    held = [e for e in range(num_episodes) if e % stride == stride - 1] or [num_episodes - 1]
    return [e for e in range(num_episodes) if e not in held], held


def dataset_stats(samples: FlowSamples) -> dict:
    """Normalisation statistics over the training frames (lists for the checkpoint)."""
    actions = samples.chunks[:, 0, :]
    return {"state_mean": samples.state.mean(0).tolist(), "state_std": samples.state.std(0).tolist(),
            "action_mean": actions.mean(0).tolist(), "action_std": actions.std(0).tolist()}
