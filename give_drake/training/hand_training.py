"""Train the hand detector and keypoint net: ``python -m give_drake.train_hand``.

Steps: render the synthetic training set with the station (``hand_data``,
cached under ``data/hand/<tag>/``, tqdm progress), train both networks of
``hand_net`` for a fixed wall-clock budget on the CPU, then write fp16 weights
(``models/hand_net.pt`` by default) and report the error on the validation
split and on frames of an unseen participant.

Augmentation (all on the CPU with OpenCV / numpy):
  * keypoint crops are re-cut from the stored 192-px context crop with the
    hand extent scaled by exp(N(0, 0.12)), the centre shifted by N(0, 0.1)
    extents (clipped to 0.3) and a rotation of N(0, 20 deg) (15 %: uniform) --
    the errors a detection or the previous frame's keypoints make;
  * the detector's 160 x 120 frames get a random scale (0.85-1.15) and shift;
  * every image: brightness, contrast, per-channel gain, Gaussian noise and an
    occasional blur.
Optimiser AdamW with a cosine learning rate over the time budget.  The two
networks train side by side in two single-thread processes.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from give_drake.training.hand_data import (CROP_STORE, HandDataConfig, build_dataset,
                                  crop_square, apply_affine, load_dataset)
from give_drake.perception.hand_net import (CROP_SCALE, CROP_SIZE, DETECT_H, DETECT_STRIDE, DETECT_W,
                                 EXTENT_REFERENCE, HEATMAP_SIZE, IMAGE_WIDTH, MIN_EXTENT_PX,
                                 HandDetector, KeypointNet, count_parameters, crop_to_cells,
                                 load_networks, save_weights, soft_argmax, to_tensor)
from give_drake.common.paths import MODELS_DIR

DEFAULT_WEIGHTS = MODELS_DIR / "hand_net.pt"
HEATMAP_SIGMA = 1.0          # cells
DETECT_SIGMA = 1.0           # detector cells
KL_WEIGHT = 1.0


# --- augmentation -------------------------------------------------------------------

_NOISE_BANK = np.random.default_rng(12345).normal(0, 1, 1 << 20).astype(np.float32)


def photometric(images: np.ndarray, rng) -> np.ndarray:
    """Random brightness / contrast / channel gain / noise / blur, per image (uint8 in and out)."""
    out = images.astype(np.float32)
    n = len(out)
    gain = rng.uniform(0.7, 1.3, (n, 1, 1, 1)) * rng.uniform(0.9, 1.1, (n, 1, 1, 3))
    mean = out.mean(axis=(1, 2, 3), keepdims=True)
    contrast = rng.uniform(0.75, 1.25, (n, 1, 1, 1))
    out = ((out - mean) * contrast + mean) * gain + rng.uniform(-15, 15, (n, 1, 1, 1))
    size = out[0].size
    for i in range(n):                    # noise slices from a fixed bank (cheap)
        start = int(rng.integers(0, len(_NOISE_BANK) - size))
        out[i] += _NOISE_BANK[start:start + size].reshape(out[i].shape) * rng.uniform(0, 6)
    out = np.clip(out, 0, 255).astype(np.uint8)
    for i in np.nonzero(rng.uniform(size=n) < 0.2)[0]:
        out[i] = cv2.GaussianBlur(out[i], (3, 3), rng.uniform(0.5, 1.2))
    return out


def keypoint_batch(data: dict, indices: np.ndarray, rng):
    """Jittered 128-px crops of positive samples and their keypoints (crop px)."""
    crops, points = [], []
    for i in indices:
        cx, cy, side = data["crop_box"][i]
        extent = side / 2.6
        to_store = CROP_STORE / side
        kp_store = (data["keypoints_px"][i] - [cx, cy]) * to_store + (CROP_STORE - 1) / 2
        shift = np.clip(rng.normal(0, 0.10, 2), -0.3, 0.3) * extent
        new_extent = max(extent * math.exp(float(np.clip(rng.normal(0, 0.12), -0.3, 0.3))),
                         MIN_EXTENT_PX)
        angle = rng.uniform(-np.pi, np.pi) if rng.uniform() < 0.15 else rng.normal(0, 0.35)
        center_store = shift * to_store + (CROP_STORE - 1) / 2
        crop, A = crop_square(data["crop"][i], center_store, CROP_SCALE * new_extent * to_store,
                              CROP_SIZE, angle)
        crops.append(crop)
        points.append(apply_affine(A, kp_store))
    return np.stack(crops), np.stack(points).astype(np.float32)


def negative_batch(data: dict, negatives: np.ndarray, no_hand: np.ndarray, count: int, rng):
    """Crops without a hand: stored negatives and centre crops of empty frames."""
    picks = []
    for _ in range(count):
        if len(no_hand) and rng.uniform() < 0.3:
            i = rng.choice(no_hand)
            side = rng.uniform(0.5, 1.0) * CROP_STORE
            crop, _ = crop_square(data["crop"][i], rng.uniform(40, CROP_STORE - 40, 2), side,
                                  CROP_SIZE)
        else:
            crop = data["negative"][rng.choice(negatives)]
        picks.append(crop)
    return np.stack(picks)


def detector_batch(data: dict, indices: np.ndarray, rng):
    """Small frames with random scale/shift and their centre / extent targets."""
    images, centers, extents = [], [], []
    per_small = IMAGE_WIDTH / DETECT_W
    for i in indices:
        scale = rng.uniform(0.85, 1.15)
        shift = rng.uniform(-12, 12, 2)
        A = np.array([[scale, 0, (1 - scale) * (DETECT_W - 1) / 2 + shift[0]],
                      [0, scale, (1 - scale) * (DETECT_H - 1) / 2 + shift[1]]])
        images.append(cv2.warpAffine(data["small"][i], A, (DETECT_W, DETECT_H),
                                     flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT))
        if data["present"][i]:
            kp = data["keypoints_px"][i]
            lo, hi = kp.min(axis=0), kp.max(axis=0)
            center_small = ((lo + hi) / 2 + 0.5) / per_small - 0.5
            centers.append(apply_affine(A, center_small[None])[0])
            extents.append(max(float((hi - lo).max()), MIN_EXTENT_PX) * scale)
        else:
            centers.append(np.array([np.nan, np.nan]))
            extents.append(np.nan)
    return np.stack(images), np.array(centers), np.array(extents)


# --- losses -------------------------------------------------------------------------

def keypoint_loss(logits, presence_logit, points_crop, n_positive: int):
    """L1 on soft-argmax coordinates + KL to a Gaussian, for keypoints inside the
    crop; BCE on presence (the first n_positive rows are positives)."""
    pos_logits = logits[:n_positive]
    cells = crop_to_cells(points_crop)
    inside = ((points_crop >= 0) & (points_crop <= CROP_SIZE - 1)).all(dim=-1).float()
    xy, _ = soft_argmax(pos_logits)
    l1 = ((xy - cells).abs().sum(-1) * inside).sum() / inside.sum().clamp(min=1)
    grid = torch.arange(HEATMAP_SIZE, dtype=torch.float32)
    gx = torch.exp(-(grid[None, None, :] - cells[..., 0:1]) ** 2 / (2 * HEATMAP_SIGMA ** 2))
    gy = torch.exp(-(grid[None, None, :] - cells[..., 1:2]) ** 2 / (2 * HEATMAP_SIGMA ** 2))
    target = gy[..., :, None] * gx[..., None, :]
    target = target / target.sum(dim=(-2, -1), keepdim=True).clamp(min=1e-8)
    log_prob = F.log_softmax(pos_logits.flatten(2), dim=-1).view_as(pos_logits)
    ce = -(target * log_prob).sum(dim=(-2, -1))
    kl = (ce * inside).sum() / inside.sum().clamp(min=1)
    labels = torch.zeros(len(presence_logit))
    labels[:n_positive] = 1.0
    bce = F.binary_cross_entropy_with_logits(presence_logit, labels)
    return l1 + KL_WEIGHT * kl + bce, float(l1.detach())


def detector_loss(out, centers_small, extents):
    """CenterNet focal loss on the centre heatmap; L1 on offset and log extent."""
    b, _, h, w = out.shape
    cell = DETECT_STRIDE / (IMAGE_WIDTH / DETECT_W)
    heat = torch.sigmoid(out[:, 0]).clamp(1e-4, 1 - 1e-4)
    target = torch.zeros(b, h, w)
    present = ~torch.isnan(centers_small[:, 0])
    u = (centers_small + 0.5) / cell                       # continuous cell coordinates
    gy, gx = torch.meshgrid(torch.arange(h) + 0.5, torch.arange(w) + 0.5, indexing="ij")
    reg = torch.zeros(())
    n_pos = 0
    for k in torch.nonzero(present).flatten().tolist():
        ix = int(min(max(math.floor(u[k, 0]), 0), w - 1))
        iy = int(min(max(math.floor(u[k, 1]), 0), h - 1))
        target[k] = torch.exp(-((gx - u[k, 0]) ** 2 + (gy - u[k, 1]) ** 2) / (2 * DETECT_SIGMA ** 2))
        target[k, iy, ix] = 1.0
        offset = torch.stack([u[k, 0] - ix - 0.5, u[k, 1] - iy - 0.5])
        log_extent = torch.log(extents[k] / EXTENT_REFERENCE)
        reg = reg + (out[k, 1:3, iy, ix] - offset).abs().sum() + (out[k, 3, iy, ix] - log_extent).abs()
        n_pos += 1
    is_peak = target == 1.0
    pos = -((1 - heat) ** 2 * torch.log(heat))[is_peak].sum()
    neg = -(((1 - target) ** 4) * heat ** 2 * torch.log(1 - heat))[~is_peak].sum()
    n = max(n_pos, 1)
    return (pos + neg) / n + reg / n


# --- training -----------------------------------------------------------------------

def _cosine(step_fraction: float, base: float) -> float:
    return base * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(step_fraction, 1.0))))


def _set_lr(optimizer, fraction: float, base: float) -> None:
    for group in optimizer.param_groups:
        group["lr"] = _cosine(fraction, base)


def train_keypoints(data: dict, minutes: float, seed: int = 0, batch: int = 24,
                    negatives_per_batch: int = 6, position: int = 0, initial: dict | None = None,
                    base_lr: float = 2e-3) -> KeypointNet:
    """Train the keypoint net for ``minutes`` of wall time (from ``initial``
    weights when given)."""
    from tqdm import tqdm

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    present = np.nonzero(data["present"])[0]
    no_hand = np.nonzero(~data["present"])[0]
    negatives = np.arange(len(data["present"]))
    net = KeypointNet()
    if initial is not None:
        net.load_state_dict(initial)
    net = net.to(memory_format=torch.channels_last)
    optimizer = torch.optim.AdamW(net.parameters(), lr=base_lr, weight_decay=1e-4)
    budget, start, step, running = minutes * 60.0, time.perf_counter(), 0, None
    bar = tqdm(total=int(budget), desc="training keypoint net", unit="s", position=position)
    while (elapsed := time.perf_counter() - start) < budget:
        _set_lr(optimizer, elapsed / budget, base_lr)
        crops, points = keypoint_batch(data, rng.choice(present, batch), rng)
        empty = negative_batch(data, negatives, no_hand, negatives_per_batch, rng)
        images = photometric(np.concatenate([crops, empty]), rng)
        logits, presence = net(to_tensor(images).contiguous(memory_format=torch.channels_last))
        loss, l1 = keypoint_loss(logits, presence, torch.from_numpy(points), batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        running = l1 if running is None else 0.98 * running + 0.02 * l1
        step += 1
        bar.n = int(min(time.perf_counter() - start, budget))
        bar.set_postfix(step=step, l1_cells=f"{running:.3f}")
    bar.close()
    print(f"keypoint net: {step} steps ({step * batch} crops) in {time.perf_counter() - start:.0f} s")
    return net.to(memory_format=torch.contiguous_format).eval()


def train_detector(data: dict, minutes: float, seed: int = 0, batch: int = 32,
                   position: int = 1, initial: dict | None = None,
                   base_lr: float = 3e-3) -> HandDetector:
    """Train the full-frame detector for ``minutes`` of wall time (from
    ``initial`` weights when given)."""
    from tqdm import tqdm

    torch.manual_seed(seed + 1)
    rng = np.random.default_rng(seed + 1)
    frames = np.arange(len(data["present"]))
    net = HandDetector()
    if initial is not None:
        net.load_state_dict(initial)
    optimizer = torch.optim.AdamW(net.parameters(), lr=base_lr, weight_decay=1e-4)
    budget, start, step, running = minutes * 60.0, time.perf_counter(), 0, None
    bar = tqdm(total=int(budget), desc="training detector", unit="s", position=position)
    while (elapsed := time.perf_counter() - start) < budget:
        _set_lr(optimizer, elapsed / budget, base_lr)
        images, centers, extents = detector_batch(data, rng.choice(frames, batch), rng)
        out = net(to_tensor(photometric(images, rng)))
        loss = detector_loss(out, torch.from_numpy(centers).float(),
                             torch.from_numpy(extents).float())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        value = float(loss.detach())
        running = value if running is None else 0.98 * running + 0.02 * value
        step += 1
        bar.n = int(min(time.perf_counter() - start, budget))
        bar.set_postfix(step=step, loss=f"{running:.3f}")
    bar.close()
    print(f"detector: {step} steps in {time.perf_counter() - start:.0f} s")
    return net.eval()


def _train_part(args) -> dict:
    """One network in its own process (one torch thread each: two single-thread
    processes share two busy cores far better than one two-thread process)."""
    part, directory, minutes, seed, resume, lr_scale = args
    torch.set_num_threads(1)
    data, _ = split_validation(load_dataset(Path(directory)))
    initial = None
    if resume:
        detector, keypoint_net, _ = load_networks(resume)
        initial = (keypoint_net if part == "keypoints" else detector).state_dict()
    if part == "keypoints":
        net = train_keypoints(data, minutes, seed, position=0, initial=initial,
                              base_lr=2e-3 * lr_scale)
    else:
        net = train_detector(data, minutes, seed, position=1, initial=initial,
                             base_lr=3e-3 * lr_scale)
    return {k: v.clone() for k, v in net.state_dict().items()}


def train_both(directory: Path, minutes: float, seed: int = 0, resume: Path | None = None,
               lr_scale: float = 1.0, parts: tuple = ("keypoints", "detector")) -> tuple:
    """Train the detector and the keypoint net side by side in two processes;
    ``resume`` continues from a weights file (a second stage at ``lr_scale``).
    Only the networks named in ``parts`` are trained; the others keep the
    ``resume`` weights (so a part left out needs ``resume``)."""
    import multiprocessing as mp

    if set(parts) != {"keypoints", "detector"} and not resume:
        raise ValueError(f"train_both: training only {parts} needs resume weights")
    resume = str(resume) if resume else ""
    jobs = [(part, str(directory), minutes, seed, resume, lr_scale) for part in parts]
    with mp.get_context("spawn").Pool(len(jobs)) as pool:
        states = dict(zip(parts, pool.map(_train_part, jobs)))
    detector, keypoint_net = HandDetector(), KeypointNet()
    if len(states) < 2:
        detector, keypoint_net, _ = load_networks(resume)
    if "detector" in states:
        detector.load_state_dict(states["detector"])
    if "keypoints" in states:
        keypoint_net.load_state_dict(states["keypoints"])
    print(f"detector {count_parameters(detector)} parameters, keypoint net "
          f"{count_parameters(keypoint_net)} parameters")
    return detector.eval(), keypoint_net.eval()


def split_validation(data: dict, fraction: float = 0.03):
    n = len(data["present"])
    cut = int(n * (1 - fraction))
    return ({k: v[:cut] for k, v in data.items()}, {k: v[cut:] for k, v in data.items()})
