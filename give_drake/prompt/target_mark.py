"""The target mark: a VGP memory of where the last pointing ray ended.

The paper's visual prompt lasts as long as the gesture: once the hand is
down, the head image no longer shows which object was meant, and the SIP
tuple says only where the ray ended in words.  A policy that missed the
pointing (it was still busy, or slow to start) then has nothing to ground.
The target mark keeps the ray's end in the image as a ring after the gesture,
so a memoryless policy can still see the target (beyond the paper; off by
default, ``VgpConfig.target_mark_hold_s`` = 0).

A *pointing run* is a sequence of valid ray ends (u_i, v_i) at frame times
t_i with no gap t_{i+1} - t_i above ``target_mark_gap_s``; a valid ray after a
longer gap starts a new run.  The mark of the latest run is its median end,

    m = (median_i u_i, median_i v_i),

which the held part of the gesture dominates over the sweeps of raising and
lowering the arm.  It is shown once the run has ``target_mark_min_rays`` ends,
during the pointing as well as after it, so the ring is one steady cue from
the first rays on, until its last ray is ``target_mark_hold_s`` old.  A
shorter run after it (a stray frame read as pointing while the hand rests)
does not replace it.

The ring is drawn by ``vgp.draw_target_mark``.  ``TargetMarkMemory`` is
immutable (``observe`` returns a new one), so a Drake abstract state holding
it is shared, not copied, and the training data (``training/flow_data.py``)
replays the recorded rays through the same code as the run-time
``VisualPromptSystem``.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

MAX_RUN_RAYS = 300          # ends kept per run (30 s at 10 Hz); the oldest go first
TIME_TOLERANCE_S = 1e-6     # frame times are sums of periods: ties are ties


@dc.dataclass(frozen=True)
class TargetMarkMemory:
    """The latest pointing run's ray ends, ``((t, u, v), ...)`` oldest first; the
    mark of the last run that had ``min_rays`` ends, ``(t_last, u, v)``; and the
    time of the last frame observed (a frame is taken once, however often it
    is offered: the run-time system offers it at its update and again when it
    draws)."""

    run: tuple[tuple[float, float, float], ...] = ()
    kept: tuple[float, float, float] | None = None
    last_frame_t: float = -math.inf

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self

    def observe(self, t: float, endpoint_px, gap_s: float, min_rays: int) -> TargetMarkMemory:
        """The memory after frame time ``t``'s ray end (None: no ray this frame)."""
        if not t > self.last_frame_t + TIME_TOLERANCE_S:
            return self
        if endpoint_px is None or not np.all(np.isfinite(endpoint_px)):
            return dc.replace(self, last_frame_t=float(t))
        u, v = (float(x) for x in endpoint_px)
        run, kept = self.run, self.kept
        if run and t - run[-1][0] > gap_s + TIME_TOLERANCE_S:
            if len(run) >= min_rays:
                kept = (run[-1][0], *_median(run))
            run = ()
        run = (*run, (float(t), u, v))[-MAX_RUN_RAYS:]
        return TargetMarkMemory(run, kept, float(t))

    def mark_px(self, t: float, hold_s: float, min_rays: int) -> np.ndarray | None:
        """The mark (u, v) shown at time ``t``, or None (module docstring): the
        latest run's once it has ``min_rays`` ends, else the last such run's."""
        if len(self.run) >= min_rays:
            last_t, mark = self.run[-1][0], np.array(_median(self.run))
        elif self.kept is not None:
            last_t, mark = self.kept[0], np.array(self.kept[1:])
        else:
            return None
        return mark if hold_s > 0 and t - last_t <= hold_s + TIME_TOLERANCE_S else None


def _median(run) -> tuple[float, float]:
    u, v = np.median(np.array([(u, v) for _, u, v in run]), axis=0)
    return float(u), float(v)


def marks_over_frames(endpoints: list, fps: float, hold_s: float, gap_s: float,
                      min_rays: int) -> list[np.ndarray | None]:
    """The mark of every frame k (time k / fps) of a recorded episode, from its
    per-frame ray ends (None where no ray), the current frame's ray included."""
    memory, marks = TargetMarkMemory(), []
    for k, end in enumerate(endpoints):
        t = k / fps
        memory = memory.observe(t, end, gap_s, min_rays)
        marks.append(memory.mark_px(t, hold_s, min_rays))
    return marks
