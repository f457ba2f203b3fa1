"""Simulation: parameters, initialization, integration with scipy, recording of the outputs.

The integrator is driven step by step through scipy's OdeSolver interface (not solve_ivp), so
that the runtime acts between steps (events.py):
* zero crossings of relations: after each step the crossing functions are checked at the
  step end; a crossing is located on the dense output, the relations are updated there (event
  iteration) and the integrator restarts from the event point;
* time events (relations linear in time): each segment ends exactly at the next one;
* the hybrid half adds sampled clocks: a segment then ends at the next sample, and when only
  held discrete values changed the solver is *extended* (`_extend`: new t_bound, status
  'running', derivative refreshed) instead of restarted; a restart is needed only when the
  continuous state jumps (reinit) or the method cannot continue.
when-clauses, sample(), pre() and discrete equations are refused with a clear message until
that half lands. Outputs are recorded inside the loop, with the relation values of their
segment.

The explicit methods, and all methods on a model with state relations, step at most the
output interval, and the relations are checked at INTERIOR points of each step's dense output
too: a relation that changes twice within one step (a bouncing ball's height going up and
down again, a narrow pulse) would otherwise go unseen.

Method choice (`method=None`, or 'auto'): DOPRI5 when the model has a native form and a back
end compiles it: C (cbackend.py, any size) when a C compiler is found, else numba for at most
NATIVE_AUTO_MAX_LINES lines (numba's compile time grows faster than
the code: a 400-inertia chain would take ~40 s), else LSODA; the statistics say why. DOPRI5
is the Dormand-Prince 5(4) pair (RK45's method) compiled with the model's functions
(native.py, dopri5.py): whole segments run in machine code, and only events, samples and
output buffers come back to Python. It detects stiffness (Hairer's test); under auto a
CVODE trial from there (stiffchoice.py) decides: where CVODE costs less per simulated second
the run is repeated (StiffSwitch; an explicit answer on a stiff model can be off by far more
than the tolerance) with CVODE (cvode.py: SUNDIALS' BDF driven from C on the model's C
library, events handed back as DOPRI5's), else DOPRI5 goes on with a note (lightly damped
modes that the answer must resolve anyway: the compliant plant). Where CVODE cannot run (no
C library or no scikit-sundae) the run is repeated with LSODA, which switches between non-stiff Adams and stiff BDF on its
own and uses the generated Jacobian in its stiff phases; the note says which and why.
`method='DOPRI5'` only notes the stiffness. Explicit methods (DOPRI5, RK45, RK23, DOP853)
never use a Jacobian; CVODE makes its own by difference quotients; BDF, Radau and LSODA get
the generated one (sparse for BDF/Radau when the model is large and sparse; a
constant matrix when it depends on parameters only).
"""
from __future__ import annotations

import math
import time as _time

import numpy as np

from pshev_dsl.diagnostics import SimulationError, UsageError
from compiler.runtime import delays
from compiler.runtime.events import Events
from compiler.runtime.failures import model_failure
from compiler.runtime.initialization import initialize
from compiler.runtime.parameters import knowns as _knowns
from compiler.runtime.progress import Progress
from compiler.runtime.result import Result, Stats
from compiler.runtime.support import lenient

METHODS = ("DOPRI5", "RK45", "RK23", "DOP853", "BDF", "Radau", "LSODA", "CVODE")
STIFF = ("BDF", "Radau", "LSODA")  # scipy's implicit methods
CVODE = "CVODE"  # SUNDIALS CVODE on the C library (cvode.py): auto's stiff method
EXPLICIT = ("DOPRI5", "RK45", "RK23", "DOP853")
NATIVE = "DOPRI5"
DEFAULT_METHOD = "auto"  # DOPRI5 when it can run natively, else LSODA
FALLBACK_METHOD = "LSODA"
NATIVE_AUTO_MAX_LINES = 1200  # auto compiles native code up to this size (~5 s, once)
MAX_OUTPUT_POINTS = 10_000_000
SPARSE_MIN_STATES = 60  # BDF/Radau get a sparse Jacobian from this size if it is sparse
MAX_INIT_EVENT_ITERATIONS = 20
MAX_DELAY_INIT = 20  # initializations until the delayed expressions' start values settle
MIN_VECTOR_OUTPUTS = 8  # fewer buffered output points are evaluated one by one


