"""PolicyImageSystem: the held head frame letterboxed to the policy's input size."""

import numpy as np
import pytest
from pydrake.systems.sensors import ImageRgba8U

from give_drake.policy.policy_image_system import PolicyImageSystem


def frame(width=640, height=480):
    image = ImageRgba8U(width, height)
    image.mutable_data[..., :3] = 200
    image.mutable_data[..., 3] = 255
    image.mutable_data[:height // 2, :, 0] = 10        # a darker top half in red
    return image


def evaluate(system, image):
    context = system.CreateDefaultContext()
    system.GetInputPort("image").FixValue(context, image)
    return system.GetOutputPort("policy_image").Eval(context).data


def test_letterbox_224_keeps_the_aspect_with_black_bands():
    out = evaluate(PolicyImageSystem((224, 224)), frame())
    assert out.shape == (224, 224, 3) and out.dtype == np.uint8
    # 640 x 480 -> 224 x 168, centred: 28 black rows above and below.
    assert np.all(out[:28] == 0) and np.all(out[-28:] == 0)
    assert np.all(out[28:196, :, 1] == 200)
    assert out[40, 112, 0] == 10 and out[180, 112, 0] == 200


def test_same_size_passes_through_and_empty_is_black():
    system = PolicyImageSystem((120, 160))
    src = frame(160, 120)
    assert np.array_equal(evaluate(system, src), src.data[:, :, :3])
    assert not evaluate(system, ImageRgba8U()).any()


def test_bad_size_is_refused():
    with pytest.raises(ValueError, match="size_hw"):
        PolicyImageSystem((0, 224))
