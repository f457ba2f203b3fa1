"""Phase 1 of a derivation: substitute aliases, definitions and algebraic variables away.

A flat model has many trivial equations (connections, `w = der(phi)`, `phi = flange.phi`,
torques of massless parts). Before any differentiation, each variable that an equation gives
explicitly is replaced everywhere by that expression: x = f with x linear in the equation, its
coefficient a parameter expression, and x at order 0 only. Where der(x), der(der(x)) occur
elsewhere they become d/dt f, d2/dt2 f, which is the same as differentiating the defining
equation, so nothing but consequences of the model is used. Only three kinds are substituted,
in this order of preference:
  0. aliases and definitions with two variables (x = c*y, x = c*der(y)),
  1. purely algebraic variables (no derivative of x appears anywhere), any f,
  2. variables given by a linear f (d/dt f stays a linear combination).
Variables of protected bases (those of the target and the knowns) are never substituted, so
that they survive into the result. What remains is a short list of residuals (equations of
motion, nonlinear constitutive laws), each remembering the model equations it came from.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy

from compiler.codegen.differentiate import differentiate
from compiler.symbolic.calculus import TimeDerivative, cancel
from compiler.symbolic.names import split_order, symbol_at


@dataclass(frozen=True)
class Residual:
    """`expr == 0`, a combination of model equations: `sources` holds (index, times
    differentiated) pairs of the model equations it was combined from."""

    expr: sympy.Expr
    sources: frozenset


def shifted_sources(sources: frozenset, by: int) -> frozenset:
    return frozenset((i, k + by) for i, k in sources)


@dataclass(frozen=True)
class Substitution:
    """`base` (order 0) was replaced by `value`, from the model equations `sources`."""

    base: str
    value: sympy.Expr
    sources: frozenset


class Reducer:
    def __init__(self, residuals, ddt: TimeDerivative, protected: set):
        self.ddt = ddt
        self.protected = set(protected)
        self.eqs: dict[int, Residual] = {}
        self.orders: dict[int, dict] = {}
        self.occ: dict[str, set] = {}
        self.substitutions: list[Substitution] = []
        for k, r in enumerate(residuals):
            self._store(k, r)

    # ---------------------------------------------------------------- bookkeeping
    def _store(self, rid: int, res: Residual) -> None:
        self._forget(rid)
        self.eqs[rid] = res
        orders: dict = {}
        for s in res.expr.free_symbols:
            if self.ddt.varying(s):
                base, k = split_order(s.name)
                orders.setdefault(base, set()).add(k)
        self.orders[rid] = orders
        for base in orders:
            self.occ.setdefault(base, set()).add(rid)

    def _forget(self, rid: int) -> None:
        if rid not in self.eqs:
            return
        for base in self.orders.pop(rid):
            self.occ[base].discard(rid)
        del self.eqs[rid]

    def _derivatives_elsewhere(self, base: str, rid: int) -> bool:
        return any(max(self.orders[o][base]) > 0 for o in self.occ.get(base, ()) if o != rid)

    # ---------------------------------------------------------------- candidates
    def _linear_value(self, expr, sym):
        """f with expr == 0 <=> sym == f, if expr is linear in sym with a parameter coefficient."""
        coef = differentiate(expr, sym.name)
        if any(self.ddt.varying(s) or s.name == "time" for s in coef.free_symbols):
            return None
        coef = sympy.expand(coef)
        if coef == 0:
            return None
        return sympy.expand(-expr.xreplace({sym: sympy.S.Zero}) / coef)

    def _is_linear(self, value) -> bool:
        for s in value.free_symbols:
            if self.ddt.varying(s):
                c = differentiate(value, s.name)
                if any(self.ddt.varying(t) for t in c.free_symbols):
                    return False
        return True

    def _candidate(self, rid: int, category: int):
        """(symbol, value) to substitute from equation `rid` in this category, or None."""
        orders = self.orders[rid]
        if category == 0 and len(orders) != 2:
            return None
        names = [b for b, ks in orders.items() if ks == {0} and b not in self.protected]
        for base in sorted(names, key=_elimination_preference):
            sym = symbol_at(base, 0)
            value = self._linear_value(self.eqs[rid].expr, sym)
            if value is None:
                continue
            if category == 0 and self._is_linear(value):
                return sym, value
            if category == 1 and not self._derivatives_elsewhere(base, rid):
                return sym, value
            if category == 2 and self._is_linear(value):
                return sym, value
        return None

    # ---------------------------------------------------------------- substitution
    def _substitute(self, rid: int, sym, value) -> None:
        base = sym.name
        pivot = self.eqs[rid]
        self._forget(rid)
        self.substitutions.append(Substitution(base, value, pivot.sources))
        derivs = {0: value}
        for other in sorted(self.occ.get(base, ())):
            res = self.eqs[other]
            table = {}
            orders = sorted(self.orders[other][base])
            for k in orders:
                if k not in derivs:
                    derivs[k] = self.ddt.nth(value, k)
                table[symbol_at(base, k)] = derivs[k]
            expr = canonical(sympy.expand(res.expr.xreplace(table)), self.ddt.varying)
            used = shifted_sources(pivot.sources, orders[-1])
            self._store(other, Residual(expr, res.sources | used))
            if expr == 0:
                self._forget(other)

    def run(self) -> list:
        """The residuals that remain, in the order of the model equations."""
        progress = True
        while progress:
            progress = False
            for category in (0, 1, 2):
                for rid in sorted(self.eqs):
                    if rid not in self.eqs:
                        continue
                    found = self._candidate(rid, category)
                    if found is not None:
                        self._substitute(rid, *found)
                        progress = True
                if progress:
                    break
        return [self.eqs[r] for r in sorted(self.eqs) if self.orders[r]]


def canonical(expr, varying) -> sympy.Expr:
    """An expanded sum with the terms of equal variable part merged, each coefficient (a
    parameter expression) cancelled: keeps the rational coefficients of substituted lever and
    gear ratios small."""
    groups: dict = {}
    for term in sympy.Add.make_args(expr):
        coef, rest = [], []
        for f in sympy.Mul.make_args(term):
            (rest if any(varying(s) or s.name == "time" for s in f.free_symbols)
             else coef).append(f)
        key = sympy.Mul(*rest)
        groups[key] = groups.get(key, sympy.S.Zero) + sympy.Mul(*coef)
    return sympy.Add(*[cancel(c) * k for k, c in groups.items()])


def _elimination_preference(base: str):
    """Substitute inner names first: more dots, then longer names, are replaced first."""
    return (-base.count("."), -len(base), base)


def reduce_residuals(residuals, ddt: TimeDerivative, protected: set) -> list:
    """Phase 1 on `residuals` (list of Residual); returns the remaining residuals."""
    return Reducer(residuals, ddt, protected).run()
