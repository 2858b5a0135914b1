"""VisualPromptSystem: the VGP overlay as a Drake LeafSystem (see ``vgp.py``).

Ports
-----
inputs:
  rgb_image         ImageRgba8U (as RgbdSensor's color_image output)
  hand_observation  AbstractValue[HandObservation]
  depth_image       ImageDepth32F, optional (used by mode depth_adaptive)
outputs:
  augmented_image   ImageRgba8U: the head image with skeleton / ray drawn
  ray_endpoint_px   vector 3: (u, v, valid)
  ray_hit_W         vector 4: (x, y, z, valid), world frame (needs X_WC)
  ray_hit_C         vector 4: (x, y, z, valid), camera frame
  target_mark_px    vector 3: (u, v, valid), the target mark (``target_mark.py``)

The ray is a cache entry computed from the inputs, shared by the outputs, so a
frame is processed once however many ports are read.  Stateless unless the
target mark is on (``VgpConfig.target_mark_hold_s`` > 0): then an abstract
state keeps the latest pointing run (``TargetMarkMemory``), updated once per
``frame_period`` with the hand observation of the frame before; the outputs
add the current frame's ray to it (frames are told apart by the
observation's time, so each counts once), so the mark drawn with a frame is
the one the recorded rays up to that frame give at training time.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from give_drake.common.hand_types import HandObservation
from give_drake.prompt.target_mark import TargetMarkMemory
from give_drake.prompt.vgp import (CameraIntrinsics, RayResult, VgpConfig, compute_ray, draw_prompt,
                            validate_config)


class VisualPromptSystem(LeafSystem):
    """Draws the hand skeleton and pointing ray onto the head-camera image.

    ``camera_info``: a pydrake CameraInfo or a CameraIntrinsics (needed for mode
    depth_adaptive; otherwise only sizes the output's model image).
    ``X_WC``: the head camera's world pose (RigidTransform or 4x4), needed when
    the table plane is given in the world frame and for ``ray_hit_W``.
    ``frame_period``: the hand observation's period (needed for the target mark)."""

    def __init__(self, config: VgpConfig | None = None, camera_info=None, X_WC=None,
                 frame_period: float | None = None):
        super().__init__()
        self._config = config or VgpConfig()
        validate_config(self._config)     # YAML loading bypasses __post_init__
        self._intrinsics = _intrinsics(camera_info)
        self._X_WC = _pose_matrix(X_WC)
        if self._config.mode == "depth_adaptive":
            if self._intrinsics is None:
                raise ValueError("VisualPromptSystem: mode 'depth_adaptive' needs camera_info")
            if self._config.table_frame == "world" and self._X_WC is None:
                raise ValueError("VisualPromptSystem: table_frame 'world' needs X_WC")
        width, height = ((self._intrinsics.width, self._intrinsics.height)
                         if self._intrinsics else (640, 480))

        self._rgb = self.DeclareAbstractInputPort(
            "rgb_image", AbstractValue.Make(ImageRgba8U(width, height)))
        self._hand = self.DeclareAbstractInputPort(
            "hand_observation", AbstractValue.Make(HandObservation()))
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(width, height)))

        self._ray_cache = self.DeclareCacheEntry(
            "pointing ray", ValueProducer(allocate=lambda: AbstractValue.Make(RayResult()),
                                          calc=self._calc_ray),
            {self._hand.ticket(), self._depth.ticket()})
        self._mark_state = self._declare_target_mark(frame_period)
        mark_tickets = ({self.abstract_state_ticket(self._mark_state)}
                        if self._mark_state is not None else set())
        self.DeclareAbstractOutputPort(
            "augmented_image", lambda: AbstractValue.Make(ImageRgba8U(width, height)),
            self._calc_image, {self._rgb.ticket(), self._ray_cache.ticket(), *mark_tickets})
        self.DeclareVectorOutputPort("ray_endpoint_px", 3, self._calc_endpoint,
                                     {self._ray_cache.ticket()})
        self.DeclareVectorOutputPort("ray_hit_W", 4, self._calc_hit_W, {self._ray_cache.ticket()})
        self.DeclareVectorOutputPort("ray_hit_C", 4, self._calc_hit_C, {self._ray_cache.ticket()})
        self.DeclareVectorOutputPort("target_mark_px", 3, self._calc_mark,
                                     {self._ray_cache.ticket(), *mark_tickets})

    def _declare_target_mark(self, frame_period: float | None):
        if self._config.target_mark_hold_s <= 0:
            return None
        if frame_period is None or not frame_period > 0:
            raise ValueError("VisualPromptSystem: vgp.target_mark_hold_s > 0 needs the "
                             f"frame_period (> 0), got {frame_period}")
        state = self.DeclareAbstractState(AbstractValue.Make(TargetMarkMemory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(frame_period, 0.0, self._absorb_frame)
        return state

    @property
    def config(self) -> VgpConfig:
        return self._config

    def _observation(self, context) -> HandObservation:
        obs = self._hand.Eval(context)
        if not isinstance(obs, HandObservation):
            raise TypeError(f"hand_observation must be a HandObservation, got {type(obs).__name__}")
        return obs

    def _calc_ray(self, context, abstract_value) -> None:
        depth = None
        if self._config.mode == "depth_adaptive" and self._depth.HasValue(context):
            depth = self._depth.Eval(context).data
            if depth.size == 0:          # a frame the station rendered no depth for
                depth = None
        ray = compute_ray(self._observation(context), self._config, depth,
                          self._intrinsics, self._X_WC)
        abstract_value.set_value(ray)

    def _ray(self, context) -> RayResult:
        return self._ray_cache.Eval(context)

    def _memory_with_frame(self, context) -> TargetMarkMemory:
        """The target mark's memory with the current frame's ray taken in."""
        memory = context.get_abstract_state(self._mark_state).get_value()
        obs, ray = self._observation(context), self._ray(context)
        return memory.observe(obs.time, ray.endpoint_px, self._config.target_mark_gap_s,
                              self._config.target_mark_min_rays)

    def _absorb_frame(self, context, state) -> None:
        state.get_mutable_abstract_state(self._mark_state).set_value(
            self._memory_with_frame(context))

    def _mark(self, context) -> np.ndarray | None:
        if self._mark_state is None:
            return None
        config = self._config
        return self._memory_with_frame(context).mark_px(
            self._observation(context).time, config.target_mark_hold_s,
            config.target_mark_min_rays)

    def _calc_image(self, context, output) -> None:
        src = self._rgb.Eval(context)
        image = output.get_mutable_value()
        if image.width() != src.width() or image.height() != src.height():
            image.resize(src.width(), src.height())
        pixels = image.mutable_data
        pixels[...] = src.data
        draw_prompt(pixels, self._observation(context), self._ray(context), self._config,
                    self._mark(context))

    def _calc_endpoint(self, context, output: BasicVector) -> None:
        output.SetFromVector(_point_with_flag(self._ray(context).endpoint_px, 2))

    def _calc_mark(self, context, output: BasicVector) -> None:
        output.SetFromVector(_point_with_flag(self._mark(context), 2))

    def _calc_hit_W(self, context, output: BasicVector) -> None:
        output.SetFromVector(_point_with_flag(self._ray(context).hit_W))

    def _calc_hit_C(self, context, output: BasicVector) -> None:
        output.SetFromVector(_point_with_flag(self._ray(context).hit_C))


def _point_with_flag(point, dims: int = 3) -> list[float]:
    """(coordinates..., valid) of a ``dims``-d point: NaNs and 0 for None."""
    if point is None:
        return [np.nan] * dims + [0.0]
    return [*(float(x) for x in point[:dims]), 1.0]


def _intrinsics(camera_info) -> CameraIntrinsics | None:
    if camera_info is None or isinstance(camera_info, CameraIntrinsics):
        return camera_info
    return CameraIntrinsics.from_camera_info(camera_info)


def _pose_matrix(X_WC) -> np.ndarray | None:
    if X_WC is None:
        return None
    matrix = X_WC.GetAsMatrix4() if hasattr(X_WC, "GetAsMatrix4") else np.asarray(X_WC, float)
    if matrix.shape != (4, 4):
        raise ValueError(f"X_WC must be a RigidTransform or a 4x4 matrix, got shape {matrix.shape}")
    return matrix
