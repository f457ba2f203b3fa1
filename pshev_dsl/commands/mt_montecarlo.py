"""`pshev mt --monte-carlo N`: the Table 3 Monte Carlo (compiler/mt/montecarlo.py) on Dask."""
from __future__ import annotations

import json
import sys

from pshev_dsl.diagnostics import UsageError


def add_arguments(parser) -> None:
    from pshev_dsl.commands.sweep import add_dask_arguments

    parser.add_argument("--monte-carlo", type=int, metavar="N",
                        help="a Monte Carlo of Table 3: N samples of slope, persons and "
                             "estimate errors (drawn with --seed), each run with every "
                             "--strategy on Dask; |jerk| max per strategy as montecarlo*.csv "
                             "and fig_montecarlo.png")
    add_dask_arguments(parser)


def check_options(args) -> None:
    """--monte-carlo draws its own cases: the options that choose others are refused."""
    if args.monte_carlo < 1:
        raise UsageError(f"--monte-carlo needs at least 1 sample (got {args.monte_carlo})")
    clash = [o for o, on in (("--all", args.all), ("--dste", args.dste),
                             ("--speeds", args.speeds), ("--jset-sweep", args.jset_sweep),
                             ("--gain-sweep", args.gain_sweep),
                             ("--case", args.case != "nominal")) if on]
    if clash:
        raise UsageError(f"--monte-carlo draws its own cases; it does not combine with "
                         f"{', '.join(clash)}")


def run_monte_carlo(args, compiled, overrides) -> int:
    from compiler.mt import cases as C
    from compiler.mt import montecarlo as MC
    from pshev_dsl import outputs
    from pshev_dsl.commands.sweep import progress_of

    strategies = [1, 2, 3] if args.strategy == "all" else [C.STRATEGY_IDS[args.strategy]]
    specs = MC.specs(MC.draws(args.monte_carlo, args.seed), strategies, args.jset, overrides)
    rows = MC.run(compiled, specs, start=args.start, stop=args.stop,
                  method=args.method,
                  arms_window=args.arms_window, workers=args.workers,
                  scheduler=args.scheduler, processes=not args.threads,
                  progress=progress_of(args))
    samples, stats = MC.per_sample(rows), MC.summary(rows)
    with outputs.writing(args.out):
        files = MC.write_tables(rows, samples, stats, args.out)
        if not args.no_figures:
            files.append(MC.figure(rows, args.out))
    for r in rows:
        if r["error"]:
            print(f"pshev mt: sample {r['sample']} {r['strategy']} failed: {r['error']}",
                  file=sys.stderr)
    if args.json:
        print(json.dumps({"summary": [s.__dict__ for s in stats], "samples": samples,
                          "ordered": sum(s["ordered"] for s in samples), "files": files},
                         indent=2, default=float))
    else:
        print(MC.text(stats, samples))
        print(f"wrote {len(files)} file(s) to {args.out}/")
    return 0
