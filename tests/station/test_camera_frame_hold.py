"""CameraFrameHold: one evaluation of its image per tick, whoever reads it; none when not wanted."""

import copy

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.sensors import ImageRgba8U

from give_drake.station.camera_frame_hold import CameraFrameHold

PERIOD = 0.1


class CountingImageSource(LeafSystem):
    """An image whose pixels are the number of times it was computed (a stand-in
    for the RgbdSensor's render: it changes with time, so every read after a
    time change would recompute it)."""

    def __init__(self):
        LeafSystem.__init__(self)
        self.calls = 0
        self.DeclareAbstractOutputPort("image", lambda: AbstractValue.Make(ImageRgba8U(4, 3)),
                                       self._calc)

    def _calc(self, context, output):
        self.calls += 1
        output.get_mutable_value().mutable_data[:] = self.calls % 256


class Reader(LeafSystem):
    """Reads the held image at 100 Hz, as the perception, VGP and recorders do."""

    def __init__(self):
        LeafSystem.__init__(self)
        self.seen = []
        self._in = self.DeclareAbstractInputPort("image", AbstractValue.Make(ImageRgba8U()))
        self.DeclarePeriodicPublishEvent(0.01, 0.0, self._read)

    def _read(self, context):
        self.seen.append(int(self._in.Eval(context).data.flat[0]) if self._in.Eval(context).size()
                         else -1)


def build(readers=3, wanted=None):
    builder = DiagramBuilder()
    source = builder.AddSystem(CountingImageSource())
    hold = builder.AddSystem(CameraFrameHold(PERIOD, ImageRgba8U()))
    builder.Connect(source.get_output_port(), hold.GetInputPort("image"))
    if wanted is not None:
        gate = builder.AddSystem(ConstantVectorSource([wanted]))
        builder.Connect(gate.get_output_port(), hold.GetInputPort("render_wanted"))
    reader_systems = [builder.AddSystem(Reader()) for _ in range(readers)]
    for r in reader_systems:
        builder.Connect(hold.GetOutputPort("image"), r.GetInputPort("image"))
    return builder.Build(), source, hold, reader_systems


def test_one_render_per_tick_however_many_readers():
    diagram, source, hold, readers = build(readers=3)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0 - 1e-9)
    ticks = 10                                   # t = 0.0, 0.1, ..., 0.9
    assert source.calls == ticks
    assert hold.rendered_frames(simulator.get_context()) == ticks
    assert len(hold.render_times_s) == ticks and min(hold.render_times_s) >= 0
    # Every reader sees the frame of the last tick (the image is copied out of
    # the producer's cache, so the next render does not change a held frame);
    # the publish at initialisation comes before the first tick (empty image).
    for r in readers:
        assert r.seen[0] == -1
        assert r.seen[1:11] == [1] * 10 and r.seen[11:21] == [2] * 10


def test_no_render_when_not_wanted_and_an_empty_image_instead():
    diagram, source, hold, readers = build(readers=1, wanted=0.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.55)
    context = simulator.get_context()
    assert source.calls == 0
    assert hold.rendered_frames(context) == 0 and hold.skipped_frames(context) == 6
    assert set(readers[0].seen) == {-1}


def test_fixed_wanted_input_and_eval():
    hold = CameraFrameHold(PERIOD, ImageRgba8U())
    context = hold.CreateDefaultContext()
    image = ImageRgba8U(2, 2)
    image.mutable_data[:] = 7
    hold.GetInputPort("image").FixValue(context, image)
    hold.GetInputPort("render_wanted").FixValue(context, [1.0])
    Simulator(hold, context).AdvanceTo(0.01)      # the tick at t = 0
    held = hold.GetOutputPort("image").Eval(context)
    assert held.width() == 2 and np.all(held.data == 7)
    # The held frame is shared, not copied, when Drake copies the state.
    frame = context.get_abstract_state(0).get_value()
    assert copy.deepcopy(frame) is frame


def test_period_must_be_positive():
    with pytest.raises(ValueError, match="period"):
        CameraFrameHold(0.0, ImageRgba8U())
