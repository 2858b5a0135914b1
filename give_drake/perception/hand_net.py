"""The learned hand estimator: a full-frame hand detector and a crop keypoint net.

Two small torch networks, run one after the other on a 640 x 480 RGB frame:

1. ``HandDetector`` (~0.1 M parameters) sees the whole frame area-resized to
   160 x 120 and predicts, on a 40 x 30 grid (16 frame px per cell), a hand-centre
   heatmap h (logit), a sub-cell offset (dx, dy) and the log of the hand's extent
   e (larger side of the keypoints' box, px):  centre = 16 (cell + 0.5 + d) - 0.5,
   extent = 64 exp(e).  Trained with a penalty-reduced focal loss on a Gaussian
   target (CenterNet style) and L1 on offset and extent at the true cell.
2. ``KeypointNet`` (~1.9 M parameters) sees a 128 x 128 crop of side
   ``CROP_SCALE`` x extent around the hand and outputs 21 heatmap logits on a
   32 x 32 grid and a hand-presence logit.  Each heatmap is turned into a
   probability map by a spatial softmax, and the keypoint is its expectation
   (a differentiable soft-argmax, "DSNT"):  p_k = sum_ij softmax(H_k)_ij c_ij.
   Training loss: L1 on p_k (cells) + lambda KL(target Gaussian || softmax(H_k))
   for keypoints inside the crop, + BCE on the presence logit.  A keypoint's
   confidence is the probability mass within 1.5 cells of p_k.

``HandTracker`` strings them together: it crops around the previous frame's
keypoints when it has them (tracking; a hand that moved by more than a quarter
of its size within that crop is read once more from a crop around its new
keypoints, ``recrop_shift`` / ``recrop_scale``), runs the detector on the full frame
otherwise or when the tracked crop looks lost -- the presence score or the mean
keypoint confidence below its threshold (re-detection) --, and can re-crop
around the fresh keypoints after a detection (``refine_passes``, one by
default: the detector's box is coarse for small far hands, and the first frame
of a track was where the far-hand pointing misses came from -- a small hand
read with its curled fingers extended at 4-6 px error; the second crop, around
the first pass's keypoints, costs one more keypoint pass on detection frames only).
Nothing but the RGB pixels is used at run time.

Weights are one ``torch.save`` dict (fp16 tensors, plain metadata) loaded with
``torch.load(weights_only=True)``: {"detector": state_dict, "keypoints":
state_dict, "meta": {...}}.  ``save_weights`` records the file's size and
SHA-256 in the ``weights_manifest.json`` beside it, and ``load_networks``
checks them before loading (``common.weights_manifest``): a missing,
truncated, corrupted or unlisted file raises ``WeightsFileError`` with one line
naming the file and what to do.
"""

import dataclasses as dc
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from give_drake.common.hand_types import NUM_KEYPOINTS
from give_drake.common.weights_manifest import WeightsFileError, check_weights, record_weights

RETRAIN = "python -m give_drake.train_hand"

IMAGE_WIDTH = 640                # frame width the extents are measured at
DETECT_W, DETECT_H = 160, 120
DETECT_STRIDE = 16               # frame px per detector cell (4 small px)
EXTENT_REFERENCE = 64.0
CROP_SIZE = 128
HEATMAP_SIZE = 32
CROP_SCALE = 1.6                 # crop side / hand extent
MIN_EXTENT_PX = 24.0
CONFIDENCE_RADIUS = 1.5          # cells
_MEAN, _STD = 0.5, 0.25


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """uint8 (B, H, W, 3) or (H, W, 3) -> normalised float (B, 3, H, W)."""
    if images.ndim == 3:
        images = images[None]
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float()
    return (x / 255.0 - _MEAN) / _STD


def _conv(cin, cout, stride=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True))


class _SeparableBlock(nn.Module):
    """Residual depthwise 3x3 + pointwise 1x1 block."""

    def __init__(self, channels):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, 1, 1, groups=channels, bias=False),
            nn.BatchNorm2d(channels), nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 1, bias=False), nn.BatchNorm2d(channels))

    def forward(self, x):
        return F.relu(x + self.body(x))


class _ResBlock(nn.Module):
    def __init__(self, channels):
        super().__init__()
        self.body = nn.Sequential(_conv(channels, channels),
                                  nn.Conv2d(channels, channels, 3, 1, 1, bias=False),
                                  nn.BatchNorm2d(channels))

    def forward(self, x):
        return F.relu(x + self.body(x))


