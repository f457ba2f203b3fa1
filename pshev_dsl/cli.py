"""The `pshev` command: check, flatten, simulate, and the subcommands in pshev_dsl/commands/.

A user mistake is printed as `file:line:col: error: message` with the source line and a caret,
and ends with exit status 2; nothing a user can do wrong ends in a Python traceback.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from pshev_dsl import outputs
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
    p.add_argument("--times", metavar="FILE|LIST",
                   help="the result at exactly these instants (a file: one a line, or CSV "
                   "with time first; or a list 0.1,0.25,...), from the integrator's dense "
                   "output; --stop defaults to the last; with --event-points the events too")
    p.add_argument("--tolerance", type=float, help="relative tolerance of the integrator")
    p.add_argument("--method", help="auto (default: DOPRI5 if the model compiles natively, "
                   "else LSODA; CVODE when DOPRI5 detects stiffness and a CVODE trial is "
                   "cheaper), DOPRI5 (compiled: C "
                   "or numba), CVODE (SUNDIALS BDF on the C back end: pip install "
                   "'pshev[stiff]'), RK45, RK23, DOP853, BDF, Radau or LSODA")
    p.add_argument("--backend", choices=("auto", "c", "numba"),
                   help="what runs DOPRI5: auto (default: C when a C compiler is found, "
                   "else numba), c or numba (sets PSHEV_BACKEND for the run)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable); a structural one (an array "
                   "size, a condition, Evaluate=true) recompiles the model for its value, "
                   "and so does NAME.start, the start value of a variable (x.start=2)")
    p.add_argument("--input", metavar="FILE.csv",
                   help="drive top-level inputs from a CSV file: a header 'time,u,...', then "
                   "rows; linear between rows, held outside them")
    p.add_argument("--out", help="write the result to this file: the Dymola/OpenModelica "
                   "result layout if it ends in .mat, else CSV")
    p.add_argument("--vars", nargs="+", metavar="PATTERN", help="glob patterns of variables")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no notes")
    progress_option(p)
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


def progress_option(p):
    p.add_argument("--progress", action="store_true",
                   help="show the compile phases (parse, flatten, DAE, structure, codegen, "
                        "native compile) on standard error even when it is not a terminal "
                        "(by default they are shown on a terminal only; --quiet: never)")


def _phase_mode(args):
    """--quiet: no phases; --progress: phases; else phases on a terminal."""
    if getattr(args, "quiet", False):
        return False
    return True if getattr(args, "progress", False) else None


EXIT_CODES = """exit status:
  0    success
  1    standard output was closed early (a pipe into `head`): output cut short; or an
       internal error (a traceback: please report it)
  2    a user error: bad options, a model that does not parse, flatten or analyse, a run
       that fails (`file:line:col: error: ...` or `pshev: error: ...` on standard error)
  130  interrupted (Ctrl-C)"""


BUILTIN = ("check", "flatten", "simulate")


def build_parser(plugins: bool = True) -> argparse.ArgumentParser:
    """The whole command line; without `plugins`, only the built-in commands (a run of one of
    them need not import the modules of pshev_dsl/commands)."""
    from pshev_dsl import __version__
    parser = _Parser(prog="pshev", description="Compile and simulate .pshev models.",
                     epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"pshev {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("check", help="parse and analyse models; report problems")
    p.add_argument("files", nargs="+", metavar="FILE|CLASS",
                   help="a .pshev or .mo file, or a qualified class name on the library path "
                   "(a package: every class in it)")
    p.add_argument("--model", help="check only this class")
    p.add_argument("--units", action="store_true",
                   help="also report equations whose units do not agree (notes)")
    _strict_init(p)
    p = sub.add_parser("flatten", help="print the flat model")
    _add_target(p)
    p = sub.add_parser("simulate", help="simulate a model and write the result")
    _add_target(p)
    _simulate_options(p)
    for mod in _plugin_modules() if plugins else ():
        p = sub.add_parser(mod.NAME, help=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(plugin=mod)
    return parser


def _plugin_modules() -> list:
    import importlib
    import pkgutil

    import pshev_dsl.commands as pkg
    mods = []
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"pshev_dsl.commands.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return mods


BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def one_blas_thread() -> None:
    """numpy's OpenBLAS on one thread unless the user chose (OpenBLAS reads these variables
    when numpy is imported): pshev's matrices are small (Newton steps of initialization),
    and the extra threads cost a command ~25 ms of CPU to start and spin after each call."""
    if not any(os.environ.get(v) for v in BLAS_THREADS):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"


def main(argv=None) -> int:
    one_blas_thread()
    words = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(plugins=not words or words[0] not in BUILTIN).parse_args(words)
    from compiler.runtime.progress import show_phases
    show_phases(_phase_mode(args))
    try:
        return _dispatch(args)
    finally:
        show_phases(None)  # the API after a command: phases on a terminal only


def _dispatch(args) -> int:
    try:
        if getattr(args, "plugin", None) is not None:
            return args.plugin.run(args)
        status = {"check": cmd_check, "flatten": cmd_flatten, "simulate": cmd_simulate}[
            args.command](args)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        return status
    except PshevError as err:
        print(err.render(), file=sys.stderr)
        return 2
    except BrokenPipeError:  # `pshev flatten M | head`: the reader has gone; stop quietly
        _silence_stdout()
        return 1
    except KeyboardInterrupt:
        print("pshev: interrupted", file=sys.stderr)
        return 130


def _silence_stdout() -> None:
    """Point standard output at /dev/null, so that Python's flush at exit does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass  # not a real file (captured output): nothing to flush at exit


