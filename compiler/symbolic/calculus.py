"""Time derivatives of residuals and expressions, with the DAE's rules for what varies in time.

d/dt r = sum over time-varying symbols s of (dr/ds)*der(s) + dr/dtime, where `der(s)` is the
symbol one order up (compiler.dae.der_symbol). Parameters, constants, discrete and pre()
symbols and relation/sample symbols are constant between events, so their derivative is zero.
The partial derivatives come from compiler.codegen.differentiate (real-variable rules:
d|x|/dx = sign(x), branch-wise if-expressions, noEvent passes through).
"""
from __future__ import annotations

from typing import Callable

import sympy

from compiler.codegen.differentiate import differentiate
from compiler.symbolic.names import TIME_NAME, shifted


class TimeDerivative:
    """d/dt of expressions, memoised; `varying(sym)` says whether `sym` changes in time."""

    def __init__(self, varying: Callable[[sympy.Symbol], bool]):
        self.varying = varying
        self._memo: dict = {}

    def __call__(self, expr) -> sympy.Expr:
        expr = sympy.sympify(expr)
        hit = self._memo.get(expr)
        if hit is not None:
            return hit
        terms = []
        for s in sorted(expr.free_symbols, key=lambda s: s.name):
            if s.name == TIME_NAME:
                terms.append(differentiate(expr, TIME_NAME))
            elif self.varying(s):
                terms.append(differentiate(expr, s.name) * shifted(s))
        out = sympy.Add(*terms)
        self._memo[expr] = out
        return out

    def nth(self, expr, n: int) -> sympy.Expr:
        for _ in range(n):
            expr = self(expr)
        return expr


def exact_numbers(expr) -> sympy.Expr:
    """Floats as the rationals they print as (0.5 -> 1/2), so that elimination is exact."""
    floats = expr.atoms(sympy.Float)
    if not floats:
        return expr
    return expr.xreplace({f: sympy.Rational(str(f)) for f in floats})


def cancel(expr) -> sympy.Expr:
    """sympy.cancel, skipped where there is nothing to cancel (no sum inside)."""
    if expr.is_Atom or not expr.has(sympy.Add):
        return expr
    return sympy.cancel(expr)
