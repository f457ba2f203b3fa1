"""Helpers that generated code calls: Modelica built-ins, Newton solvers, system failures.

Kept free of scipy and sympy: generated code imports this module on every cache hit.
"""
from __future__ import annotations

import math

from pshev_dsl.diagnostics import SimulationError, Span

NEWTON_MAX_ITER = 50
NEWTON_XTOL = 1e-10  # relative step size that counts as converged ...
NEWTON_ATOL = 1e-13  # ... plus this absolute floor (for solutions at zero)
NEWTON_FTOL = 1e-12  # absolute residual that counts as converged outright


def sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


_LENIENT = [0]  # > 0 while the relations are not settled yet (see lenient)


def division_by_zero() -> float:
    """What the generated code computes where sympy found a division by zero (`zoo`, as in
    1/(if time < 0.5 then 1 else 0)): the error, when and where that branch is taken; nan
    while the relations are not settled (the first binding reads them all false)."""
    if _LENIENT[0]:
        return math.nan
    error = ZeroDivisionError("division by zero")
    error.pshev_zoo = True  # failures.model_failure explains it
    raise error


class lenient:
    """`with lenient():` division_by_zero gives nan (before the relations are settled; the
    runtime binds once more after, strictly)."""

    def __enter__(self):
        _LENIENT[0] += 1

    def __exit__(self, *exc):
        _LENIENT[0] -= 1


# lambda of homotopy(actual, simplified): 1 (actual) except while the initialization follows
# the homotopy path (initialization.homotopy_initialize)
HOMOTOPY_LAMBDA = [1.0]


def homotopy(actual: float, simplified: float) -> float:
    lam = HOMOTOPY_LAMBDA[0]
    return actual if lam == 1.0 else lam * actual + (1.0 - lam) * simplified


def heaviside(x: float) -> float:
    return 1.0 if x > 0 else (0.0 if x < 0 else 0.5)


def _span(info):
    span = info[3]
    return Span(*span) if span else None


def _fmt_time(t) -> str:
    return "for these parameter values" if t is None else f"at time {t:.10g}"


class SingularSystem(SimulationError):
    """A linear system of the model is singular (the event iteration may leave such a mode
    configuration: compiler/runtime/hybrid.py, Hybrid.from_singular)."""


def singular(info, t) -> SimulationError:
    """The error for a linear system whose matrix is singular at time t."""
    kind, label, equations, _ = info
    notes = tuple(f"equation: {e}" for e in equations)
    return SingularSystem(f"{label} is singular {_fmt_time(t)}", _span(info), notes)


def no_convergence(info, t, z, r) -> SimulationError:
    kind, label, equations, _ = info
    notes = tuple(f"equation: {e}" for e in equations)
    notes += (f"last iterate: {', '.join(f'{v:.6g}' for v in z)}; "
              f"residuals: {', '.join(f'{v:.3g}' for v in r)}",)
    return SimulationError(f"{label} did not converge {_fmt_time(t)} "
                           f"(damped Newton, {NEWTON_MAX_ITER} iterations)", _span(info), notes)


def _try(f, z, args):
    """f(z, *args), or None where the model cannot be evaluated (overflow, domain)."""
    try:
        return f(z, *args)
    except (ArithmeticError, ValueError):
        return None


