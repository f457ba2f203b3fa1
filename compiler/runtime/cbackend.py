"""The C back end: a model's native functions and the DOPRI5 loop as one shared library.

The C text of the model functions (compiler/codegen/emit_c.py, from the same native text the
numba back end compiles) is compiled with the system's C compiler and linked with the loop
(runtime/c/dopri5.c, compiled once to `<cache>/c/loop_<key>.o`) into
`<cache>/c/pshev_<key>.so`; the keys hash the C texts, the flags and the compiler (its
resolved path, size and time stamp). The library is loaded with ctypes (about a
millisecond: no numba, sympy or scipy). The compiler is `$CC` (split like a shell word
list), else the first of cc, gcc, clang on PATH, else `python -m ziglang cc` when the
optional `ziglang` package is installed (pip install 'pshev[c]').

Which back end runs DOPRI5 (`PSHEV_BACKEND`, or `pshev simulate --backend`): `auto` (the
default) C when a compiler is found, else numba; `c` C only (an error without a compiler);
`numba` the numba back end only. `CModel` gives NativeSolver (native_solver.py) the same
integrate/locate/dense_eval functions as the numba loop (dopri5.py), so the runtime drives
both alike.

A shared library runs code when loaded, so one is loaded only when it and its folders (up to
the cache directory) belong to the user and are not writable by group or others
(cache.untrusted); else it is built again in a private temporary folder, with a note.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import sys
from pathlib import Path

import numpy as np

BACKENDS = ("auto", "c", "numba")
WORK_ROWS = 14
FLAGS = ("-O1", "-std=c99", "-fPIC", "-ffp-contract=off")  # the model functions
LOOP_FLAGS = ("-O2", "-std=c99", "-fPIC", "-ffp-contract=off",  # the loops, once
              "-Werror=implicit-function-declaration")
BUILD_TIMEOUT = 600.0  # seconds
_LOOP = Path(__file__).resolve().parent / "c" / "dopri5.c"
_EVENTS = Path(__file__).resolve().parent / "c" / "hybrid.c"  # the event loop, once
_RELATIONS = Path(__file__).resolve().parent / "c" / "relations.c"


def loop_source(path: Path) -> bytes:
    """An integration loop's C text (dopri5.c, cvode.c) with the relation checks they share
    (relations.c) in front."""
    return _RELATIONS.read_bytes() + path.read_bytes()
_LOADED: dict = {}  # key -> CModel (per process)
_COMPILER: dict = {}  # $CC -> the compiler found (argv, tag) or None, once per process


class BuildError(Exception):
    """The C back end cannot run this model (no compiler, or the build failed)."""


def backend() -> str:
    """The requested back end (PSHEV_BACKEND: auto, c or numba)."""
    from pshev_dsl.diagnostics import UsageError

    value = os.environ.get("PSHEV_BACKEND", "auto").strip().lower() or "auto"
    if value not in BACKENDS:
        raise UsageError(f"PSHEV_BACKEND={value!r} is not a back end; choose one of "
                         f"{', '.join(BACKENDS)}")
    return value


def compiler() -> tuple[list, str] | None:
    """(argv of the C compiler, a tag naming its build) or None when there is none."""
    cc = os.environ.get("CC", "")
    if cc not in _COMPILER:
        _COMPILER[cc] = _find_compiler()
    return _COMPILER[cc]


def _find_compiler():
    cc = os.environ.get("CC", "").strip()
    if cc:
        argv = shlex.split(cc)
        path = shutil.which(argv[0])
        return (argv, _tag(path, argv)) if path else None
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path], _tag(path, [name])
    import importlib.util

    if importlib.util.find_spec("ziglang") is not None:
        spec = importlib.util.find_spec("ziglang")
        where = Path(spec.origin).parent if spec.origin else None
        zig = where / "zig" if where else None
        return [sys.executable, "-m", "ziglang", "cc"], _tag(str(zig) if zig else "", ["zig"])
    return None


def _tag(path, argv) -> str:
    """The compiler's identity for the cache key: resolved path, size, time stamp, argv."""
    try:
        real = os.path.realpath(path)
        st = os.stat(real)
        return f"{' '.join(argv)}|{real}|{st.st_size}|{st.st_mtime_ns}"
    except (OSError, TypeError):
        return " ".join(argv)


def problem(compiled) -> str:
    """Why the model does not run on the C back end ('' if it can)."""
    if backend() == "numba":
        return "PSHEV_BACKEND=numba"
    if compiler() is None:
        return ("no C compiler was found (set CC, install cc, gcc or clang, or "
                "pip install ziglang)")
    return model_problem(compiled)