def cmd_check(args) -> int:
    """Each file: every non-partial model and block in it is flattened, analysed and (when it
    has no unconnected top-level inputs) initialised; the other classes are checked where they
    are used.  Errors are printed and the check goes on with the next class or file."""
    status = 0
    for file in args.files:
        try:
            check = _check_name if _is_class_name(file) else _check_file
            status = max(status, check(file, args.model, args.strict_init, args.units))
        except PshevError as err:
            print(err.render(), file=sys.stderr)
            status = 2
    return status


def _check_file(file: str, model, strict_init: bool = False, units: bool = False) -> int:
    from pshev_dsl import api
    from pshev_dsl.library import Library
    library = Library()
    stored = library.add_file(file)
    as_library = stored.within is not None or _on_path(file, library.paths)
    names = [model] if model else api.find_candidates(stored)
    part = _part_named(library, stored, model) if model else None
    if part is not None:  # a connector, partial class, package, ...: its declarations
        status = _check_declarations(library, [part], set())
        print(f"{file}: {_what_was_checked_by_kind(0, [part])}")
        return status
    shown: set = set()
    status = max([0] + [_check_one(lambda n=n: api.load(file, n), f"{file}: ", as_library,
                                   strict_init, units, shown) for n in names])
    if not model:
        if as_library:
            status = max(status, _check_declarations(library, _other_classes(stored), shown))
        print(f"{file}: {_what_was_checked(stored, len(names))}")
    return status


def _check_one(load, prefix: str, as_library: bool, strict_init: bool, units: bool,
               shown: set) -> int:
    """Check one model or block (`load()` gives it): its line, or its error (then 2)."""
    try:
        m = load()
        print(f"{prefix}{_check_class(m, as_library, strict_init)}")
    except PshevError as err:
        print(err.render(), file=sys.stderr)
        shown.add(err.render())
        return 2
    if units:
        _check_units(m)
    return 0


def _loaded_with(m, library):
    m._library = library
    return m


def _check_units(m) -> None:
    """The unit check's notes for one checked class (compiler/units.py)."""
    from compiler.units import check_units
    try:
        notes = check_units(m.flat())
    except PshevError:
        return  # a library class that does not flatten on its own: nothing to check
    for note in notes:
        print(note.render())
    print(f"{m.qualname}: units: {len(notes) or 'no'} note{'s' * (len(notes) != 1)}")


