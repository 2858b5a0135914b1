"""Render station images of generated people and train the hand detector and keypoint net.

    python -m give_drake.train_hand [--frames N] [--minutes M] [--out FILE] [--resume FILE]

The training set (generated people from ``give_drake.training.participants``)
and the loops are ``give_drake.training.hand_data`` and
``give_drake.training.hand_training``.  The fp16 weights and their
``weights_manifest.json`` entry go into a new run folder
(``runs/train_hand-<time>/`` by default; replacing the shipped weights takes an
explicit ``--out models/hand_net.pt``); at the end they are scored on frames of
the held-out grid's smallest and largest hands (``give_drake.bench.hand``).

A far-hand fine-tune of the keypoint net alone (the detector keeps its weights):

    python -m give_drake.train_hand --frames 8000 --seed 6 --resume models/hand_net.pt \
        --lr-scale 0.2 --minutes 45 --parts keypoints --far-hand-fraction 0.75 \
        --actor-pose-fraction 0.75 --held-pose-fraction 0.6
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from give_drake.common.records import new_run_dir
from give_drake.perception.hand_net import (CROP_SCALE, CROP_SIZE, DETECT_H, DETECT_W,
                                            HEATMAP_SIZE, load_networks, save_weights)
from give_drake.common.weights_manifest import MANIFEST_NAME, WeightsFileError
from give_drake.training.hand_data import HandDataConfig, build_dataset
from give_drake.training.hand_training import train_both
from give_drake.training.participants import TRAINING_SEEDS

PROGRAM = "python -m give_drake.train_hand"
DEFAULT_OUT_SHOWN = "runs/train_hand-<time>/hand_net.pt"


def parse_args(argv=None) -> argparse.Namespace:
    defaults = HandDataConfig()
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--frames", type=int, default=defaults.num_frames,
                        help="station renders in the training set")
    parser.add_argument("--workers", type=int, default=defaults.workers,
                        help="rendering processes")
    parser.add_argument("--minutes", type=float, default=20.0, help="training wall time")
    parser.add_argument("--seed", type=int, default=0,
                        help="data and training seed (worker w renders training people from "
                             "seed 1000 seed + w)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT_SHOWN,
                        help=f"weights file to write (its folder gets {MANIFEST_NAME}); "
                             "replacing the shipped weights takes --out models/hand_net.pt")
    parser.add_argument("--resume", type=Path, default=None,
                        help="continue training from this weights file")
    parser.add_argument("--lr-scale", type=float, default=1.0,
                        help="learning-rate multiplier (e.g. 0.2 for a resumed stage)")
    parser.add_argument("--far-hand-fraction", type=float, default=defaults.far_hand_fraction,
                        help="share of the scripted actors that hold the hand far (appendix C)")
    parser.add_argument("--actor-pose-fraction", type=float,
                        default=defaults.actor_pose_fraction,
                        help="share of the poses from the scripted actor's timeline (the rest random)")
    parser.add_argument("--held-pose-fraction", type=float, default=None,
                        help="share of the actor poses that hold pointing or the open palm "
                             "(default: the six timeline segments alike, 1/3)")
    parser.add_argument("--parts", choices=("both", "keypoints", "detector"), default="both",
                        help="networks to train; with --resume the other keeps its weights")
    parser.add_argument("--eval-frames", type=int, default=48,
                        help="held-out grid frames rendered for the final report (0: none)")
    args = parser.parse_args(argv)
    if str(args.out) == DEFAULT_OUT_SHOWN:
        args.out = new_run_dir("train_hand-") / "hand_net.pt"
    return args


def check_args(args) -> None:
    """Bad input before any rendering: WeightsFileError / ValueError, one line."""
    if not 0 <= args.seed * 1000 + args.workers - 1 < TRAINING_SEEDS.stop:
        raise ValueError(f"--seed {args.seed}: worker seeds must stay in the training range "
                         f"[0, {TRAINING_SEEDS.stop})")
    for name in ("frames", "workers"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not args.minutes > 0 or not args.lr_scale > 0:
        raise ValueError("--minutes and --lr-scale must be > 0")
    for name in ("far_hand_fraction", "actor_pose_fraction", "held_pose_fraction"):
        value = getattr(args, name)
        if value is not None and not 0.0 <= value <= 1.0:
            raise ValueError(f"--{name.replace('_', '-')} must be in [0, 1], "
                             f"got {value}")
    if args.parts != "both" and args.resume is None:
        raise ValueError(f"--parts {args.parts} needs --resume (the other network's weights)")
    if args.resume is not None:
        load_networks(args.resume)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        check_args(args)
    except (WeightsFileError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    config = HandDataConfig(num_frames=args.frames, workers=args.workers, seed=args.seed,
                            far_hand_fraction=args.far_hand_fraction,
                            actor_pose_fraction=args.actor_pose_fraction,
                            held_pose_fraction=args.held_pose_fraction)
    directory = build_dataset(config)
    parts = ("keypoints", "detector") if args.parts == "both" else (args.parts,)
    detector, keypoint_net = train_both(directory, args.minutes, seed=args.seed,
                                        resume=args.resume, lr_scale=args.lr_scale, parts=parts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"crop_scale": CROP_SCALE, "crop_size": CROP_SIZE, "heatmap_size": HEATMAP_SIZE,
            "detect_size": [DETECT_W, DETECT_H], "frames": int(config.num_frames),
            "minutes": float(args.minutes), "data": directory.name,
            "resumed_from": str(args.resume or ""), "trained": list(parts),
            "far_hand_fraction": config.far_hand_fraction,
            "actor_pose_fraction": config.actor_pose_fraction,
            "held_pose_fraction": config.held_pose_fraction}
    save_weights(args.out, detector, keypoint_net, meta)
    print(f"weights written to {args.out} ({args.out.stat().st_size / 1e6:.2f} MB) with their "
          f"entry in {args.out.parent / MANIFEST_NAME}")
    if args.eval_frames > 0:
        from give_drake.bench.hand import evaluate_learned_quick
        print(evaluate_learned_quick(args.out, args.eval_frames))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