def model_problem(compiled) -> str:
    """Why the model cannot run in compiled code on either back end ('' if it can)."""
    if not compiled.native_source:
        return f"the model has no native form: {compiled.native_problem}"
    layout = compiled.event_layout
    if layout is not None and layout.assertion_messages:
        return "its assert() equations are checked after every step, in Python"
    if getattr(compiled, "delays", ()):
        return "its delay() values come from a history kept in Python (runtime/delays.py)"
    return ""


def model_functions(compiled) -> "CModel":
    """The loaded C library of a model (built on first use); BuildError if it cannot be."""
    found = compiler()
    if found is None:
        raise BuildError("no C compiler was found")
    argv, tag = found
    loop, events = loop_source(_LOOP), _EVENTS.read_bytes()
    loop_key = _digest(loop, tag, " ".join(LOOP_FLAGS))
    links = _external_links(compiled.native_source)
    events_key = _digest(events, tag, " ".join(LOOP_FLAGS))
    hybrid = compiled.event_layout is not None
    key = _digest(_c_version(), compiled.native_source, loop_key, " ".join(FLAGS), *links,
                  *((_ev_version(), events_key, compiled.source) if hybrid else ()))
    hit = _LOADED.get(key)
    if hit is not None:
        return hit
    folder = _folder()
    lib = folder / f"pshev_{key}.so"
    text = None
    if not lib.exists():
        objects = []
        for src, k in ((loop, loop_key), *(((events, events_key),) if hybrid else ())):
            obj = folder / f"loop_{k}.o"
            if not obj.exists():
                _compile(argv, [*LOOP_FLAGS, "-c"], src, ".c", folder, obj)
            objects.append(str(obj))
        text = _model_text(compiled)
        if hybrid:
            text += _event_text(compiled)
        _compile(argv, [*FLAGS, "-shared"], text.encode(), ".c", folder, lib,
                 [*objects, *links[:-1], "-lm"])
    model = CModel(ctypes.CDLL(str(lib)), argv, _knowns_read(compiled.native_source),
                   compiled.n_states, len(compiled.relation_slots))
    if hybrid:
        model.events = EventLoop(model.lib, compiled)
    _LOADED[key] = model
    return model


def _external_links(native_source: str) -> list:
    """The -I/-L/-l flags of the model's external functions, then their libraries' time
    stamps (part of the key only); a library that is missing is a BuildError."""
    from compiler.codegen.emit_c import external_specs

    specs = external_specs(native_source)
    if not specs:
        return [""]  # as below, without importing runtime/external.py
    from compiler.runtime import external

    for spec in specs:
        why = external.problem(spec)
        if why:
            raise BuildError(f"external function '{spec['qualname']}': {why}")
    return [*external.link_flags(specs), ";".join(external._stamps(s) for s in specs)]


def _ev_version() -> str:
    from compiler.codegen.emit_c_events import EV_VERSION

    return EV_VERSION


def _event_text(compiled) -> str:
    """The C form of the model's event code, or stubs saying why there is none (its events
    then stay in Python)."""
    from compiler.codegen.emit_c import Unsupported
    from compiler.codegen.emit_c_events import EventC

    try:
        ev = EventC(compiled.source)
        return ev.source(bind_freevars(compiled)) + \
            'const char *pshev_ev_problem(void) { return ""; }\n' + \
            f"int64_t pshev_ev_n_locals(void) {{ return {len(ev.locals)}; }}\n"
    except (Unsupported, SyntaxError, RecursionError) as e:
        why = str(e)
    except Exception as e:  # a bug of the translator: the events stay in Python
        why = f"the event code's translation failed ({type(e).__name__}: {e}); please report it"
    why = why.replace("\\", "/").replace('"', "'").replace("\n", " ")[:200]
    stubs = [f"int64_t pshev_ev_{n}(void) {{ return 1; }}" for n in
             ("bind", "conditions", "discrete", "capture", "outputs", "time_events")]
    return "\n".join(stubs) + f'\nconst char *pshev_ev_problem(void) {{ return "{why}"; }}\n' \
        + "int64_t pshev_ev_n_locals(void) { return 0; }\n"


def bind_freevars(compiled) -> tuple:
    """The names of the inner bind's closure (what bind_parameters computed once)."""
    outer = compiled.namespace()["bind_parameters"].__code__
    inner = [c for c in outer.co_consts if getattr(c, "co_name", "") == "bind"]
    return inner[0].co_freevars if len(inner) == 1 else ()


