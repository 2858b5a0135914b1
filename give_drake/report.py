"""Rebuild an evaluate folder's report.md and plots from its results.json, or
compare several folders (one sweep per VGP mode or per block) in one report.

    python -m give_drake.report DIR
    python -m give_drake.report DIR1 DIR2 ... --out COMPARE_DIR [--labels A,B,...]

With ``--labels``, each folder's episodes are one method of that name; naming a flow
variant (baseline, vgp_keypoints, vgp_ray, give) puts the paper's numbers beside it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from give_drake.evaluation.report import write_comparison, write_report_from_results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m give_drake.report",
                                     description="Rebuild report.md and plots from results.json.")
    parser.add_argument("out_dir", type=Path, nargs="+", help="evaluate output folder(s)")
    parser.add_argument("--out", type=Path, default=None,
                        help="with several folders: where the merged results.json and report go")
    parser.add_argument("--title", default="GIVE evaluation: comparison")
    parser.add_argument("--labels", default=None,
                        help="comma-separated method names, one per folder (with --out)")
    args = parser.parse_args(argv)
    if len(args.out_dir) > 1 and args.out is None:
        print("error: several folders need --out (where the comparison is written)", file=sys.stderr)
        return 2
    if args.labels and args.out is None:
        print("error: --labels needs --out (labels name the methods of a comparison)", file=sys.stderr)
        return 2
    try:
        if args.out is None:
            path = write_report_from_results(args.out_dir[0])
        else:        # merge_results names the folder it cannot read
            labels = args.labels.split(",") if args.labels else None
            path = write_comparison(args.out, args.out_dir, args.title, labels)
    except (OSError, ValueError) as e:
        message = str(e) if args.out else f"{args.out_dir[0]}: cannot read results.json ({e})"
        print(f"error: {message}", file=sys.stderr)
        return 2
    print(f"report written to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
