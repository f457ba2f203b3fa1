"""A slow reference evaluator of a `CausalModel` (sympy + numpy), for tests and debugging.

It walks the blocks in order: Assigns are substituted, LinearSystems solved with numpy, and
NonlinearSystems by Newton with a finite-difference Jacobian. Independent of the code generator,
so that generated code can be checked against it.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import sympy

from compiler.structure.causal import Assign, CausalModel, LinearSystem
from compiler.structure.startpoint import parameter_values


def value(expr, values: Mapping) -> float:
    return float(sympy.sympify(expr).xreplace(values))


def as_sympy(values: Mapping) -> dict:
    return {k: v if isinstance(v, sympy.Basic) else sympy.sympify(v) for k, v in values.items()}


def evaluate(model: CausalModel, states: Mapping, knowns: Mapping | None = None,
             time: float = 0.0, guesses: Mapping | None = None) -> dict:
    """Symbol -> float of every unknown (and alias) at one instant.

    `states` maps each state symbol to its value; `knowns` overrides parameter defaults and
    gives discrete, pre-, relation and input values; `guesses` overrides Newton starts.
    """
    values = dict(parameter_values(model.dae))
    values.update(as_sympy(knowns or {}))
    values.update(as_sympy(states))
    values[model.time] = sympy.Float(time)
    for block in model.blocks:
        if isinstance(block, Assign):
            values[block.target] = sympy.Float(value(block.expr, values))
        elif isinstance(block, LinearSystem):
            solve_linear(block, values)
        else:
            solve_nonlinear(block, values, guesses or {})
    for sym, expr in model.aliases:
        values[sym] = sympy.Float(value(expr, values))
    return {k: float(v) for k, v in values.items() if isinstance(v, sympy.Number)}


def solve_linear(block: LinearSystem, values: dict) -> None:
    a = np.array([[value(e, values) for e in row] for row in block.matrix], float)
    b = np.array([value(e, values) for e in block.rhs], float)
    for sym, x in zip(block.unknowns, np.linalg.solve(a, b)):
        values[sym] = sympy.Float(x)


def residuals(block, x: np.ndarray, values: dict) -> np.ndarray:
    local = dict(values)
    local.update({s: sympy.Float(v) for s, v in zip(block.unknowns, x)})
    for a in block.inner:
        local[a.target] = sympy.Float(value(a.expr, local))
    return np.array([value(r, local) for r in block.residuals], float), local


def solve_nonlinear(block, values: dict, guesses: Mapping, tol: float = 1e-12) -> None:
    x = np.array([guesses.get(s, value(st, values)) for s, st in zip(block.unknowns, block.start)],
                 float)
    for _ in range(100):
        f, local = residuals(block, x, values)
        if np.max(np.abs(f)) < tol:
            break
        jac = np.empty((len(f), len(x)))
        for j in range(len(x)):
            h = 1e-7 * max(1.0, abs(x[j]))
            dx = x.copy()
            dx[j] += h
            jac[:, j] = (residuals(block, dx, values)[0] - f) / h
        x = x - np.linalg.lstsq(jac, f, rcond=None)[0]
    else:
        raise ArithmeticError(f"{block.name}: Newton did not converge")
    values.update(local)