def _knowns_read(native_source: str) -> int:
    """How many entries of the knowns array k the native functions read."""
    import re

    return max((int(i) + 1 for i in re.findall(r" = k\[(\d+)\]", native_source)), default=0)


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else str(p).encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def _c_version() -> str:
    from compiler.codegen.emit_c import C_VERSION

    return C_VERSION


def _model_text(compiled) -> str:
    from compiler.codegen.emit_c import Unsupported, c_source

    try:
        return c_source(compiled.native_source)
    except Unsupported as e:
        raise BuildError(f"its native code has no C form ({e})") from None


def _folder() -> Path:
    """`<cache>/c`, or a private temporary folder (with a note) when it is not trusted."""
    from compiler.codegen.cache import cache_dir, make_dir, note, untrusted, untrusted_files

    folder = cache_dir() / "c"
    make_dir(folder)
    bad = untrusted(folder) or untrusted_files(folder)
    if not bad:
        return folder
    if not _PRIVATE:
        import atexit

        import tempfile

        _PRIVATE.append(Path(tempfile.mkdtemp(prefix="pshev-c-")))
        atexit.register(shutil.rmtree, _PRIVATE[0], True)
    note(f"C code is not loaded from the cache ({bad}); built it again in {_PRIVATE[0]}")
    return _PRIVATE[0]


_PRIVATE: list = []


def _compile(argv, flags, text: bytes, suffix, folder: Path, target: Path, extra=()) -> None:
    """Compile `text` to `target` (written atomically); the source is kept beside it."""
    import subprocess  # here, not at the top: a warm run builds nothing
    import tempfile

    fd, src = tempfile.mkstemp(dir=folder, prefix="build-", suffix=suffix)
    with os.fdopen(fd, "wb") as f:
        f.write(text)
    tmp = src[:-len(suffix)] + target.suffix
    cmd = [*argv, *flags, "-o", tmp, src, *extra]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired) as e:
        _remove(src, tmp)
        raise BuildError(f"the C compiler could not run ({e})") from None
    if done.returncode != 0:
        _remove(src, tmp)
        first = (done.stderr or done.stdout).strip().splitlines()[:3]
        raise BuildError("the C compiler failed on the generated code (please report it): "
                         + " | ".join(first))
    os.replace(tmp, target)
    os.replace(src, target.with_suffix(suffix))


def _remove(*paths) -> None:
    for p in paths:
        try:
            os.unlink(p)
        except OSError:
            pass


_P = ctypes.c_void_p
_D = ctypes.c_double
_I = ctypes.c_int64


def _ptr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


class _Pointers:
    """Data addresses of the arrays passed on every call (work, info, atol, the output
    buffer...): looking one up costs ~1 us of the ~8 that numpy's interface does. Each entry
    holds its array, so its id cannot be reused while it is cached; the table is emptied
    when it grows past LIMIT (a new state array per event)."""

    LIMIT = 64

    def __init__(self):
        self.table: dict = {}

    def __call__(self, a: np.ndarray) -> int:
        hit = self.table.get(id(a))
        if hit is not None and hit[0] is a:
            return hit[1]
        if a.dtype != np.float64 and a.dtype != np.int64 or not a.flags.c_contiguous:
            raise TypeError("the C back end takes C-contiguous float64 or int64 arrays")
        if len(self.table) >= self.LIMIT:
            self.table.clear()
        ptr = _ptr(a)
        self.table[id(a)] = (a, ptr)
        return ptr


