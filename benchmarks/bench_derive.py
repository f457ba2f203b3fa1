"""Derivation time of the four stage jerk laws (issue 5 target: under 5 s in total).

    python benchmarks/bench_derive.py [--repeat 3] [--laws]

For each PSHEV.Stages model: the time to load it to its DAE (parse, flatten; not part of the
target) and the time of `derive` itself (phase 1 substitution, differentiation, elimination,
simplification): the first run in this process (sympy's caches cold, what a `pshev derive`
call pays) and the best of --repeat; then the totals. With --laws, also the time of the whole
`pshev derive --stage-laws` package (four derivations, seven solves). Exit status 1 if the
first-run total misses the target.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TARGET_SECONDS = 5.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--laws", action="store_true")
    args = parser.parse_args()

    from compiler.symbolic import derive
    from pshev_dsl import api
    from pshev_dsl.commands.derive import STAGE_LAWS

    knowns = {stage: kn for stage, _, kn, solve in STAGE_LAWS if solve is None}
    print(f"{'stage':<11}{'equations':>10}{'load (s)':>10}{'first (s)':>11}{'best (s)':>10}"
          f"{'level':>7}")
    total = total_best = 0.0
    for stage, kn in knowns.items():
        t0 = time.perf_counter()
        dae = api.load(f"PSHEV.Stages.{stage}").dae()
        load = time.perf_counter() - t0
        runs = []
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            law = derive(dae, "der(vehicle.a)", kn)
            runs.append(time.perf_counter() - t0)
        total += runs[0]
        total_best += min(runs)
        print(f"{stage:<11}{len(dae.equations):>10}{load:>10.3f}{runs[0]:>11.3f}"
              f"{min(runs):>10.3f}{law.level:>7}")
    verdict = "met" if total < TARGET_SECONDS else "MISSED"
    print(f"{'total':<11}{'':>10}{'':>10}{total:>11.3f}{total_best:>10.3f}   "
          f"target < {TARGET_SECONDS:g} s: {verdict}")
    if args.laws:
        from pshev_dsl.commands.derive import stage_laws_text
        t0 = time.perf_counter()
        stage_laws_text()
        print(f"--stage-laws package (cold models): {time.perf_counter() - t0:.3f} s")
    return 0 if total < TARGET_SECONDS else 1


if __name__ == "__main__":
    sys.exit(main())