class StiffSwitch(Exception):
    """Method auto ran DOPRI5 and it detected stiffness at time `t`: run again implicitly."""

    def __init__(self, t: float, native=None, trial=None):
        super().__init__(t)
        self.t, self.native, self.trial = t, native, trial


def simulate(compiled, start=None, stop=None, interval=None, tolerance=None, method=None,
             params=None, progress=None, event_points=False, strict_init=False,
             times=None) -> Result:
    """Simulate a CompiledModel; arguments left None come from its experiment annotation.

    interval defaults to (stop - start)/500, tolerance to 1e-6 (relative; absolute tolerance
    is tolerance times each state's nominal value). `params` maps parameter names to values.
    `progress`: None (a bar on a terminal stderr for runs over ~1 s), False, or True.
    `event_points`: also record each event as two rows at its time (before and after).
    When method auto's DOPRI5 detects stiffness (its answer could then be off by far more
    than the tolerance: Robertson's y1 by 5e-4 at 1e-6), the run is repeated with CVODE (or
    FALLBACK_METHOD and the generated Jacobian where CVODE cannot run), with a note. A
    SimulationError of the run carries the rows computed before it as `.partial` (a Result
    whose stats say partial).
    `strict_init`: an under- or over-determined initial problem is an error (by default it
    is completed with start values, or checked, with a note: compiler/runtime/initialization.py).
    `times`: the result at exactly these instants (increasing, within [start, stop]; stop
    defaults to the last of them), from the integrator's dense output between its own steps
    (the steps are bounded by `interval` as usual, not by these instants); with event_points,
    the event rows too.
    """
    if times is not None:
        times = given_times(times)
        if stop is None and start is None:
            stop = max(float(times[-1]), compiled.experiment[0])
        elif stop is None:
            stop = max(float(times[-1]), float(start))
    opts = _options(compiled, start, stop, interval, tolerance, method)
    if times is not None:
        opts["times"] = _within(times, opts)
    if compiled.event_features:
        raise UsageError(f"model '{compiled.name}' uses {', '.join(compiled.event_features)}; "
                         "the runtime does not execute these hybrid features yet")
    from compiler.codegen.cache import take_notes

    notes: list = take_notes()  # a cache entry compiled again, and why
    try:
        return _simulate(compiled, opts, params, progress, event_points, notes, strict_init)
    except StiffSwitch as stiff:
        stiff_method, why = _stiff_method(stiff.native)
        how = ("CVODE's BDF on the model's C functions" if stiff_method == CVODE else
               f"{FALLBACK_METHOD} and the generated Jacobian{why}")
        trial = (f"; {stiff.trial.text()}" if stiff.trial is not None and stiff_method == CVODE
                 else "")
        notes.append(f"method auto switched to {stiff_method}: {NATIVE} detected "
                     f"stiffness at time {stiff.t:.6g} (its step was limited by stability, "
                     f"not accuracy){trial}, and the run was repeated with {how}")
        opts["method"] = stiff_method
        return _simulate(compiled, opts, params, progress, event_points, notes, strict_init)


def _stiff_method(native) -> tuple:
    """(the method auto repeats a stiff run with, why not CVODE): CVODE where the model has
    a C library and scikit-sundae is installed, else FALLBACK_METHOD (LSODA)."""
    from compiler.runtime import cvode

    problem = cvode.problem(native)
    return (CVODE, "") if not problem else (FALLBACK_METHOD, f" (not CVODE: {problem})")


