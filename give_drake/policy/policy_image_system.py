"""PolicyImageSystem: the image a learned policy sees, made from the held head frame.

    image (ImageRgba8U, e.g. VGP's augmented_image) ──► ┌───────────────────┐ ──► policy_image
                                                        │ PolicyImageSystem │     (ImageRgb8U, H x W)
                                                        └───────────────────┘

The frame is letterboxed to ``size_hw`` as openpi's clients resize with pad:
scaled by s = min(H / h, W / w) with area averaging, centred, the border black
(``give_drake.policy.openpi.convention.letterbox``).  No render happens here:
the input is the camera tick's held frame (after the VGP overlay), and the
output is a cache entry computed only when a system reads it, once per frame.
An empty input (before the camera's first tick) gives a black image.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgb8U, ImageRgba8U

from give_drake.policy.openpi.convention import letterbox

DEFAULT_SIZE_HW = (224, 224)


class PolicyImageSystem(LeafSystem):
    """image -> policy_image (see the module docstring)."""

    def __init__(self, size_hw=DEFAULT_SIZE_HW):
        LeafSystem.__init__(self)
        height, width = (int(n) for n in size_hw)
        if height <= 0 or width <= 0:
            raise ValueError(f"PolicyImageSystem: size_hw must be two positive ints, got {size_hw}")
        self._size_hw = (height, width)
        self._image = self.DeclareAbstractInputPort("image", AbstractValue.Make(ImageRgba8U()))
        self.DeclareAbstractOutputPort(
            "policy_image", lambda: AbstractValue.Make(ImageRgb8U(width, height)), self._calc,
            prerequisites_of_calc={self._image.ticket()})

    def _calc(self, context, output) -> None:
        pixels = output.get_mutable_value().mutable_data
        source = self._image.Eval(context)
        if source.size() == 0:
            pixels[...] = 0
            return
        pixels[...] = letterbox(np.asarray(source.data)[:, :, :3], self._size_hw)