class Branches:
    """The solutions the nonlinear loops start from, kept with the integrator's accepted
    steps (Integration in simulation.py): which of several solutions a loop follows (the
    branch of a Schmitt trigger) is state the integrator does not see. A Newton iteration
    starts from the solution at the last accepted step, not from the last evaluation, so
    a stage, a Jacobian column or a rejected step that passed a fold (and jumped to the other
    branch) does not move the branch for the evaluations after it; the jump then happens
    in the step the accepted solution passes the fold in, and the step-size control
    localizes it (a jump inside a step is a large error estimate)."""

    def __init__(self):
        self.stores: dict = {}  # id -> every store a Newton call has used (the lists of code)
        self.committed: dict | None = None  # id -> start values while kept (None: not kept)

    def start(self, store: list) -> list:
        if self.committed is None:
            return store
        key = id(store)
        if key not in self.stores:
            self.stores[key] = store
        return self.committed.get(key, store)

    def keep(self) -> None:
        """From now on, start from the committed solutions (commit them with `commit`)."""
        self.stores, self.committed = {}, {}

    def commit(self) -> dict:
        """The current solutions become the committed starts; returns them (for `use`)."""
        self.committed = {k: list(s) for k, s in self.stores.items()}
        return self.committed

    def use(self, committed: dict | None) -> None:
        if self.committed is not None and committed is not None:
            self.committed = committed

    def release(self) -> None:
        self.stores, self.committed = {}, None


BRANCHES = Branches()


def newton1(f, store: list, args: tuple, info, t) -> float:
    """One unknown: damped Newton from the last solution (BRANCHES: the last accepted one
    during integration); where it fails (a fold of the residual, e.g. positive feedback
    around a limiter that jumps to its other branch), the nearest sign change of the
    residual is bracketed and solved by Brent's method."""
    z0 = BRANCHES.start(store)[0]
    try:
        z = _newton1(f, z0, args, info, t)
    except SimulationError as failed:
        z = _bracketed1(f, z0, args, failed)
        jumps = BRANCH_JUMPS.setdefault(info[1], [0, t])
        jumps[0] += 1
    store[0] = z
    return z


# label of a one-unknown loop -> [jumps to another branch, time of the first] in this run
# (simulation.py clears it before a run and turns it into a note after)
BRANCH_JUMPS: dict = {}


def branch_jump_notes() -> list:
    """Notes on the loops that jumped to another solution in this run."""
    return [f"{label} jumped to another solution of its equations {n} time(s), first "
            f"{_fmt_time(t0)}: where damped Newton failed (the branch it followed ends), the "
            f"nearest root was taken; without an event the time of such a jump depends on the "
            f"integrator's steps (write the switch with events for an exact time)"
            for label, (n, t0) in BRANCH_JUMPS.items()]


def _newton1(f, z, args, info, t) -> float:
    """Damped Newton for one unknown; f(z, *args) -> (residual, dresidual/dz)."""
    first = _try(f, z, args)
    if first is None:
        raise no_convergence(info, t, [z], [math.nan])
    r, dr = first
    for _ in range(NEWTON_MAX_ITER):
        if abs(r) <= NEWTON_FTOL:
            break
        if dr == 0 or not math.isfinite(dr):
            raise no_convergence(info, t, [z], [r])
        dz = r / dr
        lam = 1.0
        while True:
            zn = z - lam * dz
            trial = _try(f, zn, args)
            if trial is not None:
                rn, drn = trial
                if abs(rn) < (1.0 - 1e-4 * lam) * abs(r) or lam < 1e-3:
                    break
            elif lam < 1e-3:
                raise no_convergence(info, t, [zn], [math.nan])
            lam *= 0.5
        z, r, dr = zn, rn, drn
        if abs(lam * dz) <= NEWTON_XTOL * abs(z) + NEWTON_ATOL:
            break
    else:
        raise no_convergence(info, t, [z], [r])
    if not math.isfinite(z):
        raise no_convergence(info, t, [z], [r])
    return z


BRACKET_STEPS = 60  # doublings of the search step: from 1e-6*scale out to ~1e12*scale