def _simulate(compiled, opts, params, progress, event_points, notes,
              strict_init=False) -> Result:
    from compiler.runtime import support

    wall = {}
    t_all = _time.perf_counter()
    t = _time.perf_counter()
    support.BRANCH_JUMPS.clear()
    knowns = _knowns(compiled, params)
    with lenient():  # the relations are not settled before initialization
        events, hybrid = _events(compiled, knowns, event_points)
        wall["parameters"] = _time.perf_counter() - t
        t = _time.perf_counter()
        events.strict_init = bool(strict_init)
        history = delays.install(compiled, events, opts)
        for _ in range(MAX_DELAY_INIT):
            if hybrid:
                x0, init_stats = events.initial(compiled, opts["start"])
            else:
                x0, init_stats = initial_state(compiled, events, opts["start"])
            if history is None or not history.start_changed(events, opts["start"], x0):
                break
        else:
            raise SimulationError("the start values of the delayed expressions do not settle "
                                  "(each depends on its own delay at the start time)")
        if history is not None:
            opts["delay_step"] = history.max_step()
            history.set_breakpoints(opts["stop"])
    init_notes = init_stats.pop("init_notes", [])
    events.now = opts["start"]
    events.rebind()  # strictly: a division by zero at the start is an error
    wall["initialization"] = _time.perf_counter() - t
    given = opts.get("times")
    times = output_times(opts["start"], opts["stop"], opts["interval"]) if given is None else \
        np.unique(np.concatenate([[opts["start"]], given, [opts["stop"]]]))
    t = _time.perf_counter()
    notes += [n for n in init_notes if n not in notes]
    from compiler.runtime.progress import NATIVE_ANNOUNCE, phase
    with phase("native compile", lambda: _backend_name(opts.get("native")),
               announce_after=NATIVE_ANNOUNCE):
        opts["native"] = native_functions(compiled, opts, notes)
    from compiler.codegen.cache import take_notes

    notes += [n for n in take_notes() if n not in notes]
    wall["native load"] = _time.perf_counter() - t
    stats = Stats(method=opts["method"], output_points=len(times), notes=notes, **init_stats)
    stats.backend = _backend_name(opts["native"])
    integration = (_hybrid_integration() if hybrid else Integration)(compiled, events, opts,
                                                                     stats, progress)
    if compiled.n_states and not opts["native"]:  # scipy's import (~0.3 s cold): a phase
        t = _time.perf_counter()
        import scipy.integrate  # noqa: F401
        wall["scipy import"] = _time.perf_counter() - t
    t = _time.perf_counter()
    parameters = dict(zip(compiled.parameter_names, knowns))
    names = events.output_names if hybrid else compiled.output_names
    try:
        values = integration.run(x0, times)
    except SimulationError as e:
        e.partial = integration.partial(times, Result, names, stats, parameters,
                                        output_columns(compiled, names))
        raise
    if hybrid:
        times, values = integration.rows(times, values)
    if given is not None:
        times, values = _at_given(times, values, given, events if event_points else None)
        stats.output_points = len(times)
    stats.notes += support.branch_jump_notes()
    wall["integration"] = _time.perf_counter() - t - integration.output_wall
    wall["output"] = integration.output_wall
    wall["total"] = _time.perf_counter() - t_all
    stats.wall = wall
    stats.state_events, stats.time_events = events.state_events, events.time_events
    return Result(times, names, values, stats, parameters, output_columns(compiled, names))


def _events(compiled, knowns, event_points):
    """(the relation bookkeeping of the run, hybrid?)."""
    if compiled.event_layout is None:
        return Events(compiled, knowns), False
    from compiler.runtime.hybrid import Hybrid  # discrete variables, when-clauses, samples

    events = Hybrid(compiled, knowns)
    events.record_events = bool(event_points)
    return events, True


def _hybrid_integration():
    from compiler.runtime.hybrid import HybridIntegration

    return HybridIntegration


def native_functions(compiled, opts, notes):
    """The native model functions for DOPRI5: the model's C library (cbackend.CModel) or
    numba's (rhs, crossings), as PSHEV_BACKEND chooses; or None. Resolves opts['method']
    'auto' (with a note in `notes` when auto does not take the native path)."""
    method = opts["method"]
    if method == CVODE:
        return _cvode_functions(compiled)
    if method not in (DEFAULT_METHOD, NATIVE) or not compiled.n_states:
        if method == DEFAULT_METHOD:
            opts["method"] = FALLBACK_METHOD
        return None
    from compiler.runtime import cbackend, native

    fns, problem = _c_functions(compiled, notes)
    if fns is None and cbackend.backend() != "c":
        problem = native_problem(compiled, method)
    if fns is None and not problem:
        try:
            fns = native.model_functions(compiled)
        except OSError as e:  # the cache directory is not writable
            problem = (f"its native code cannot be written to {native.directory()} ({e}); "
                       "set PSHEV_CACHE to a writable folder")
        except Exception as e:  # numba could not compile the generated code: our bug
            problem = (f"numba could not compile its native code ({type(e).__name__}: "
                       f"{str(e).splitlines()[0] if str(e) else ''}); please report it")
    if fns is None and method == NATIVE:
        raise UsageError(f"the method {NATIVE} runs compiled code, but {problem}; "
                         f"choose another method (such as {FALLBACK_METHOD})")
    if fns is None:
        notes.append(f"method auto chose {FALLBACK_METHOD}: {problem}")
    opts["method"] = NATIVE if fns is not None else FALLBACK_METHOD
    return fns