class CModel:
    """A loaded model library: the loop functions of NativeSolver, with the model's own
    rhs and crossings inside (`functions` is (None, None): nothing to pass)."""

    functions = (None, None)
    WORK_ROWS = WORK_ROWS

    def __init__(self, lib, argv, n_knowns: int, n_states: int, n_relations: int):
        self.lib, self.loop, self.n_knowns = lib, self, n_knowns
        self.n_states, self.n_relations = n_states, n_relations
        self.name = f"C ({Path(argv[0]).name if len(argv) == 1 else ' '.join(argv[-2:])})"
        f = lib.pshev_integrate
        f.restype = _I
        f.argtypes = [_D, _P, _I, _D, _P, _D, _P, _D, _D, _P, _I, _I, _P, _P, _I, _P, _I,
                      _P, _D, _I, _I, _P, _P, _I]
        self._integrate = f
        f = lib.pshev_locate
        f.restype = _D
        f.argtypes = [_P, _I, _D, _D, _P, _P, _P, _I, _I, _I, _D, _D]
        self._locate = f
        for name in ("pshev_eval_rhs", "pshev_eval_crossings"):
            f = getattr(lib, name)
            f.restype = _I
            f.argtypes = [_D, _P, _P, _P]
        self._rhs, self._crossings = lib.pshev_eval_rhs, lib.pshev_eval_crossings
        self._p = _Pointers()
        self._watch = None

    def integrate(self, rhs, crossings, t, x, t_bound, k, rtol, atol, h, hmax, times, j, out,
                  frozen, watch, ops, eps, max_steps, stiff_check, work, info) -> int:
        """dopri5.integrate's contract (rhs and crossings are the library's own: ignored).
        x, k, atol, times, out, frozen, watch, ops, work and info must be C-contiguous
        (float64; frozen, watch, ops int64); x is advanced in place."""
        p, n = self._p, x.shape[0]
        _check_float(x, k, atol, times, out, work, info)
        _check_int(frozen, watch, ops)
        if n != self.n_states or atol.shape[0] != n or work.shape != (WORK_ROWS, n) or \
                out.shape[1:] != (n,) or out.shape[0] < times.shape[0] or \
                info.shape[0] < 11 or frozen.shape[0] < max(1, self.n_relations) or \
                ops.shape != frozen.shape or k.shape[0] < self.n_knowns:
            raise ValueError("the C back end's arrays do not fit the model")
        if self._watch is not watch:  # checked once per array: the relations it names exist
            if watch.shape[0] and not 0 <= watch.min() <= watch.max() < frozen.shape[0]:
                raise ValueError("the watched relations do not exist")
            self._watch = watch
        return self._integrate(t, p(x), n, t_bound, p(k), rtol, p(atol), h, hmax, p(times),
                               times.shape[0], j, p(out), p(frozen), frozen.shape[0],
                               p(watch), watch.shape[0], p(ops), eps, max_steps, stiff_check,
                               p(work), p(info), info.shape[0])

    def locate(self, crossings, work, t_old, h, k, g, y, index, frozen, op, a, b) -> float:
        """dopri5.locate's contract."""
        _check(work, k, g, y)
        self._fits(y, k, g)
        if work.shape != (WORK_ROWS, self.n_states) or not 0 <= index < self.n_relations:
            raise ValueError("the C back end's arrays do not fit the model")
        return self._locate(_ptr(work), work.shape[1], t_old, h, _ptr(k), _ptr(g), _ptr(y),
                            int(index), int(frozen), int(op), float(a), float(b))

    def _fits(self, x, k, g=None) -> None:
        _fits_model(self, x, k, g)

    @staticmethod
    def dense_eval(work, t_old, h, ts):
        """States at the times ts from the dense rows of the last step (as dopri5's)."""
        theta = ((np.asarray(ts, dtype=float).reshape(-1) - t_old) / h)[:, None]
        theta1 = 1.0 - theta
        r = np.asarray(work)[:5]
        return r[0] + theta * (r[1] + theta1 * (r[2] + theta * (r[3] + theta1 * r[4])))

    def rhs(self, t, x, k, dx) -> int:
        """One call of the model's C rhs (for checks): dx := d(states)/dt."""
        _check(x, k, dx)
        self._fits(x, k)
        if dx.shape[0] < self.n_states:
            raise ValueError("dx is shorter than the state vector")
        return self._rhs(float(t), _ptr(x), _ptr(k), _ptr(dx))

    def crossings(self, t, x, k, g) -> int:
        _check(x, k, g)
        self._fits(x, k, g)
        return self._crossings(float(t), _ptr(x), _ptr(k), _ptr(g))


def _fits_model(model, x, k, g=None) -> None:
    if x.shape[0] != model.n_states or k.shape[0] < model.n_knowns or (
            g is not None and g.shape[0] < model.n_relations):
        raise ValueError("the C back end's arrays do not fit the model")


def _check_float(*arrays) -> None:
    for a in arrays:
        if a.dtype != np.float64:
            raise TypeError("the C back end takes float64 arrays")


def _check(*arrays) -> None:
    for a in arrays:
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            raise TypeError("the C back end takes C-contiguous float64 arrays")


def _check_int(*arrays) -> None:
    for a in arrays:
        if a.dtype != np.int64 or not a.flags.c_contiguous:
            raise TypeError("the C back end takes C-contiguous int64 index arrays")


