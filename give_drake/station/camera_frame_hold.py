"""CameraFrameHold: one camera image, rendered once per camera tick, held for every reader.

    image ──────────► ┌──────────────────┐
    render_wanted ──► │ CameraFrameHold  │ ──► image (the tick's frame)
      (optional)      └──────────────────┘

At each tick t_k = k / rate (a periodic unrestricted update) the hold
evaluates its ``image`` input -- the RgbdSensor's output port, so this is the
render -- once, and keeps the result in its state; however many systems read
``image``, the frame is rendered once.  With ``render_wanted`` connected and
below 0.5 at the tick, nothing is rendered and the output is an empty image
(width 0), which every reader takes as "no image this frame" (the perception's
3D lift and the depth-adaptive ray fall back to 2D).

``rendered_frames(context)`` counts the renders (tests, benchmarks);
``render_times_s`` is the wall time of each render this system did, in any
context (a diagnostic for the benchmarks, not part of the state).
"""

from __future__ import annotations

import dataclasses as dc
import time

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem


@dc.dataclass(frozen=True)
class _HeldFrame:
    """The held frame and the counters; never changed once made, so a copy of
    the diagram's state (Drake copies every abstract state at every
    unrestricted update, i.e. at every plant step) shares it instead of
    copying the image."""

    image: object
    rendered_frames: int = 0
    skipped_frames: int = 0

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def copied_image(image):
    """A new image with ``image``'s pixels (an input port's value is the
    producer's cache, overwritten by its next computation)."""
    out = type(image)(image.width(), image.height())
    out.mutable_data[:] = image.data
    return out


class CameraFrameHold(LeafSystem):
    """Sample-and-hold of one image port at the camera rate (see the module docstring)."""

    def __init__(self, period: float, model_image, offset: float = 0.0):
        """``model_image``: an empty image of the port's type (e.g. ``ImageRgba8U()``)."""
        LeafSystem.__init__(self)
        if not period > 0:
            raise ValueError(f"CameraFrameHold: period must be > 0, got {period}")
        self._empty = model_image
        self.render_times_s: list[float] = []
        self._image = self.DeclareAbstractInputPort("image", AbstractValue.Make(model_image))
        self._wanted = self.DeclareVectorInputPort("render_wanted", BasicVector(1))
        self._state = self.DeclareAbstractState(AbstractValue.Make(_HeldFrame(model_image)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._sample)
        self.DeclareAbstractOutputPort(
            "image", lambda: AbstractValue.Make(model_image), self._output,
            prerequisites_of_calc={self.abstract_state_ticket(self._state)})

    def _sample(self, context, state) -> None:
        held = context.get_abstract_state(self._state).get_value()
        if self._wanted.HasValue(context) and self._wanted.Eval(context)[0] < 0.5:
            frame = _HeldFrame(self._empty, held.rendered_frames, held.skipped_frames + 1)
        else:
            start = time.perf_counter()
            image = copied_image(self._image.Eval(context))
            self.render_times_s.append(time.perf_counter() - start)
            frame = _HeldFrame(image, held.rendered_frames + 1, held.skipped_frames)
        state.get_mutable_abstract_state(self._state).set_value(frame)

    def _output(self, context, output) -> None:
        output.set_value(context.get_abstract_state(self._state).get_value().image)

    def rendered_frames(self, root_context) -> int:
        """Frames rendered so far."""
        return self._held(root_context).rendered_frames

    def skipped_frames(self, root_context) -> int:
        """Ticks at which ``render_wanted`` was off (nothing rendered)."""
        return self._held(root_context).skipped_frames

    def _held(self, root_context) -> _HeldFrame:
        context = self.GetMyContextFromRoot(root_context)
        return context.get_abstract_state(self._state).get_value()
