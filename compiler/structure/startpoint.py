"""Numeric values at the start point: parameter defaults (bindings) and start values of variables.

Used where a structural decision needs numbers (dummy-derivative pivots, start conflicts) and by
the reference evaluator. Anything that cannot be evaluated becomes 0.
"""
from __future__ import annotations

from typing import Mapping

import sympy

from compiler.dae import DAE, pre_symbol


def to_float(value, values: Mapping) -> float | None:
    """`value` (number, bool or sympy expression) as a float at `values`, or None."""
    if value is None:
        return None
    if isinstance(value, (bool, int, float)):
        return float(value)
    try:
        expr = sympy.sympify(value).xreplace(values)
        if expr in (sympy.true, sympy.false):
            return float(bool(expr))
        return float(expr)
    except (TypeError, ValueError, AttributeError, sympy.SympifyError):
        return None


def parameter_values(dae: DAE) -> dict:
    """Parameter and constant symbol -> sympy Float of its binding (else start, else 0)."""
    params = {v.symbol: v for v in dae.of_kind("parameter", "constant")}
    ordered = set(dae.parameter_order)
    order = list(dae.parameter_order) + [s for s in params if s not in ordered]
    values: dict = {}
    for sym in order:
        var = params.get(sym)
        if var is None:
            continue
        raw = var.binding if var.binding is not None else var.start
        number = to_float(raw, values)
        values[sym] = sympy.Float(number if number is not None else 0.0)
    return values


def start_point(dae: DAE, attributes: Mapping | None = None, derivative_symbols=()) -> dict:
    """Symbol -> sympy number at the start: parameters, start values, derivatives 0, time.

    `attributes` (symbol -> DaeVar) overrides the DAE's own variables (merged alias starts).
    """
    values = parameter_values(dae)
    values[dae.time] = sympy.Float(dae.experiment.start_time)
    variables = {v.symbol: v for v in dae.variables if v.kind not in ("parameter", "constant")}
    variables.update(attributes or {})
    for sym, var in variables.items():
        number = to_float(var.start, values)
        values[sym] = sympy.Float(number if number is not None else 0.0)
        if var.kind == "discrete":
            values[pre_symbol(sym)] = values[sym]
    for d in derivative_symbols:
        values.setdefault(d, sympy.Float(0.0))
    for rel in dae.relations:
        truth = rel.expr.xreplace(values)
        values[rel.symbol] = sympy.true if truth == sympy.true else sympy.false
    for smp in dae.samples:
        values[smp.symbol] = sympy.false
    return values