def _part_named(library, stored, model: str):
    """(qualified name, kind) of the class `--model` names in a file if it is not a model or
    block to check on its own, else None."""
    prefix = f"{stored.within}." if stored.within else ""
    for qname, kind in _other_classes(stored):
        if qname in (model, prefix + model) or qname.endswith("." + model):
            return qname, kind
    return None


def _other_classes(stored) -> list:
    """[(qualified name, kind)] of the classes of a file that are not checked on their own."""
    from pshev_dsl.api import file_classes
    return [(q, "partial class" if cls.partial else cls.kind) for q, cls in file_classes(stored)
            if cls.partial or cls.kind not in ("model", "block")]


def _is_class_name(target: str) -> bool:
    """A dotted Modelica name that is not a file: `PSHEV.Plant`, `Modelica.Blocks`."""
    import re
    return not os.path.exists(target) and not target.endswith((".pshev", ".mo")) and \
        re.fullmatch(r"\.?[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", target) is not None


def _check_name(name: str, model, strict_init: bool = False, units: bool = False) -> int:
    """A class on the library path, checked as a library class: a model or block on its own;
    a package, every model and block in it (in package.order), the rest where they are used;
    a connector, record, partial class, ...: its declarations are resolved."""
    from pshev_dsl import api
    from pshev_dsl.library import Library
    library = Library()
    name = name.lstrip(".")
    if model:
        name = f"{name}.{model}"
    if library.lookup(name) is None:
        api.load(name)._resolve()  # the error, with its 'did you mean'
    simulatable, others = _library_classes(library, name)
    shown: set = set()
    status = max([0] + [_check_one(lambda q=q: _loaded_with(api.load(q), library), "", True,
                                   strict_init, units, shown) for q in simulatable])
    status = max(status, _check_declarations(library, others, shown))
    print(f"{name}: {_what_was_checked_by_kind(len(simulatable), others)}")
    return status


def _library_classes(library, name: str):
    """(the non-partial models and blocks, [(qualified name, kind) of the other classes]) in
    the class `name` and the classes inside it, in package order."""
    simulatable, others = [], []
    stack = [name]
    while stack:
        qname = stack.pop(0)
        cls = library.lookup(qname)
        if cls is None:
            continue
        if cls.kind in ("model", "block") and not cls.partial:
            simulatable.append(qname)
        else:
            others.append((qname, "partial class" if cls.partial else cls.kind))
        if cls.kind == "package":
            stack[:0] = library.children(qname)
    return simulatable, others


def _check_declarations(library, classes, shown: set) -> int:
    """Resolve the base classes and component types of each class not checked on its own;
    an error already printed (`shown`) is not printed again."""
    from compiler.flatten import check_declarations
    status = 0
    for qname, _ in classes:
        try:
            check_declarations(library, qname)
        except PshevError as err:
            text = err.render()
            if text not in shown:
                print(text, file=sys.stderr)
                shown.add(text)
            status = 2
    return status


def _what_was_checked_by_kind(n_checked: int, others) -> str:
    counts: dict = {}
    for _, kind in others:
        counts[kind] = counts.get(kind, 0) + 1
    return _checked_phrase(n_checked, counts, "declarations resolved of")


def _on_path(file: str, roots) -> bool:
    from pathlib import Path
    path = Path(file).resolve()
    return any(path.is_relative_to(Path(r).resolve()) for r in roots)


def _check_class(m, as_library: bool, strict_init: bool = False) -> str:
    """Check one model or block; what was found, in words.  A class of a library file (one
    with `within`, or on the library path) is checked as a part: unconnected inputs, connectors
    that get their equations where the class is used, and parameters given there are not
    errors (it must still be balanced)."""
    try:
        return _check_model(m, skip_inputs=as_library, strict_init=strict_init)
    except PshevError as err:
        reason = _as_part(m, err) if as_library else None
        if reason is None:
            raise
        return f"{m.qualname}: ok as a library class ({reason})"


