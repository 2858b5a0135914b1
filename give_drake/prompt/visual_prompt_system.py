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

Stateless: the ray is a cache entry computed from the inputs, shared by the
three outputs, so a frame is processed once however many ports are read.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from give_drake.common.hand_types import HandObservation
from give_drake.prompt.vgp import (CameraIntrinsics, RayResult, VgpConfig, compute_ray, draw_prompt,
                            validate_config)


class VisualPromptSystem(LeafSystem):
    """Draws the hand skeleton and pointing ray onto the head-camera image.

    ``camera_info``: a pydrake CameraInfo or a CameraIntrinsics (needed for mode
    depth_adaptive; otherwise only sizes the output's model image).
    ``X_WC``: the head camera's world pose (RigidTransform or 4x4), needed when
    the table plane is given in the world frame and for ``ray_hit_W``."""

    def __init__(self, config: VgpConfig | None = None, camera_info=None, X_WC=None):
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
        self.DeclareAbstractOutputPort(
            "augmented_image", lambda: AbstractValue.Make(ImageRgba8U(width, height)),
            self._calc_image, {self._rgb.ticket(), self._ray_cache.ticket()})
        self.DeclareVectorOutputPort("ray_endpoint_px", 3, self._calc_endpoint,
                                     {self._ray_cache.ticket()})
        self.DeclareVectorOutputPort("ray_hit_W", 4, self._calc_hit_W, {self._ray_cache.ticket()})
        self.DeclareVectorOutputPort("ray_hit_C", 4, self._calc_hit_C, {self._ray_cache.ticket()})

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

    def _calc_image(self, context, output) -> None:
        src = self._rgb.Eval(context)
        image = output.get_mutable_value()
        if image.width() != src.width() or image.height() != src.height():
            image.resize(src.width(), src.height())
        pixels = image.mutable_data
        pixels[...] = src.data
        draw_prompt(pixels, self._observation(context), self._ray(context), self._config)

    def _calc_endpoint(self, context, output: BasicVector) -> None:
        ray = self._ray(context)
        if ray.valid:
            output.SetFromVector([ray.endpoint_px[0], ray.endpoint_px[1], 1.0])
        else:
            output.SetFromVector([np.nan, np.nan, 0.0])

    def _calc_hit_W(self, context, output: BasicVector) -> None:
        output.SetFromVector(_point_with_flag(self._ray(context).hit_W))

    def _calc_hit_C(self, context, output: BasicVector) -> None:
        output.SetFromVector(_point_with_flag(self._ray(context).hit_C))


def _point_with_flag(point) -> list[float]:
    if point is None:
        return [np.nan, np.nan, np.nan, 0.0]
    return [float(point[0]), float(point[1]), float(point[2]), 1.0]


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