def _bracketed1(f, z0, args, failed: SimulationError) -> float:
    """The root at the nearest sign change of f around z0 (steps doubling in both
    directions), to Newton's tolerance; `failed` is raised again where there is none or the
    sign change is a jump of f rather than a root."""
    from scipy.optimize import brentq

    def res(z):
        value = _try(f, z, args)
        return math.nan if value is None else value[0]

    r0 = res(z0)
    if not math.isfinite(r0):
        raise failed
    h = 1e-6 * max(abs(z0), 1.0)
    for _ in range(BRACKET_STEPS):
        for b in (z0 + h, z0 - h):
            rb = res(b)
            if math.isfinite(rb) and (rb == 0.0 or (rb > 0) != (r0 > 0)):
                try:
                    z = b if rb == 0.0 else brentq(res, min(z0, b), max(z0, b),
                                                   xtol=NEWTON_ATOL, rtol=1e-15, maxiter=200)
                except (RuntimeError, ValueError):  # no convergence, or NaN inside the bracket
                    raise failed from None
                if abs(res(z)) <= max(NEWTON_FTOL, 1e-9 * (abs(r0) + 1.0)):
                    return z
                raise failed
        h *= 2.0
    raise failed


def newton(f, store: list, args: tuple, info, t) -> list:
    """Damped Newton for n unknowns; f(z, *args) -> (residuals, Jacobian rows)."""
    import numpy as np

    z = np.array(BRANCHES.start(store), dtype=float)
    first = _try(f, z.tolist(), args)
    if first is None:
        raise no_convergence(info, t, z, [math.nan] * len(z))
    r, J = first
    r = np.asarray(r, dtype=float)
    nr = float(np.max(np.abs(r)))
    for _ in range(NEWTON_MAX_ITER):
        if nr <= NEWTON_FTOL:
            break
        try:
            dz = np.linalg.solve(np.asarray(J, dtype=float), r)
        except np.linalg.LinAlgError:
            raise no_convergence(info, t, z, r) from None
        lam = 1.0
        while True:
            zn = z - lam * dz
            trial = _try(f, zn.tolist(), args)
            if trial is not None:
                rn, Jn = trial
                rn = np.asarray(rn, dtype=float)
                nrn = float(np.max(np.abs(rn)))
                if nrn < (1.0 - 1e-4 * lam) * nr or lam < 1e-3:
                    break
            elif lam < 1e-3:
                raise no_convergence(info, t, zn, [math.nan] * len(zn))
            lam *= 0.5
        z, r, J, nr = zn, rn, Jn, nrn
        if np.all(np.abs(lam * dz) <= NEWTON_XTOL * np.abs(z) + NEWTON_ATOL):
            break
    else:
        raise no_convergence(info, t, z, r)
    if not np.all(np.isfinite(z)):
        raise no_convergence(info, t, z, r)
    out = z.tolist()
    store[:] = out
    return out


def missing_parameter(names, i):
    from pshev_dsl.diagnostics import UsageError

    return UsageError(f"parameter '{names[i]}' has no value: give it a binding in the model "
                      f"or a value with params={{'{names[i]}': ...}}")


# ---------------------------------------------------------------------- run-time functions
FUNCTION_PRELUDE = ("from compiler.runtime.support import frange as _range, floor_mod as _mod, "
                    "endless as _endless, function_failed as _failed, fdiff as _fdiff\n"
                    "from compiler.runtime.external import python_function as _external\n")


def frange(start, step, stop):
    """Modelica's range start:step:stop (inclusive) in a function evaluated at run time."""
    if step == 0:
        raise ValueError("a range with step 0")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    return [start + i * step for i in range(max(n, 0))]


def floor_mod(x, y):
    return x - math.floor(x / y) * y


def endless(name: str):
    raise SimulationError(f"a while-loop of function '{name}' did not end after 100000 "
                          "iterations")


def function_failed(name: str, message: str):
    raise SimulationError(f"assertion failed in function '{name}': {message}")


def fdiff(f, j: int, i: int, args: tuple) -> float:
    """d f(args)[j] / d args[i] by central differences (relative step 1e-6): the derivative
    of a function evaluated at run time, for Jacobians and Newton systems."""
    h = 1e-6 * max(1.0, abs(args[i]))
    up, down = list(args), list(args)
    up[i] += h
    down[i] -= h
    return (f(*up)[j] - f(*down)[j]) / (2 * h)
