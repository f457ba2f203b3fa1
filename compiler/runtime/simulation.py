"""Simulation: parameters, initialization, integration with scipy, recording of the outputs.

The integrator is driven step by step through scipy's OdeSolver interface (not solve_ivp), so
that the hybrid half can act between steps without restarting from scratch:
* zero crossings: after each step, evaluate the event functions at the step end, locate a
  sign change inside the step on the solver's dense output, handle the event at the root, and
  restart from the event point (relations stay frozen in the knowns vector between events);
* time events and sampled clocks: each `Segment` ends at the next time event; the solver is
  *extended* past a segment end (`_extend`: new t_bound, status 'running', derivative
  refreshed) when only discrete values held constant between samples changed, and restarted
  only when the continuous state jumped (reinit) or the method cannot continue.
Today there is one segment [start, stop] and no event functions; models with events are
refused with a clear message until the event runtime lands.

Method choice (`method=None`): LSODA. It switches between non-stiff Adams and stiff BDF on its
own and uses the generated Jacobian in its stiff phases, which suits drivetrains that mix
soft and very stiff compliances. Explicit methods (RK45, RK23, DOP853) never use a Jacobian;
BDF, Radau and LSODA get the generated one (sparse for BDF/Radau when the model is large and
sparse; a constant matrix when it depends on parameters only).
"""
from __future__ import annotations

import math
import time as _time

import numpy as np

from pshev_dsl.diagnostics import SimulationError, UsageError
from compiler.runtime.initialization import initialize
from compiler.runtime.parameters import knowns as _knowns
from compiler.runtime.progress import Progress
from compiler.runtime.result import Result, Stats

METHODS = ("RK45", "RK23", "DOP853", "BDF", "Radau", "LSODA")
STIFF = ("BDF", "Radau", "LSODA")
DEFAULT_METHOD = "LSODA"
MAX_OUTPUT_POINTS = 10_000_000
SPARSE_MIN_STATES = 60  # BDF/Radau get a sparse Jacobian from this size if it is sparse


def simulate(compiled, start=None, stop=None, interval=None, tolerance=None, method=None,
             params=None, progress=None) -> Result:
    """Simulate a CompiledModel; arguments left None come from its experiment annotation.

    interval defaults to (stop - start)/500, tolerance to 1e-6 (relative; absolute tolerance
    is tolerance times each state's nominal value). `params` maps parameter names to values.
    `progress`: None (a bar on a terminal stderr for runs over ~1 s), False, or True.
    """
    wall = {}
    t_all = _time.perf_counter()
    opts = _options(compiled, start, stop, interval, tolerance, method)
    if compiled.has_events:
        raise UsageError(f"model '{compiled.name}' has events (relations, when-clauses or "
                         "samples); the event runtime is not available yet")
    t = _time.perf_counter()
    knowns = _knowns(compiled, params)
    fns = compiled.bind(knowns)
    wall["parameters"] = _time.perf_counter() - t
    t = _time.perf_counter()
    x0, init_stats = initialize(compiled, fns, opts["start"])
    wall["initialization"] = _time.perf_counter() - t
    times = output_times(opts["start"], opts["stop"], opts["interval"])
    stats = Stats(method=opts["method"], output_points=len(times), **init_stats)
    t = _time.perf_counter()
    states = Integration(compiled, fns, opts, stats, progress).run(x0, times)
    wall["integration"] = _time.perf_counter() - t
    t = _time.perf_counter()
    values = record(fns["outputs"], times, states, len(compiled.output_names))
    wall["output"] = _time.perf_counter() - t
    wall["total"] = _time.perf_counter() - t_all
    stats.wall = wall
    parameters = dict(zip(compiled.parameter_names, knowns))
    return Result(times, compiled.output_names, values, stats, parameters)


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
    return dict(start=start, stop=stop, interval=interval, tolerance=tolerance,
                method=_method(method))


def _method(method) -> str:
    if method is None:
        return DEFAULT_METHOD
    for m in METHODS:
        if str(method).lower() == m.lower():
            return m
    raise UsageError(f"unknown integration method '{method}'; choose one of {', '.join(METHODS)}")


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


def record(outputs, times, states, width: int) -> np.ndarray:
    """Every output variable at every output point (from the states there)."""
    values = np.empty((len(times), width))
    for k, (t, x) in enumerate(zip(times.tolist(), states)):
        try:
            values[k] = outputs(t, x)
        except (ArithmeticError, ValueError) as e:
            raise SimulationError(f"evaluating the outputs failed at time {t:.10g}: {e}") from None
    return values


class Integration:
    """Steps a scipy OdeSolver over [start, stop] and samples its dense output."""

    def __init__(self, compiled, fns, opts, stats: Stats, progress):
        self.c = compiled
        self.fns = fns
        self.opts = opts
        self.stats = stats
        self.progress = Progress(opts["start"], opts["stop"], progress)

    def run(self, x0, times) -> np.ndarray:
        n = self.c.n_states
        states = np.empty((len(times), n))
        states[0] = x0
        if n == 0 or len(times) == 1:
            states[:] = x0
            return states
        solver = self.solver(self.opts["start"], x0, self.opts["stop"])
        try:
            self.advance(solver, times, states, 1)
        finally:
            self.progress.close()
        self.stats.rhs_calls += int(solver.nfev)
        self.stats.jac_calls += int(solver.njev)
        self.stats.lu_decompositions += int(solver.nlu)
        return states

    def advance(self, solver, times, states, k: int) -> int:
        """Step until the solver reaches its t_bound; fill output rows from index k on."""
        nt = len(times)
        while solver.status == "running":
            try:
                message = solver.step()
            except (ArithmeticError, ValueError) as e:
                raise SimulationError(f"evaluating the model failed after time "
                                      f"{solver.t:.10g}: {e}") from None
            if solver.status == "failed":
                raise SimulationError(f"the integrator {self.opts['method']} failed at time "
                                      f"{solver.t:.10g}: {message}")
            self.stats.steps += 1
            t = solver.t
            if k < nt and times[k] <= t:
                j = int(np.searchsorted(times, t, side="right"))
                dense = solver.dense_output()
                states[k:j] = dense(times[k:j]).T
                k = j
            self.progress.update(t)
        return k

    def solver(self, t0, x0, t_bound):
        import scipy.integrate

        method = self.opts["method"]
        tol = self.opts["tolerance"]
        kwargs = dict(rtol=tol, atol=tol * np.asarray(self.c.state_nominals))
        if method in STIFF and self.c.has_jacobian:
            kwargs["jac"] = self.jacobian(method, t0, x0)
        cls = getattr(scipy.integrate, method)
        try:
            return cls(self.fns["rhs"], t0, np.array(x0, dtype=float), t_bound, **kwargs)
        except (ArithmeticError, ValueError) as e:
            raise SimulationError(f"evaluating the model failed at time {t0:.10g}: {e}") from None

    def jacobian(self, method, t0, x0):
        """The generated Jacobian as scipy wants it: a callable, or a constant matrix."""
        n = self.c.n_states
        rows = np.asarray(self.c.jac_rows, dtype=np.intp)
        cols = np.asarray(self.c.jac_cols, dtype=np.intp)
        values = self.fns["jac"]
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