class HandDetector(nn.Module):
    """160 x 120 frame -> (B, 4, 30, 40): centre logit, dx, dy, log extent."""

    def __init__(self):
        super().__init__()
        self.down = nn.Sequential(_conv(3, 16, 2), _conv(16, 32, 2), _SeparableBlock(32))  # 30x40
        self.context = nn.Sequential(_conv(32, 64, 2), _SeparableBlock(64), _SeparableBlock(64),
                                     _conv(64, 96, 2), _SeparableBlock(96), _SeparableBlock(96))
        self.fuse = nn.Sequential(nn.Conv2d(32 + 96, 32, 1, bias=False), nn.BatchNorm2d(32),
                                  nn.ReLU(inplace=True), _SeparableBlock(32))
        self.head = nn.Conv2d(32, 4, 1)
        nn.init.constant_(self.head.bias, 0.0)
        with torch.no_grad():
            self.head.bias[0] = -4.0

    def forward(self, x):
        a = self.down(x)
        up = F.interpolate(self.context(a), size=a.shape[-2:], mode="bilinear",
                           align_corners=False)
        return self.head(self.fuse(torch.cat([a, up], 1)))


def _merge(cin, cout, blocks=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True), *[_SeparableBlock(cout) for _ in range(blocks)])


class KeypointNet(nn.Module):
    """128 x 128 crop -> (heatmap logits (B, 21, 32, 32), presence logit (B,)).

    An encoder down to 4 x 4 (where the parameters are cheap: a 3 x 3 conv at
    4 x 4 costs 16 MACs per weight) and a U-Net style decoder back to 32 x 32."""

    def __init__(self):
        super().__init__()
        self.s2 = nn.Sequential(_conv(3, 16, 2), _conv(16, 32, 2), _SeparableBlock(32))  # 32
        self.s3 = nn.Sequential(_conv(32, 64, 2), _SeparableBlock(64), _SeparableBlock(64))  # 16
        self.s4 = nn.Sequential(_conv(64, 128, 2), _SeparableBlock(128), _SeparableBlock(128))  # 8
        self.s5 = nn.Sequential(_conv(128, 256, 2), _conv(256, 256), _SeparableBlock(256))  # 4
        self.u4 = _merge(256 + 128, 128)
        self.u3 = _merge(128 + 64, 64)
        self.u2 = _merge(64 + 32, 48)
        self.heatmaps = nn.Conv2d(48, NUM_KEYPOINTS, 1)
        self.presence = nn.Linear(256, 1)

    @staticmethod
    def _up(x):
        return F.interpolate(x, scale_factor=2.0, mode="nearest")

    def forward(self, x):
        s2 = self.s2(x)
        s3 = self.s3(s2)
        s4 = self.s4(s3)
        s5 = self.s5(s4)
        u4 = self.u4(torch.cat([s4, self._up(s5)], 1))
        u3 = self.u3(torch.cat([s3, self._up(u4)], 1))
        u2 = self.u2(torch.cat([s2, self._up(u3)], 1))
        presence = self.presence(s5.mean(dim=(2, 3))).squeeze(1)
        return self.heatmaps(u2), presence


def _cell_grid(size: int = HEATMAP_SIZE) -> torch.Tensor:
    return torch.arange(size, dtype=torch.float32)


