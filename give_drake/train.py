"""Train the flow-matching action-chunk policy on a collected dataset.

    python -m give_drake.train --dataset DIR [DIR ...] --variant give --steps 3000 --out runs/flow_give
                               [--device cpu|cuda] [--batch-size 32] [--lr 3e-4] [--seed 0]
                               [--val-every 250] [--threads N] [--state-noise S] [--cue-lead S]
                               [--color-jitter J] [--set FIELD=JSON ...] [--quiet]

Several ``--dataset`` folders train on their episodes end to end
(``give_drake/datasets/dataset_union.py``).  Variants: baseline, vgp_keypoints,
vgp_ray, give, give_adaptive (the inputs differ, the network does not; see
give_drake/policy/flow/configuration_flow.py).
``--set`` overrides a FlowPolicyConfig field, e.g. ``--set head_size=[48,64]``
or ``--set tau_schedule='"beta"'``.  Rerunning with the same ``--out`` resumes
from ``OUT/checkpoint.pt`` (to a larger ``--steps`` if given).  Everything goes
into ``--out`` (see give_drake/training/train_flow.py).  Bad options exit 2 with
one line naming what is wrong.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import sys
from pathlib import Path


def parse_overrides(items: list[str]) -> dict:
    from give_drake.policy.flow.configuration_flow import FlowPolicyConfig

    fields = {f.name for f in dc.fields(FlowPolicyConfig)}
    values = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in fields:
            raise ValueError(f"--set {item}: expected FIELD=JSON with FIELD one of "
                             f"{', '.join(sorted(fields))}")
        try:
            value = json.loads(text)
        except ValueError:
            raise ValueError(f"--set {item}: the value is not JSON") from None
        values[name] = tuple(value) if isinstance(value, list) else value
    return values


def main(argv=None) -> int:
    from give_drake.policy.flow.configuration_flow import VARIANTS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, nargs="+", required=True,
                        help="one or more collected datasets (their episodes concatenated)")
    parser.add_argument("--variant", default="give", choices=list(VARIANTS))
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--lr", type=float, default=3e-4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--val-every", type=int, default=250)
    parser.add_argument("--threads", type=int, default=0)
    parser.add_argument("--state-noise", type=float, default=0.0,
                        help="training noise on the robot state, in units of its std")
    parser.add_argument("--cue-lead", type=float, default=0.0,
                        help="seconds before each start, while its cue gesture is visible, "
                             "whose frames learn the start's chunk (0: the demonstrations as "
                             "recorded)")
    parser.add_argument("--color-jitter", type=float, default=0.0,
                        help="0..1: recolour the head images in training (hue, saturation, "
                             "brightness), the drawn overlay kept")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=JSON")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)

    from give_drake.datasets.dataset_union import open_datasets
    from give_drake.datasets.lerobot_format import DatasetFormatError
    from give_drake.policy.flow.checkpoint import CheckpointError
    from give_drake.policy.flow.configuration_flow import FlowPolicyConfig
    from give_drake.training.train_flow import TrainError, TrainOptions, check_options, train

    opts = TrainOptions(dataset=args.dataset, out=args.out, variant=args.variant,
                        steps=args.steps, device=args.device, batch_size=args.batch_size,
                        lr=args.lr, seed=args.seed, val_every=args.val_every,
                        checkpoint_every=args.val_every, threads=args.threads, quiet=args.quiet,
                        state_noise=args.state_noise, cue_lead=args.cue_lead,
                        color_jitter=args.color_jitter)
    try:
        config = FlowPolicyConfig(variant=args.variant, **parse_overrides(args.set))
        check_options(opts)
        summary = train(opts, open_datasets(opts.dataset_paths), config)
    except (TrainError, DatasetFormatError, CheckpointError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    final = summary["final"] or {}
    print(f"{summary['steps']} steps in {summary['wall_s']:.0f} s; train loss "
          f"{final.get('train_loss')}, val loss {final.get('val_loss')}; "
          f"weights in {args.out / 'policy.pt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
