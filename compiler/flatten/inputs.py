"""Driving top-level inputs: a table (time, values) becomes the input's equation u = u(time).

    drive_inputs(flat, {"u": (times, values)}) -> FlatModel

The table is interpolated linearly between its points and held at its first and last value
outside them (as Modelica.Blocks.Sources.CombiTimeTable with its default smoothness and
extrapolation). A repeated time is a jump: before it the left value, from it on the right one.
The curve is a sympy Piecewise over `time`, split in halves (depth log2 of the points, so a long
table costs little per evaluation); its tests are plain relations (no events: the curve is
continuous). The driven input becomes an ordinary continuous variable with that equation.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import sympy

from pshev_dsl.diagnostics import UsageError

from compiler.dae import TIME

from .flatmodel import FlatEquation


def drive_inputs(flat, tables: dict):
    """`flat` with each named top-level input given by its table."""
    if not tables:
        return flat
    tops = {v.name: v for v in flat.variables if v.top_input}
    for name in tables:
        if name not in tops:
            shown = ", ".join(sorted(tops)) or "none"
            raise UsageError(f"'{name}' is not an undriven top-level input of '{flat.name}' "
                             f"(its top-level inputs are: {shown})")
        if tops[name].type != "Real" or tops[name].variability != "continuous":
            raise UsageError(f"input '{name}' is a discrete {tops[name].type}: only Real "
                             "inputs can be driven by a table")
    variables = tuple(replace(v, top_input=False) if v.name in tables else v
                      for v in flat.variables)
    equations = tuple(FlatEquation(tops[name].symbol, table_curve(*tables[name], name),
                                   f"{name} = (input table, {len(tables[name][0])} points)",
                                   "", None) for name in sorted(tables))
    return replace(flat, variables=variables, equations=flat.equations + equations)


def table_curve(times, values, name: str = "input"):
    """The Piecewise of `time` through the points (times[i], values[i]), held outside."""
    t, v = _checked(times, values, name)
    if len(t) == 1:
        return sympy.Float(v[0])
    segments = [(t[k], t[k + 1], v[k], v[k + 1]) for k in range(len(t) - 1) if t[k + 1] > t[k]]
    if not segments:  # all points at one time: the last value from there on
        return sympy.Piecewise((sympy.Float(v[0]), sympy.Lt(TIME, t[0])),
                               (sympy.Float(v[-1]), True))
    return sympy.Piecewise((sympy.Float(v[0]), sympy.Lt(TIME, t[0])),
                           (sympy.Float(v[-1]), sympy.Ge(TIME, t[-1])),
                           (_halves(segments, 0, len(segments)), True))


def _halves(segments, lo: int, hi: int):
    if hi - lo == 1:
        t0, t1, v0, v1 = segments[lo]
        slope = (v1 - v0) / (t1 - t0)
        return sympy.Float(v0) + sympy.Float(slope) * (TIME - sympy.Float(t0))
    mid = (lo + hi) // 2
    return sympy.Piecewise((_halves(segments, lo, mid), sympy.Lt(TIME, segments[mid][0])),
                           (_halves(segments, mid, hi), True))


def _checked(times, values, name: str):
    try:
        t = np.asarray(times, dtype=float).ravel()
        v = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise UsageError(f"input '{name}': times and values must be numbers") from None
    if len(t) != len(v) or not len(t):
        raise UsageError(f"input '{name}': {len(t)} times but {len(v)} values (they must be "
                         "the same, non-zero number)")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise UsageError(f"input '{name}': times and values must be finite numbers")
    bad = np.nonzero(np.diff(t) < 0)[0]
    if len(bad):
        k = int(bad[0])
        raise UsageError(f"input '{name}': times must not decrease (time {t[k]!r} is followed "
                         f"by {t[k + 1]!r})")
    return [float(x) for x in t], [float(x) for x in v]