def soft_argmax(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, K, H, W) logits -> expected (x, y) in cells (B, K, 2) and the
    probability maps (B, K, H, W)."""
    b, k, h, w = logits.shape
    prob = torch.softmax(logits.reshape(b, k, -1), dim=-1).reshape(b, k, h, w)
    x = (prob.sum(dim=2) * _cell_grid(w)).sum(dim=-1)
    y = (prob.sum(dim=3) * _cell_grid(h)).sum(dim=-1)
    return torch.stack([x, y], dim=-1), prob


def keypoint_confidence(prob: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
    """Probability mass within CONFIDENCE_RADIUS cells of each expectation."""
    h, w = prob.shape[-2:]
    gy, gx = torch.meshgrid(_cell_grid(h), _cell_grid(w), indexing="ij")
    d2 = (gx - xy[..., 0, None, None]) ** 2 + (gy - xy[..., 1, None, None]) ** 2
    return (prob * (d2 <= CONFIDENCE_RADIUS ** 2)).sum(dim=(-2, -1))


def crop_to_cells(points_crop: np.ndarray | torch.Tensor):
    """Crop pixels (pixel centres at integers) -> heatmap cells (centres at integers)."""
    scale = CROP_SIZE / HEATMAP_SIZE
    return (points_crop + 0.5) / scale - 0.5


def cells_to_crop(points_cells):
    scale = CROP_SIZE / HEATMAP_SIZE
    return (points_cells + 0.5) * scale - 0.5


def crop_affine(center, side: float, out_size: int = CROP_SIZE) -> np.ndarray:
    """2 x 3 affine mapping frame pixels to crop pixels (axis-aligned square)."""
    scale = out_size / side
    half = (out_size - 1) / 2
    return np.array([[scale, 0.0, half - scale * center[0]],
                     [0.0, scale, half - scale * center[1]]])


def crop_frame(rgb: np.ndarray, center, side: float) -> tuple[np.ndarray, np.ndarray]:
    A = crop_affine(center, side)
    crop = cv2.warpAffine(rgb, A, (CROP_SIZE, CROP_SIZE), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return crop, A


def keypoint_box(uv: np.ndarray) -> tuple[np.ndarray, float]:
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    return (lo + hi) / 2, float(max(hi[0] - lo[0], hi[1] - lo[1], MIN_EXTENT_PX))


# --- weights ------------------------------------------------------------------------

def save_weights(path: Path, detector: HandDetector, keypoint_net: KeypointNet, meta: dict) -> None:
    """fp16 weights to ``path`` and their entry in the manifest beside it."""
    def half(module):
        return {k: (v.half() if v.is_floating_point() else v).clone()
                for k, v in module.state_dict().items()}
    torch.save({"detector": half(detector), "keypoints": half(keypoint_net), "meta": dict(meta)},
               path)
    record_weights(Path(path))


def _float_state(part: dict) -> dict:
    return {k: v.float() if v.is_floating_point() else v for k, v in part.items()}


def load_networks(path) -> tuple[HandDetector, KeypointNet, dict]:
    """Both networks in eval mode (float32) from a weights file that matches its
    manifest (WeightsFileError otherwise)."""
    path = Path(path)
    check_weights(path, retrain=RETRAIN)
    redo = f"restore it from git or retrain with `{RETRAIN}`"
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 -- torch's own text would suggest unsafe loading
        raise WeightsFileError(f"{path}: not a readable hand-net weights file "
                               f"({type(e).__name__}); {redo}") from None
    if not isinstance(data, dict) or not {"detector", "keypoints"} <= set(data):
        raise WeightsFileError(f"{path}: not a hand-net weights file (needs 'detector' and "
                               f"'keypoints'); {redo}")
    detector, keypoint_net = HandDetector(), KeypointNet()
    try:
        detector.load_state_dict(_float_state(data["detector"]))
        keypoint_net.load_state_dict(_float_state(data["keypoints"]))
    except (RuntimeError, AttributeError, TypeError) as e:
        raise WeightsFileError(f"{path}: its tensors do not fit the hand networks "
                               f"({type(e).__name__}); {redo}") from None
    return detector.eval(), keypoint_net.eval(), dict(data.get("meta", {}))


def fuse_batch_norms(module: nn.Module) -> nn.Module:
    """Fold every BatchNorm2d that follows a Conv2d inside a Sequential into the
    conv (eval mode: y = gamma (W x + b - mu) / sqrt(var + eps) + beta is one conv)."""
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    for child in module.children():
        fuse_batch_norms(child)
    if isinstance(module, nn.Sequential):
        layers = list(module)
        for i in range(len(layers) - 1):
            if isinstance(layers[i], nn.Conv2d) and isinstance(layers[i + 1], nn.BatchNorm2d):
                module[i] = fuse_conv_bn_eval(layers[i], layers[i + 1])
                module[i + 1] = nn.Identity()
    return module


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# --- inference ----------------------------------------------------------------------

@dc.dataclass
class Detection:
    center: np.ndarray           # frame px
    extent: float                # px
    score: float                 # sigmoid of the centre logit


@dc.dataclass
class KeypointEstimate:
    keypoints_px: np.ndarray     # (21, 2) frame px
    confidence: np.ndarray       # (21,)
    presence: float              # sigmoid of the presence logit


@dc.dataclass
class TrackResult:
    present: bool
    keypoints_px: np.ndarray
    confidence: np.ndarray
    presence: float
    detected: bool               # the detector ran on this frame
    box: tuple | None            # (center, extent) to track from next frame


class HandNet:
    """Runs the two networks on numpy frames (no gradient)."""

    def __init__(self, weights_path):
        detector, keypoint_net, self.meta = load_networks(weights_path)
        # Folded batch norms and channels-last tensors: ~30 % faster on one core.
        self.detector = fuse_batch_norms(detector).to(memory_format=torch.channels_last)
        self.keypoint_net = fuse_batch_norms(keypoint_net).to(memory_format=torch.channels_last)

    @staticmethod
    def _input(image: np.ndarray) -> torch.Tensor:
        return to_tensor(image).contiguous(memory_format=torch.channels_last)

    @torch.no_grad()
    def detect(self, rgb: np.ndarray) -> Detection:
        small = cv2.resize(rgb, (DETECT_W, DETECT_H), interpolation=cv2.INTER_AREA)
        out = self.detector(self._input(small))[0].contiguous().numpy()
        index = int(np.argmax(out[0]))
        gy, gx = divmod(index, out.shape[2])
        score = float(1.0 / (1.0 + np.exp(-out[0, gy, gx])))
        per_small = rgb.shape[1] / DETECT_W                 # frame px per small px
        cell = DETECT_STRIDE / (IMAGE_WIDTH / DETECT_W)     # small px per cell
        small_xy = cell * (np.array([gx, gy]) + 0.5 + out[1:3, gy, gx]) - 0.5
        center = (small_xy + 0.5) * per_small - 0.5
        extent = float(EXTENT_REFERENCE * np.exp(np.clip(out[3, gy, gx], -3, 3))
                       * rgb.shape[1] / IMAGE_WIDTH)
        return Detection(center, max(extent, MIN_EXTENT_PX), score)

    @torch.no_grad()
    def keypoints(self, rgb: np.ndarray, center, extent: float) -> KeypointEstimate:
        crop, A = crop_frame(rgb, center, CROP_SCALE * max(extent, MIN_EXTENT_PX))
        logits, presence = self.keypoint_net(self._input(crop))
        logits = logits.contiguous()
        xy, prob = soft_argmax(logits)
        confidence = keypoint_confidence(prob, xy)[0].numpy()
        points_crop = cells_to_crop(xy[0].numpy())
        M = np.linalg.inv(A[:, :2])
        points = (points_crop - A[:, 2]) @ M.T
        return KeypointEstimate(points, confidence.astype(float),
                                float(torch.sigmoid(presence[0])))


@dc.dataclass
class TrackerThresholds:
    detection: float = 0.3       # detector centre score to accept a detection
    presence: float = 0.5        # keypoint-net presence score to keep the hand
    track_confidence: float = 0.35   # mean keypoint confidence to keep tracking
    refine_passes: int = 1       # re-crops around fresh keypoints after a detection
    # A tracked frame is read again from a crop around its own keypoints when
    # they moved off the crop's centre by more than this fraction of the hand's
    # extent, or the extent changed by more than recrop_scale (either way).
    recrop_shift: float = 0.25
    recrop_scale: float = 1.33


class HandTracker:
    """Detection + keypoints with tracking from the previous frame's box."""

    def __init__(self, net: HandNet, thresholds: TrackerThresholds | None = None):
        self.net = net
        self.t = thresholds or TrackerThresholds()

    def _from_box(self, rgb, center, extent, passes: int) -> KeypointEstimate:
        estimate = self.net.keypoints(rgb, center, extent)
        for _ in range(passes):
            if estimate.presence < self.t.presence:
                break
            center, extent = keypoint_box(estimate.keypoints_px)
            estimate = self.net.keypoints(rgb, center, extent)
        return estimate

    def step(self, rgb: np.ndarray, box=None) -> TrackResult:
        """One frame; ``box`` = (center, extent) from the previous result or None."""
        if box is not None:
            estimate = self._from_box(rgb, box[0], box[1], 0)
            # A crop that lost the hand gives diffuse heatmaps (low confidence)
            # before the presence score drops: re-detect then too.
            if (estimate.presence >= self.t.presence
                    and estimate.confidence.mean() >= self.t.track_confidence):
                return self._result(self._recentred(rgb, estimate, box), detected=False)
        detection = self.net.detect(rgb)
        if detection.score < self.t.detection:
            return TrackResult(False, np.zeros((NUM_KEYPOINTS, 2)), np.zeros(NUM_KEYPOINTS),
                               0.0, True, None)
        estimate = self._from_box(rgb, detection.center, detection.extent, self.t.refine_passes)
        return self._result(estimate, detected=True)

    def _recentred(self, rgb, estimate: KeypointEstimate, box) -> KeypointEstimate:
        """The estimate again from a crop around its own keypoints when the hand
        moved far within the previous frame's crop (a fast hand, or frames far
        apart): off-centre or resized hands are read worse by the network."""
        center, extent = keypoint_box(estimate.keypoints_px)
        moved = np.linalg.norm(center - np.asarray(box[0])) > self.t.recrop_shift * box[1]
        ratio = extent / box[1]
        if not (moved or ratio > self.t.recrop_scale or ratio < 1.0 / self.t.recrop_scale):
            return estimate
        again = self.net.keypoints(rgb, center, extent)
        return again if again.presence >= self.t.presence else estimate

    def _result(self, estimate: KeypointEstimate, detected: bool) -> TrackResult:
        present = estimate.presence >= self.t.presence
        box = keypoint_box(estimate.keypoints_px) if present else None
        return TrackResult(present, estimate.keypoints_px, estimate.confidence,
                           estimate.presence, detected, box)