def _check_model(m, skip_inputs: bool, strict_init: bool = False) -> str:
    causal, dae = m.causal(), m.dae()
    found = f"{len(dae.equations)} equations, {len(causal.states)} states"
    inputs = [v.name for v in m.flat().variables if v.top_input]
    if inputs and skip_inputs:  # its inputs get values only where it is used
        shown = ", ".join(inputs[:4]) + (", ..." if len(inputs) > 4 else "")
        return (f"{m.qualname}: ok ({found}; initial values not checked: unconnected "
                f"input{'s' * (len(inputs) > 1)} {shown})")
    start = dae.experiment.start_time
    from compiler.runtime.initialization import is_initialization_note
    res = m.simulate(start=start, stop=start, progress=False,  # the initial problem
                     strict_init=strict_init)
    notes = "".join(f"\n  note: {n}" for n in filter(is_initialization_note, res.stats.notes))
    return f"{m.qualname}: ok ({found}, consistent initial values){notes}"


def _as_part(m, err) -> str | None:
    """Why `err` is no error for a library class, or None if it is one."""
    from pshev_dsl.diagnostics import (ArraySizeError, InitializationError, ModifierError,
                                       SimulationError, StructureError)
    if isinstance(err, ModifierError) and "has no value" in err.message:
        return f"not analysed on its own: {err.message.split(':')[0]}, to be given where it is used"
    from compiler.flatten.clocks import CLOCKED_WHERE_USED
    if isinstance(err, StructureError) and CLOCKED_WHERE_USED in err.message:
        return ("a clocked block: its clock comes from its connectors where it is used, "
                "not analysed on its own")
    if isinstance(err, ArraySizeError) and err.message.endswith("out of bounds 1..0"):
        return ("not analysed on its own: it indexes an array that is empty by default (a "
                "table to be given where it is used)")
    connectors = _unconnected_flow_owners(m)
    singular = isinstance(err, StructureError) and "structurally singular" in err.message
    if connectors and (singular or isinstance(err, InitializationError)):
        n = len(m.dae().equations)
        return (f"{n} equations, balanced; the flows of {', '.join(connectors)} are set where "
                "it is connected")
    boundary = _boundary_names(m, err, connectors)
    if boundary:
        verb = "gets its value" if len(boundary) == 1 else "get their values"
        return f"not analysed on its own: {', '.join(boundary)} {verb} where it is connected"
    if connectors and isinstance(err, SimulationError) and "at time " in err.message:
        return (f"not analysed on its own: its initial point needs the connections of "
                f"{', '.join(connectors)} ({err.message.split(':')[0]})")
    return None


def _unconnected_flow_owners(m) -> list:
    flows = [e.origin for e in m.flat().equations
             if e.text.startswith("unconnected flow:") and e.origin.count(".") == 1]
    return sorted({o.split(".")[0] for o in flows})


def _boundary_names(m, err, connectors) -> list:
    """The variables a singular or under-determined class leaves open, when every one of
    them is on its boundary (a top-level input or output, or a variable of a connector whose
    flows are connected where it is used); else []."""
    import re

    from pshev_dsl.diagnostics import StructureError
    if not isinstance(err, StructureError) or not (
            "under-determined" in err.message or "structurally singular" in err.message):
        return []
    names = re.findall(r"`([^`]+)`", err.message.partition("nothing determines")[2])
    top = {v.name: v for v in m.flat().variables if "." not in v.name}
    on_edge = [n for n in names if (n in top and top[n].causality in ("input", "output"))
               or n.split(".")[0] in connectors]
    return names if names and on_edge == names else []


