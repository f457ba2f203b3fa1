"""Cheap symbolic partial derivatives of residuals: linear terms by their coefficient, others by sympy.

`partial(expr, v)` is the same expression as `sympy.diff(expr, v)` (sympy differentiates a sum
term by term and a product `c*v` to `c`), without going through `Derivative` for the terms that
are plainly linear in `v`, which are most terms of a flattened model. Only the terms that
contain `v` are looked at, so one call costs what those terms cost, not the whole residual.
"""
from __future__ import annotations

import sympy


def plain_coefficient(term, v):
    """c for a term `v` or `c*v` with c free of v, else None."""
    if term == v:
        return sympy.Integer(1)
    if term.is_Mul:
        factors = term.args
        if v in factors and sum(1 for f in factors if v in f.free_symbols) == 1:
            return sympy.Mul(*[f for f in factors if f != v])
    return None


def term_partial(term, v):
    """d term / d v for one term that contains v."""
    coefficient = plain_coefficient(term, v)
    if coefficient is not None:
        return coefficient
    if term.has(sympy.Abs, sympy.sign):
        return real_diff(term, v)
    return sympy.diff(term, v)


def real_diff(expr, v):
    """d expr / d v with every symbol taken as real, so that d|u|/du = sign(u) (sympy's
    default for symbols of unknown domain is a complex formula), and d sign(u)/du = 0 where
    it exists (the jump itself is an event, not a derivative)."""
    reals = {s: sympy.Dummy(s.name, real=True) for s in expr.free_symbols}
    back = {d: s for s, d in reals.items()}
    d = sympy.diff(expr.xreplace(reals), reals[v])
    return d.replace(sympy.DiracDelta, lambda *a: sympy.Integer(0)).xreplace(back)


def partial(expr, v):
    """d expr / d v (equal to `sympy.diff(expr, v)`)."""
    return sympy.Add(*[term_partial(t, v) for t in sympy.Add.make_args(expr)
                       if v in t.free_symbols])


def partials(expr, symbols) -> dict:
    """{v: d expr / d v} for the given symbols, splitting the sum into terms once."""
    terms = [(t, t.free_symbols) for t in sympy.Add.make_args(expr)]
    return {v: sympy.Add(*[term_partial(t, v) for t, free in terms if v in free])
            for v in symbols}