def _cvode_functions(compiled):
    """The model's C library for method CVODE; a UsageError saying why it cannot run."""
    from compiler.runtime import cvode

    if not compiled.n_states:
        return None
    fns, problem = _c_functions(compiled, [])
    if problem:
        problem = f"it runs on the model's C library, which is not available ({problem})"
    problem = problem or cvode.problem(fns)
    if problem:
        raise UsageError(f"the method {CVODE} cannot run this model: {problem}; choose "
                         f"another method (such as {FALLBACK_METHOD})")
    return fns


def _c_functions(compiled, notes):
    """(the model's C library (cbackend.CModel), '') or (None, why not); a failed build is
    noted when the numba back end may take over."""
    from compiler.runtime import cbackend

    problem = cbackend.problem(compiled)
    if problem:
        return None, problem
    try:
        return cbackend.model_functions(compiled), ""
    except OSError as e:  # the cache directory is not writable
        problem = (f"its C library cannot be written to the cache ({e}); set PSHEV_CACHE "
                   "to a writable folder")
    except cbackend.BuildError as e:
        problem = str(e)
    if cbackend.backend() == "auto":
        notes.append(f"the C back end could not run the model ({problem}); numba runs it")
    return None, problem


def native_problem(compiled, method) -> str:
    """Why the model does not run natively ('' if it can)."""
    from compiler.runtime import cbackend, native

    if not native.available():
        return "numba is not installed (pip install numba)"
    problem = cbackend.model_problem(compiled)
    if problem:
        return problem
    if "_external(" in compiled.native_source:
        return "it calls external C functions, which the C back end runs and numba does not"
    lines = compiled.native_source.count("\n")
    if method == DEFAULT_METHOD and lines > NATIVE_AUTO_MAX_LINES:
        return (f"its native code ({lines} lines) would take long to compile (numba needs "
                f"~5 ms per line, once: the machine code is cached); method {NATIVE} "
                "compiles it")
    return ""


def output_columns(compiled, names) -> tuple:
    """Column of each recorded name: the compiled outputs' columns, then one column per
    name appended by the runtime (the hybrid half's discrete values)."""
    base = tuple(compiled.output_columns) or tuple(range(len(compiled.output_names)))
    width = compiled.n_output_values
    return base + tuple(range(width, width + len(names) - len(base)))


def initial_state(compiled, events: Events, t0: float):
    """Consistent initial states with the relations settled (event iteration at t0)."""
    events.set_initial(True)
    for _ in range(MAX_INIT_EVENT_ITERATIONS):
        x0, init_stats = initialize(compiled, events.fns, t0,
                                    getattr(events, "strict_init", False))
        if not events.set_values(events.evaluate(t0, x0)):
            break
    else:
        raise SimulationError(f"the relations {', '.join(events.c.relation_names)} do not "
                              f"settle at the start time {t0:g}")
    events.set_initial(False)
    events.settle(t0, x0)
    return x0, init_stats


def _options(compiled, start, stop, interval, tolerance, method) -> dict:
    e_start, e_stop, e_interval, e_tol = compiled.experiment
    start = float(e_start if start is None else start)
    stop = float(e_stop if stop is None else stop)
    if not (math.isfinite(start) and math.isfinite(stop)) or stop < start:
        raise UsageError(f"the stop time ({stop:g}) must not be before the start time ({start:g})")
    if interval is None:
        interval = e_interval if e_interval is not None else (stop - start) / 500
    interval = float(interval)
    if stop > start and not interval > 0:
        raise UsageError(f"the output interval must be positive, not {interval:g}")
    if stop > start and (stop - start) / interval > MAX_OUTPUT_POINTS:
        raise UsageError(f"an output interval of {interval:g} s gives more than "
                         f"{MAX_OUTPUT_POINTS} output points; choose a larger one")
    tolerance = float(e_tol if tolerance is None else tolerance)
    if not 0 < tolerance < 1:
        raise UsageError(f"the tolerance must be between 0 and 1, not {tolerance:g}")
    method = _method(method)
    return dict(start=start, stop=stop, interval=interval, tolerance=tolerance,
                method=method, auto=method == DEFAULT_METHOD)