class EventLoop:
    """A hybrid model's event loop in its library (runtime/c/hybrid.c): time events (sample
    clocks, time relations) handled in C; `problem` says why it cannot run ('' if it can)."""

    DONE, CROSSED, BUDGET, STIFF, BAIL, OUTPUT_FAILED = 0, 1, 2, 3, 4, -4

    def __init__(self, lib, compiled):
        self.c = compiled
        problem = lib.pshev_ev_problem
        problem.restype = ctypes.c_char_p
        self.problem = problem().decode()
        f = lib.pshev_hybrid_run
        f.restype = _I
        f.argtypes = [_P, _P, _I, _P, _I, _P, _P, _P, _P, _P, _P, _P, _P, _P, _P, _I, _P, _P,
                      _D, _P, _D, _D, _I, _I, _P, _P, _P, _I, _P, _I, _P, _P, _P, _P]
        self._run = f
        self.freevars = bind_freevars(compiled) if not self.problem else ()
        n_locals = lib.pshev_ev_n_locals
        n_locals.restype = _I
        self.n_locals = int(n_locals())

    def layout(self, ev) -> np.ndarray:
        """The int64 layout array of hybrid.c (its enum and field order)."""
        c, L, nd = self.c, ev.layout, len(ev.knowns)
        clocks = [s for slots in ev.clock_slots for s in slots]
        first = np.cumsum([0] + [len(s) for s in ev.clock_slots]).tolist()
        marks = []
        for group in (L.sensitive, c.relation_slots, L.pre_readers):
            m = [0] * nd
            for s in group:
                m[s] = 1
            marks += m
        n_reinit = c.source.count("r.append((")  # the reinit actions of the event code
        head = [len(c.relation_slots), len(L.bound_slots), len(L.discrete_slots),
                len(L.pre_pairs), len(L.capture_slots), len(L.when_branches),
                sum(L.when_branches), len(ev.clocks), len(clocks), int(bool(L.acyclic)),
                c.n_output_values, self.n_locals, len(ev.fns["native_knowns"]()),
                n_reinit + 1, c.source.count("m.append(") + 1]
        ops = {"<": 0, "<=": 1, ">": 2, ">=": 3}
        body = [*c.relation_slots, *[ops[o] for o in c.relation_ops],
                *[int(bool(v)) for v in c.relation_is_time], *L.bound_slots,
                *L.discrete_slots, *[p for p, _ in L.pre_pairs], *[v for _, v in L.pre_pairs],
                *L.capture_slots, *L.when_branches, *first, *clocks, *marks]
        return np.array(head + body, dtype=np.int64)

    def closure(self, ev) -> np.ndarray:
        """P: the values of the run's bind closure (parameters and what depends on them);
        ValueError when one is not a number (the event loop then stays in Python)."""
        binder = ev.binder
        if binder.__code__.co_freevars != self.freevars:
            raise ValueError("the bind closure is not the one the C code was built for")
        values = []
        for name, cell in zip(self.freevars, binder.__closure__ or ()):
            v = cell.cell_contents
            if isinstance(v, (bool, int, float, np.floating, np.integer)):
                values.append(float(v))
            elif name in ("_singular", "SYSTEMS") or callable(v):
                values.append(0.0)
            else:
                raise ValueError(f"the bind closure holds '{name}', which is not a number")
        return np.array(values or [0.0])

    def run(self, L, P, state, solver, times, native_out, values, S) -> int:
        """One call of pshev_hybrid_run (see hybrid.c); `state` holds the arrays it updates."""
        p = _ptr
        x, d = solver.y, state["d"]
        if x.dtype != np.float64 or not x.flags.c_contiguous or values.dtype != np.float64 \
                or not values.flags.f_contiguous or native_out.shape != (len(times), len(x)):
            raise ValueError("the C event loop's arrays do not fit the model")
        return self._run(p(L), p(x), len(x), p(d), len(d), p(P), p(state["B"]), p(state["K"]),
                         p(state["cond_pre"]), p(state["cond"]), p(state["bound_values"]),
                         p(state["clock_start"]), p(state["clock_interval"]),
                         p(state["clock_k"]), p(times), len(times), p(native_out), p(values),
                         solver.rtol, p(solver.atol), solver.max_step, solver.eps,
                         STEPS_PER_CALL, solver.stiff_check, p(solver.work), p(solver.info),
                         p(solver.frozen), solver.frozen.shape[0], p(solver.watch),
                         solver.watch.shape[0], p(solver.ops), p(state["zeno_times"]),
                         p(state["zeno_counts"]), p(S))


STEPS_PER_CALL = 4000
