"""Linearisation of a compiled model about an operating point: dx = A dx + B du, dy = C dx + D du.

A is the generated symbolic Jacobian of the right-hand side (compiler/codegen/jacobian.py),
evaluated at the point (central differences of the rhs for a model compiled without one). B, C and D come from central differences of the generated functions:
B and D perturb each input in the knowns vector (the functions are bound again), C perturbs
each state; the step is STEP times the larger of the value and its nominal (1 for inputs),
which for smooth functions leaves an error of order STEP^2 relative. Values that the
generated code finds by Newton iteration (the pendulum's y from its rod constraint) carry the
solver's tolerance divided by the step into C and D: with STEP = 1e-6 that was 1.5e-7
relative, with 1e-5 it is 4e-11 (tests/test_linearize.py).

The operating point is the state the model reaches at time `at` (a simulation from the start;
`at` = start is the consistent initial state), or, `steady=True`, a state near it where the
right-hand side vanishes (scipy's least_squares with the symbolic Jacobian, the inputs held at
their values). Relations (and with them friction modes, limits, tables' segments) keep the
values they have at the point: the linearisation is that of the current mode.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pshev_dsl.diagnostics import UsageError

STEP = 1e-5  # relative step of the central differences (~ eps^(1/3): truncation ~1e-10)
STEADY_TOL = 1e-9  # |rhs| at a steady state, relative to the scale of the states' rates


@dataclass(frozen=True)
class Linearization:
    states: tuple
    inputs: tuple
    outputs: tuple
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    time: float
    x: np.ndarray  # the operating point: states, then inputs
    u: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        """The eigenvalues of A, sorted by real part, then imaginary part."""
        ev = np.linalg.eigvals(self.A) if len(self.A) else np.zeros(0, complex)
        return ev[np.lexsort((ev.imag, ev.real))]

    def as_dict(self) -> dict:
        """Names and nested lists; poles as [real, imaginary] pairs."""
        return {"time": self.time, "states": list(self.states), "inputs": list(self.inputs),
                "outputs": list(self.outputs), "A": self.A.tolist(), "B": self.B.tolist(),
                "C": self.C.tolist(), "D": self.D.tolist(),
                "poles": [[float(p.real), float(p.imag)] for p in self.poles],
                "x": self.x.tolist(), "u": self.u.tolist()}

    def frequency_response(self, omega) -> np.ndarray:
        """H(j w) = C (j w I - A)^-1 B + D for each w: shape (len(omega), outputs, inputs)."""
        n = len(self.A)
        out = []
        for w in np.asarray(omega, dtype=float):
            X = np.linalg.solve(1j * w * np.eye(n) - self.A, self.B) if n else 0
            out.append(self.C @ X + self.D)
        return np.array(out)


def linearize(compiled, inputs=(), outputs=(), at=None, steady=False, params=None,
              method=None) -> Linearization:
    """The linearisation of `compiled` at time `at` (default: the start time); see the module."""
    slots = _input_slots(compiled, inputs)
    point = OperatingPoint(compiled, at, params, method)
    if steady:
        point.make_steady()
    A = point.jacobian()
    B = np.column_stack([point.d_rhs_d_input(s) for s in slots]) if slots else \
        np.zeros((compiled.n_states, 0))
    C, D = point.output_matrices([_output_column(compiled, y) for y in outputs], slots)
    return Linearization(tuple(compiled.state_names), tuple(inputs), tuple(outputs), A, B, C,
                         D, point.t, point.x.copy(), np.array([point.knowns[s] for s in slots]))


def _input_slots(compiled, inputs) -> list:
    """Index in the knowns vector of each input (a top-level input or discrete variable)."""
    first = len(compiled.parameter_names)
    index = {n: first + k for k, n in enumerate(compiled.discrete_names)}
    slots = []
    for u in inputs:
        if u not in index:
            if u in compiled.parameter_names:
                raise UsageError(f"'{u}' is a parameter, not an input; an input is a "
                                 "top-level `input` variable (or a discrete variable)")
            raise UsageError(f"the model has no input '{u}'")
        slots.append(index[u])
    return slots


def _output_column(compiled, name: str):
    """('x', k) for a recorded variable (column k of outputs()), ('u', slot) for an input."""
    if name in compiled.output_names:
        k = compiled.output_names.index(name)
        return ("x", compiled.output_columns[k] if compiled.output_columns else k)
    if name in compiled.discrete_names:
        return ("u", len(compiled.parameter_names) + compiled.discrete_names.index(name))
    raise UsageError(f"the model has no variable '{name}' to use as an output")


class OperatingPoint:
    """The operating point (t, x, knowns) and the functions bound at it: `rhs(x)`, `jacobian()`."""

    def __init__(self, compiled, at, params, method):
        from compiler.runtime.events import Events
        from compiler.runtime.parameters import knowns
        from compiler.runtime.simulation import simulate
        self.c = compiled
        start = compiled.experiment[0]
        t = start if at is None else float(at)
        if t < start:
            raise UsageError(f"--at {t:g} is before the start time {start:g}")
        if t == start and method is None:  # initialization only: no native code to load
            method = "LSODA"
        res = simulate(compiled, start=start, stop=t, params=params, progress=False,
                       method=method, interval=(t - start) or None)
        self.t = float(res.time[-1])
        self.x = np.array([res[s][-1] for s in compiled.state_names], dtype=float)
        self.knowns = knowns(compiled, params)
        first = len(compiled.parameter_names)
        for k, name in enumerate(compiled.discrete_names):
            if name in res:  # discrete values (and inputs) as the run left them
                self.knowns[first + k] = float(res[name][-1])
        self.events = Events(compiled, self.knowns)
        self.events.settle(self.t, self.x)
        self.knowns = self.events.knowns
        self.fns = self.events.fns

    def rhs(self, x, fns=None) -> np.ndarray:
        return np.asarray((fns or self.fns)["rhs"](self.t, np.asarray(x, dtype=float)), float)

    def jacobian(self) -> np.ndarray:
        n = self.c.n_states
        J = np.zeros(n * n)
        if n and self.c.has_jacobian:
            rows = np.asarray(self.c.jac_rows, dtype=np.intp)
            cols = np.asarray(self.c.jac_cols, dtype=np.intp)
            np.add.at(J, rows * n + cols, self.fns["jac"](self.t, self.x))
            return J.reshape(n, n)
        return np.column_stack([self._state_difference(self.rhs, j) for j in range(n)]) \
            if n else J.reshape(0, 0)

    def make_steady(self) -> None:
        """Move x to a steady state near it (relations settled there)."""
        from scipy.optimize import least_squares
        if not self.c.n_states:
            return
        for _ in range(3):
            sol = least_squares(self.rhs, self.x, jac=lambda x: self._jac_at(x), method="lm",
                                xtol=1e-15, ftol=1e-15, gtol=1e-15)
            self.x = sol.x
            if not self.events.settle(self.t, self.x):
                break
            self.fns = self.events.fns
        self._check_steady()

    def _jac_at(self, x):
        saved, self.x = self.x, np.asarray(x, dtype=float)
        try:
            return self.jacobian()
        finally:
            self.x = saved

    def _check_steady(self) -> None:
        f = self.rhs(self.x)
        scale = max(1.0, float(np.max(np.abs(self.x / _nominals(self.c)))))
        if np.max(np.abs(f)) > STEADY_TOL * scale * 1e3:
            worst = self.c.state_names[int(np.argmax(np.abs(f)))]
            raise UsageError(f"no steady state found near the state at time {self.t:g}: "
                             f"der({worst}) stays at {np.max(np.abs(f)):.3g} (with the inputs "
                             "held); linearise at a time (--at) instead")

    def _bound_with(self, slot: int, value: float):
        knowns = list(self.knowns)
        knowns[slot] = value
        return self.c.binder(knowns)(knowns)

    def _input_difference(self, f, slot: int) -> np.ndarray:
        u = self.knowns[slot]
        h = STEP * max(1.0, abs(u))
        return (np.asarray(f(self._bound_with(slot, u + h)), float)
                - np.asarray(f(self._bound_with(slot, u - h)), float)) / (2 * h)

    def _state_difference(self, f, j: int) -> np.ndarray:
        h = STEP * max(_nominals(self.c)[j], abs(self.x[j]))
        xp, xm = self.x.copy(), self.x.copy()
        xp[j] += h
        xm[j] -= h
        return (np.asarray(f(xp), float) - np.asarray(f(xm), float)) / (2 * h)

    def d_rhs_d_input(self, slot: int) -> np.ndarray:
        return self._input_difference(lambda fns: self.rhs(self.x, fns), slot)

    def _outputs(self, x, fns=None) -> np.ndarray:
        return np.asarray((fns or self.fns)["outputs"](self.t, np.asarray(x, float)), float)

    def output_matrices(self, cols, slots) -> tuple:
        """(C, D) for the outputs `cols` (see _output_column) and the input `slots`."""
        n = self.c.n_states
        dx = [self._state_difference(self._outputs, j) for j in range(n)] if cols else []
        du = [self._input_difference(lambda fns: self._outputs(self.x, fns), s)
              for s in slots] if cols else []
        C = np.zeros((len(cols), n))
        D = np.zeros((len(cols), len(slots)))
        for i, (kind, k) in enumerate(cols):
            if kind == "u":  # an input used as an output
                D[i] = [float(k == s) for s in slots]
                continue
            C[i] = [dx[j][k] for j in range(n)]
            D[i] = [du[m][k] for m in range(len(slots))]
        return C, D


def _nominals(compiled) -> np.ndarray:
    return np.array([abs(v) if v else 1.0 for v in compiled.state_nominals], dtype=float)