def _method(method) -> str:
    if method is None:
        return DEFAULT_METHOD
    for m in METHODS + (DEFAULT_METHOD,):
        if str(method).lower() == m.lower():
            return m
    raise UsageError(f"unknown integration method '{method}'; choose one of "
                     f"{', '.join(METHODS + (DEFAULT_METHOD,))}")


def max_step(opts, state_relations=()) -> float:
    """The longest step: the output interval, with room for its rounding (a segment of one
    interval between two samples is one step, not one and a sliver). The explicit methods'
    step can grow tenfold at once where the error estimate vanishes (a free flight is a
    parabola), far past a relation that changes twice; the implicit methods' steps grow to
    the whole run there (Radau stepped over three flights of a bouncing ball), so they get
    the bound too when the model has state relations (`state_relations`), and keep their
    long steps on stiff models without. The relations are checked at INTERIOR points of each
    step too (events.py): a relation true for over a quarter of a step is seen."""
    bounded = opts["method"] in EXPLICIT or bool(state_relations)
    step = opts["interval"] * (1 + 1e-6) if bounded else math.inf
    return min(step, opts.get("delay_step", math.inf))


def given_times(times) -> np.ndarray:
    """The instants of simulate(times=...) as an increasing float array, or a UsageError."""
    try:
        arr = np.asarray(times, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise UsageError("the output times must be numbers") from None
    if not arr.size:
        raise UsageError("the output times are empty")
    if not np.all(np.isfinite(arr)):
        raise UsageError("the output times must be finite numbers")
    step = np.diff(arr)
    if np.any(step <= 0):
        k = int(np.argmax(step <= 0))
        raise UsageError(f"the output times must increase: {arr[k + 1]:.17g} (number {k + 2}) "
                         f"follows {arr[k]:.17g}")
    if arr.size > MAX_OUTPUT_POINTS:
        raise UsageError(f"more than {MAX_OUTPUT_POINTS} output times")
    return arr


def _within(times, opts) -> np.ndarray:
    start, stop = opts["start"], opts["stop"]
    if times[0] < start or times[-1] > stop:
        bad = times[0] if times[0] < start else times[-1]
        raise UsageError(f"the output time {bad:.17g} is outside the run from {start:g} to "
                         f"{stop:g}")
    return times


def _at_given(times, values, given, events=None):
    """The rows at the given instants (and the event rows when `events` records them)."""
    keep = np.isin(times, given)
    rows = getattr(events, "event_rows", None) if events is not None else None
    if rows:
        keep |= np.isin(times, [r[0] for r in rows])
    return times[keep], values[keep]


def output_times(start: float, stop: float, interval: float) -> np.ndarray:
    """start, start + interval, ..., with stop itself as the last point."""
    if stop <= start:
        return np.array([start])
    span = stop - start
    k = int(math.floor(span / interval + 1e-9))
    times = start + interval * np.arange(k + 1)
    if times[-1] < stop - 1e-9 * interval:
        times = np.append(times, stop)
    else:
        times[-1] = stop
    return times


def record(outputs, times, states, values, k: int, compiled=None) -> None:
    """Output variables at times[k:k+len(states)] from the states there; a failure names
    the equation when `compiled` (the model of `outputs`) is given."""
    for j, (t, x) in enumerate(zip(times.tolist(), states), start=k):
        try:
            values[j] = outputs(t, x)
        except (ArithmeticError, ValueError) as e:
            prefix = f"evaluating the outputs failed at time {t:.10g}"
            if compiled is None:
                raise SimulationError(f"{prefix}: {e}") from None
            raise model_failure(compiled, e, prefix) from None


class Integration:
    """Steps scipy OdeSolvers (or the native solver) from event to event and records at the
    output points."""

    crossing_eps = 0.0  # |g| below which a relation has not crossed (see hybrid.py)

    def __init__(self, compiled, events: Events, opts, stats: Stats, progress):
        self.c = compiled
        self.events = events
        self.opts = opts
        self.stats = stats
        self.progress = Progress(opts["start"], opts["stop"], progress)
        self.output_wall = 0.0
        self.kept_dopri5 = False  # method auto kept DOPRI5 after a stiffness detection
        events.zeno_interval, events.zeno_stop = opts["interval"], opts["stop"]

    def run(self, x0, times) -> np.ndarray:
        # column-major: each variable's trajectory is contiguous (fast to fill and to read)
        extra = len(getattr(self.events, "output_names", self.c.output_names)) - \
            len(self.c.output_names)
        values = np.empty((len(times), self.c.n_output_values + extra), order="F")
        self.values, self.filled = values, 0  # rows [0, filled) are evaluated (see partial)
        self.buffer = []
        if self.opts.get("native"):
            self.native_out = np.empty((len(times), self.c.n_states))
        from compiler.runtime.support import BRANCHES

        # the loops' branches go with the accepted steps (support.Branches); not natively
        self.branches = self.c.n_states > 0 and not self.opts.get("native") and \
            any(info[0] == "nonlinear" for info in self.c.systems)
        if self.branches:
            BRANCHES.keep()
            self.commit(self.opts["start"], x0)
        self.output(times[:1], np.asarray(x0, dtype=float)[None, :], values, 0)
        try:
            if self.c.n_states == 0:
                self.without_states(times, values)
            else:
                self.segments(np.asarray(x0, dtype=float), times, values)
            self.flush(values)
        finally:
            self.progress.close()
            if self.branches:
                BRANCHES.release()
        return values

    def commit(self, t, x) -> None:
        """The loops' solutions at the accepted point (t, x) become the starts of the next
        step's evaluations (support.Branches)."""
        from compiler.runtime.support import BRANCHES

        try:
            self.events.fns["rhs"](t, np.asarray(x, dtype=float))
        except (ArithmeticError, ValueError) as e:
            raise model_failure(self.c, e, f"evaluating the model failed at time {t:.10g}") \
                from None
        BRANCHES.commit()

    def partial(self, times, result, names, stats, parameters, columns):
        """The Result of the rows recorded before a failure (evaluating what is buffered
        where the model still can be), with a note in its stats that it is partial."""
        try:
            self.flush(self.values)
        except (SimulationError, ArithmeticError, ValueError):
            self.buffer = []
        n = self.filled
        stats.partial = True
        stats.notes.append(f"the result is partial: the run failed after time "
                           f"{times[n - 1] if n else times[0]:.10g} ({n} of {len(times)} "
                           "output points)")
        return result(times[:n], names, self.values[:n], stats, parameters, columns)

    def output(self, times, states, values, k) -> None:
        """Output points are buffered per segment: its relations hold for all of them; with
        the loops' solutions at the start of their step (support.Branches)."""
        from compiler.runtime.support import BRANCHES

        self.buffer.append((k, times, states, BRANCHES.committed))

    def flush(self, values) -> None:
        """Evaluate the buffered output points (numpy over time where the model allows)."""
        if not self.buffer:
            return
        if getattr(self, "branches", False):
            return self.flush_branches(values)
        t0 = _time.perf_counter()
        k = self.buffer[0][0]
        times = np.concatenate([b[1] for b in self.buffer])
        states = np.concatenate([b[2] for b in self.buffer])
        self.buffer = []
        many = self.events.fns["outputs_many"]
        if many is not None and len(times) >= MIN_VECTOR_OUTPUTS:
            block = values[k:k + len(times)]
            with np.errstate(all="ignore"):
                for i, column in enumerate(many(times, states)):
                    block[:, i] = column
            bad = np.flatnonzero(~np.all(np.isfinite(block), axis=1))
            for j in bad.tolist():  # redo point by point: scalar code reports the failure
                record(self.events.fns["outputs"], times[j:j + 1], states[j:j + 1], values,
                       k + j, self.c)
        else:
            record(self.events.fns["outputs"], times, states, values, k, self.c)
        self.filled = max(self.filled, k + len(times))
        self.output_wall += _time.perf_counter() - t0

    def flush_branches(self, values) -> None:
        """flush, point by point, each output point from the loops' solutions of its step."""
        from compiler.runtime.support import BRANCHES

        t0 = _time.perf_counter()
        now, buffer, self.buffer = BRANCHES.committed, self.buffer, []
        try:
            for k, times, states, committed in buffer:
                BRANCHES.use(committed)
                record(self.events.fns["outputs"], times, states, values, k, self.c)
                self.filled = max(self.filled, k + len(times))
        finally:
            BRANCHES.use(now)
        self.output_wall += _time.perf_counter() - t0

    def without_states(self, times, values) -> None:
        empty = np.zeros((1, 0))
        for k in range(1, len(times)):
            self.events.settle(float(times[k]), empty[0], time_event=True)
            self.output(times[k:k + 1], empty, values, k)
            self.flush(values)

    def segments(self, x, times, values) -> None:
        """Integrate from event to event: a segment ends at the next time event or stop."""
        ev, stop = self.events, self.opts["stop"]
        t, k = self.opts["start"], 1
        while t < stop:
            t_end = min(stop, ev.next_time_event(t))
            solver = self.solver(t, x, t_end)
            k, t, x, state_event = self.advance(solver, times, values, k)
            self.count(solver)
            self.flush(values)
            if state_event:
                ev.settle(t, x)
            elif t < stop:
                ev.time_events += 1
                ev.settle(t, x, time_event=True)

    def one_step(self, solver) -> None:
        """One integrator step; a failure is a SimulationError with the time."""
        try:
            message = solver.step()
        except (ArithmeticError, ValueError) as e:
            raise model_failure(self.c, e, "evaluating the model failed after time "
                                f"{solver.t:.10g}") from None
        if solver.status == "failed":
            raise SimulationError(f"the integrator {self.opts['method']} failed at time "
                                  f"{solver.t:.10g}: {message}")
        self.stats.steps += 1

    def advance(self, solver, times, values, k: int):
        """Step to the solver's t_bound or to the first state event: (k, t, x, event?)."""
        if self.opts.get("native"):
            return self.advance_native(solver, times, values, k)
        if self.branches:
            self.commit(solver.t, solver.y)
        while solver.status == "running":
            self.one_step(solver)
            k, hit = self.step_part(solver, solver.t_old, times, values, k)
            if hit is not None:
                return (k, *hit, True)
            if self.branches:
                self.commit(solver.t, solver.y)
        return k, solver.t, np.array(solver.y, dtype=float), False

    def advance_native(self, solver, times, values, k: int):
        """As advance, with the native solver: many steps per call; a relation change comes
        back with its step, which step_part handles as for a scipy solver."""
        from compiler.runtime.native_solver import CROSSED, STIFF

        while solver.status == "running":
            status = solver.run(times, k, self.native_out)
            if solver.j > k:
                self.output(times[k:solver.j], self.native_out[k:solver.j].copy(), values, k)
                k = solver.j
            self.progress.update(solver.t)
            if status == CROSSED:
                k, hit = self.step_part(solver, solver.t_old, times, values, k)
                if hit is not None:
                    return (k, *hit, True)
            elif status == STIFF:
                self.note_stiffness(solver)
        return k, solver.t, np.array(solver.y, dtype=float), False

    def note_stiffness(self, solver) -> None:
        """Under method auto: run again with CVODE or LSODA (StiffSwitch) unless a CVODE
        trial from here (stiffchoice.py) costs more than DOPRI5 goes on costing; else, and
        when DOPRI5 is kept, a note, once per run (the check goes off for the rest of the
        run)."""
        solver.stiff_check = 0
        if self.kept_dopri5:
            return
        if self.opts.get("auto"):
            from compiler.runtime import stiffchoice

            trial = stiffchoice.trial(self, solver)
            if trial.switch:
                raise StiffSwitch(solver.t, self.opts.get("native"), trial)
            self.kept_dopri5 = True
            self.stats.notes.append(f"method auto kept {NATIVE}: it detected stiffness at "
                                    f"time {solver.t:.6g}, but {trial.text()}")
            return
        if not any("stiffness" in n for n in self.stats.notes):
            self.stats.notes.append(f"DOPRI5 detected stiffness at time {solver.t:.6g} (its "
                                    "step was limited by stability, not accuracy); if the "
                                    f"run is slow, try {FALLBACK_METHOD}")

    def step_part(self, solver, a, times, values, k):
        """Events and output points of the solver's last step from time `a` on:
        (k, (t, x) of the first state event or None)."""
        ev, nt = self.events, len(times)
        t, x, dense = solver.t, solver.y, None
        crossed, b = ev.crossed(t, x), t
        if ev.state_relations and t > a:  # a relation that changed and back inside the step
            dense = solver.dense_output()
            inside, b_inside = ev.crossed_inside(dense, a, t)
            if inside:
                crossed, b = inside, b_inside
        if crossed:
            dense = dense or solver.dense_output()
            t = ev.locate(dense, a, b, crossed)
            x = dense(t)
        if self.c.delays and t > a:
            dense = dense or solver.dense_output()
            delays.record(ev, dense, a, t)
        if k < nt and times[k] <= t:
            j = int(np.searchsorted(times, t, side="right"))
            dense = dense or solver.dense_output()
            self.output(times[k:j], dense(times[k:j]).T.reshape(j - k, -1), values, k)
            k = j
        self.progress.update(t)
        return k, ((t, np.array(x, dtype=float)) if crossed else None)

    def count(self, solver) -> None:
        self.stats.steps += getattr(solver, "steps", 0)  # native: counted in the loop
        self.stats.rhs_calls += int(solver.nfev)
        self.stats.jac_calls += int(solver.njev)
        self.stats.lu_decompositions += int(solver.nlu)

    def native_solver(self, t0, x0, t_bound, first_step=None):
        from compiler.runtime.native_solver import NativeSolver

        tol = self.opts["tolerance"]
        if self.opts["method"] == CVODE:
            from compiler.runtime.cvode import CVodeSolver

            return CVodeSolver(self.opts["native"], self.events, t0, x0, t_bound, tol,
                               tol * np.asarray(self.c.state_nominals), first_step,
                               max_step=max_step(self.opts, self.events.state_relations),
                               eps=self.crossing_eps)
        return NativeSolver(self.opts["native"], self.events, t0, x0, t_bound, tol,
                            tol * np.asarray(self.c.state_nominals), first_step,
                            stiff_check=True, eps=self.crossing_eps,
                            max_step=max_step(self.opts, self.events.state_relations))

    def solver(self, t0, x0, t_bound, first_step=None):
        """The native solver, or one of scipy's OdeSolvers."""
        if self.opts.get("native"):
            return self.native_solver(t0, x0, t_bound, first_step)
        return self.scipy_solver(t0, x0, t_bound, first_step)

    def scipy_solver(self, t0, x0, t_bound, first_step=None):
        import scipy.integrate

        method = self.opts["method"]
        tol = self.opts["tolerance"]
        kwargs = dict(rtol=tol, atol=tol * np.asarray(self.c.state_nominals),
                      max_step=max_step(self.opts, self.events.state_relations))
        if first_step:
            kwargs["first_step"] = first_step
        if method in STIFF and self.c.has_jacobian:
            kwargs["jac"] = self.jacobian(method, t0, x0)
        cls = getattr(scipy.integrate, method)
        try:
            return cls(self.events.fns["rhs"], t0, np.array(x0, dtype=float), t_bound, **kwargs)
        except (ArithmeticError, ValueError) as e:
            raise model_failure(self.c, e, f"evaluating the model failed at time {t0:.10g}") \
                from None

    def jacobian(self, method, t0, x0):
        """The generated Jacobian as scipy wants it: a callable, or a constant matrix."""
        n = self.c.n_states
        rows = np.asarray(self.c.jac_rows, dtype=np.intp)
        cols = np.asarray(self.c.jac_cols, dtype=np.intp)
        values = self.events.fns["jac"]
        sparse = (method != "LSODA" and n >= SPARSE_MIN_STATES and len(rows) < 0.1 * n * n)
        if sparse:
            from scipy.sparse import csc_matrix

            def jac(t, x):
                return csc_matrix((values(t, x), (rows, cols)), shape=(n, n))
        else:
            flat = rows * n + cols

            def jac(t, x):
                J = np.zeros(n * n)
                J[flat] = values(t, x)
                return J.reshape(n, n)
        if self.c.jac_constant:
            J = jac(t0, np.asarray(x0, dtype=float))
            return J if method != "LSODA" else (lambda t, x: J)
        return jac


def _extend(solver, t_bound: float) -> None:
    """Let a finished OdeSolver continue to a later t_bound without a restart.

    For the sampled-clock runtime: valid when the right-hand side is unchanged or changed
    only through held discrete values (the derivative at the current point is refreshed).
    """
    solver.t_bound = t_bound
    solver.status = "running"
    if hasattr(solver, "f"):
        solver.f = solver.fun(solver.t, solver.y)


def _backend_name(native) -> str:
    """'C (cc)', 'numba', or '' when the run has no native code."""
    return getattr(native, "name", "numba") if native else ""
