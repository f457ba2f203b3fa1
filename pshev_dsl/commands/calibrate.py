"""`pshev calibrate`: the DCCS's ADFC/TCRL settings by the calibration rule (compiler/mt/calibrate.py)."""
from __future__ import annotations

import argparse
import sys

from pshev_dsl import outputs

NAME = "calibrate"
HELP = "choose the DCCS's ADFC/TCRL settings on the training drives (never on a study case)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plant", default="ideal", choices=["ideal", "compliant"],
                        help="ideal: writes the record PSHEV.DCCS.Calibration; compliant: the "
                             "scenario PSHEV.Scenarios.ModeTransitionCompliant")
    parser.add_argument("--out", metavar="FILE.pshev",
                        help="where to write it (default: standard output)")
    parser.add_argument("--quiet", action="store_true", help="no line per grid point")


def run(args) -> int:
    from compiler.mt import calibrate as K
    from pshev_dsl.commands.mt import _compiled

    plan = K.PLANS[args.plant]
    show = None if args.quiet else (lambda t: print(t.setting, round(t.jerk_max, 3),
                                                   file=sys.stderr, flush=True))
    trials = K.calibrate(_compiled(plan.model), plan, progress=show)
    text = (K.record_text(trials[0], plan.metric) if args.plant == "ideal"
            else K.compliant_scenario_text(trials[0]))
    if not args.out:
        sys.stdout.write(text)
        return 0
    with outputs.writing(args.out):
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