def _what_was_checked(stored, n_checked: int) -> str:
    """'3 models and blocks checked; not on their own: 2 partial classes, 1 connector'."""
    from pshev_dsl import ast
    counts: dict = {}

    def visit(cls):
        if cls.partial or cls.kind not in ("model", "block"):
            kind = "partial class" if cls.partial else cls.kind
            counts[kind] = counts.get(kind, 0) + 1
        for el in cls.elements:
            if isinstance(el, ast.ClassDef):
                visit(el)

    for cls in stored.classes:
        visit(cls)
    return _checked_phrase(n_checked, counts, "checked only where used:")


def _checked_phrase(n_checked: int, counts: dict, what: str) -> str:
    others = ", ".join(f"{n} {k}{'es' if k.endswith('s') and n > 1 else 's' * (n > 1)}"
                       for k, n in sorted(counts.items()))
    head = f"{n_checked} model{'s' * (n_checked != 1)}/block{'s' * (n_checked != 1)} checked"
    return head + (f"; {what} {others}" if others else "")


def cmd_flatten(args) -> int:
    from compiler.flatten.printer import print_flat
    from pshev_dsl import api
    print(print_flat(api.load(args.target, args.model).flat()))
    return 0


def cmd_simulate(args) -> int:
    from pshev_dsl import api
    params = dict(_param(p) for p in args.param)
    inputs = None
    if args.input:
        from pshev_dsl.inputs import read_csv
        inputs = read_csv(args.input)
    if args.out:
        outputs.check_file(args.out)
    if args.backend:
        os.environ["PSHEV_BACKEND"] = args.backend
    given = None
    if getattr(args, "times", None):
        from pshev_dsl.inputs import read_times
        given = read_times(args.times)
    t0 = time.perf_counter()
    model = api.load(args.target, args.model)
    compiled = model.compiled(use_cache=not args.no_cache)
    t_compile = time.perf_counter() - t0
    progress = None if not args.quiet else False
    try:
        res = model.simulate(start=args.start, stop=args.stop, interval=args.interval,
                             tolerance=args.tolerance, method=args.method,
                             params=params or None, inputs=inputs, progress=progress,
                             event_points=args.event_points,
                             strict_init=args.strict_init, times=given)
    except SimulationError as err:  # the rows up to the failure, marked partial
        partial = getattr(err, "partial", None)
        if partial is not None:
            _write(partial, args, " (partial: the run failed, see the error below)", model)
        raise
    _write(res, args, "", model)
    if args.stats:
        print(f"compile: {t_compile:.3f} s ({compiled.name})", file=sys.stderr)
        for line in res.stats.lines():
            print(line, file=sys.stderr)
    elif not args.quiet:  # what the runtime chose or noticed (a fallback, stiffness)
        for note in res.stats.notes:
            print(f"note: {note}", file=sys.stderr)
    return 0


def _write(res, args, what: str, model=None) -> None:
    """The result to --out (.mat, else CSV; with a line saying so) or as CSV to stdout."""
    if args.out:
        mat = args.out.lower().endswith(".mat")
        texts = model.descriptions() if mat and model is not None else None
        with outputs.writing(args.out):
            if mat:
                res.save(args.out, args.vars, texts)
            else:
                from compiler.runtime import resultfiles
                res.to_csv(args.out, args.vars)
                units = resultfiles.write_units(args.out, res.select(args.vars), res.units)
                what += f"; units in {units}" if units else ""
        print(f"wrote {args.out} ({len(res.time)} points){what}", file=sys.stderr)
    else:  # a closed pipe is handled in main()
        res.to_csv(sys.stdout, args.vars)


def _param(text: str):
    name, sep, value = text.partition("=")
    if not sep:
        raise UsageError(f"--param needs NAME=VALUE, got '{text}'")
    if value.strip() in ("true", "false"):
        return name.strip(), value.strip() == "true"
    try:
        return name.strip(), float(value)
    except ValueError:
        raise UsageError(f"--param {name}: '{value}' is not a number, true or false") from None


if __name__ == "__main__":
    sys.exit(main())
