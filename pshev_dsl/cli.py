"""The `pshev` command: check, flatten, simulate, and the subcommands in pshev_dsl/commands/.

A user mistake is printed as `file:line:col: error: message` with the source line and a caret,
and ends with exit status 2; nothing a user can do wrong ends in a Python traceback.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time

from pshev_dsl.diagnostics import PshevError, SimulationError, UsageError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors follow our format and exit status
        self.print_usage(sys.stderr)
        print(f"pshev: error: {message}", file=sys.stderr)
        sys.exit(2)


def _add_target(p):
    p.add_argument("target", help="a .pshev file or a qualified class name on the library path")
    p.add_argument("--model", help="the class to use when the file has several")


def _simulate_options(p):
    p.add_argument("--start", type=float, help="start time (default: experiment annotation or 0)")
    p.add_argument("--stop", type=float, help="stop time (default: experiment annotation or 1)")
    p.add_argument("--interval", type=float, help="output interval")
    p.add_argument("--tolerance", type=float, help="relative tolerance of the integrator")
    p.add_argument("--method", help="auto (default: DOPRI5 if the model compiles natively, "
                   "else LSODA), DOPRI5 (compiled, numba), RK45, RK23, DOP853, BDF, Radau "
                   "or LSODA")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable)")
    p.add_argument("--out", help="write the result as CSV to this file")
    p.add_argument("--vars", nargs="+", metavar="PATTERN", help="glob patterns of variables")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no notes")
    p.add_argument("--stats", action="store_true", help="print solver statistics")
    p.add_argument("--event-points", action="store_true",
                   help="also record each event instant (a row before and a row after it)")
    p.add_argument("--no-cache", action="store_true", help="recompile even if cached")
    _strict_init(p)


def _strict_init(p):
    p.add_argument("--strict-init", action="store_true",
                   help="refuse under- or over-determined initial conditions (by default the "
                        "start values of free states fill them, and redundant ones are "
                        "checked, with a note: docs/initialization.md)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pshev", description="Compile and simulate .pshev models.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("check", help="parse and analyse models; report problems")
    p.add_argument("files", nargs="+")
    p.add_argument("--model", help="check only this class")
    _strict_init(p)
    p = sub.add_parser("flatten", help="print the flat model")
    _add_target(p)
    p = sub.add_parser("simulate", help="simulate a model and write the result")
    _add_target(p)
    _simulate_options(p)
    for mod in _plugin_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(plugin=mod)
    return parser


def _plugin_modules() -> list:
    import pshev_dsl.commands as pkg
    mods = []
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"pshev_dsl.commands.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return mods


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if getattr(args, "plugin", None) is not None:
            return args.plugin.run(args)
        return {"check": cmd_check, "flatten": cmd_flatten, "simulate": cmd_simulate}[
            args.command](args)
    except PshevError as err:
        print(err.render(), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pshev: interrupted", file=sys.stderr)
        return 130


def cmd_check(args) -> int:
    from compiler.runtime.initialization import is_initialization_note
    from pshev_dsl import api
    from pshev_dsl.library import Library
    status = 0
    for file in args.files:
        stored = Library().add_file(file)
        names = [args.model] if args.model else api.find_candidates(stored)
        for name in names:
            try:
                m = api.load(file, name)
                causal, dae = m.causal(), m.dae()
                start = dae.experiment.start_time
                res = m.simulate(start=start, stop=start, progress=False,  # the initial problem
                                 strict_init=args.strict_init)
                print(f"{file}: {m.qualname}: ok ({len(dae.equations)} equations, "
                      f"{len(causal.states)} states, consistent initial values)")
                for note in filter(is_initialization_note, res.stats.notes):
                    print(f"  note: {note}")
            except PshevError as err:
                print(err.render(), file=sys.stderr)
                status = 2
        if not names:
            print(f"{file}: parsed (no model or block to analyse)")
    return status


def cmd_flatten(args) -> int:
    from compiler.flatten.printer import print_flat
    from pshev_dsl import api
    print(print_flat(api.load(args.target, args.model).flat()))
    return 0


def cmd_simulate(args) -> int:
    from pshev_dsl import api
    params = dict(_param(p) for p in args.param)
    t0 = time.perf_counter()
    model = api.load(args.target, args.model)
    compiled = model.compiled(use_cache=not args.no_cache)
    t_compile = time.perf_counter() - t0
    progress = None if not args.quiet else False
    try:
        res = model.simulate(start=args.start, stop=args.stop, interval=args.interval,
                             tolerance=args.tolerance, method=args.method,
                             params=params or None, progress=progress,
                             event_points=args.event_points,
                             strict_init=args.strict_init)
    except SimulationError as err:  # the rows up to the failure, marked partial
        partial = getattr(err, "partial", None)
        if partial is not None:
            _write(partial, args, " (partial: the run failed, see the error below)")
        raise
    _write(res, args, "")
    if args.stats:
        print(f"compile: {t_compile:.3f} s ({compiled.name})", file=sys.stderr)
        for line in res.stats.lines():
            print(line, file=sys.stderr)
    elif not args.quiet:  # what the runtime chose or noticed (a fallback, stiffness)
        for note in res.stats.notes:
            print(f"note: {note}", file=sys.stderr)
    return 0


def _write(res, args, what: str) -> None:
    """The result as CSV to --out (with a line saying so) or to stdout."""
    if args.out:
        res.to_csv(args.out, args.vars)
        print(f"wrote {args.out} ({len(res.time)} points){what}", file=sys.stderr)
    else:
        res.to_csv(sys.stdout, args.vars)


def _param(text: str):
    name, sep, value = text.partition("=")
    if not sep:
        raise UsageError(f"--param needs NAME=VALUE, got '{text}'")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise UsageError(f"--param {name}: '{value}' is not a number") from None


if __name__ == "__main__":
    sys.exit(main())
