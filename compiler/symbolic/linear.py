"""Phase 2 of a derivation: Gauss-Jordan elimination of the unknowns that occur linearly.

Each row is a (differentiated) residual, split as  sum(a_x * x) + b == 0  over its *columns*:
the unknowns it is affine in with coefficients free of its columns. An unknown that occurs
nonlinearly in a row (inside abs, tanh, if-expressions, squared, times another unknown) is not
a column of that row; it stays in b like a parameter, and may still be a column of other rows.
The knowns and the parameters are never columns.

Elimination works on the coefficients only (rational functions of a few parameters, cancelled
exactly with sympy.cancel) and records each row as a combination of the original rows; the
large state-dependent constants b are combined once, at the end, for the target (and for the
rows that lose all their columns). The target, a linear form over the same unknowns, is reduced
by every pivot row; it is expressible in the knowns when no column is left in it and its
constant holds no unknown and no `time` (a law must not depend on the model's signal sources).
A row that loses all its columns and whose constant involves only knowns and parameters is a
relation among the knowns: they are not independent (a known that a source gives as a function
of time is an exogenous signal, not a dependency).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import sympy

from compiler.codegen.differentiate import differentiate
from compiler.symbolic.calculus import cancel
from compiler.symbolic.reduce import canonical


@dataclass(frozen=True)
class Outcome:
    """value: the target in knowns (sympy) or None; free: columns left in the target;
    nonlinear: unknowns left in its constant; relations: expressions == 0 among knowns and
    parameters only; used: keys of the rows combined into the value."""

    value: object
    free: tuple
    nonlinear: tuple
    relations: tuple
    used: frozenset = field(default_factory=frozenset)


class Polifier:
    """Replaces non-polynomial subexpressions by generator symbols (and back).

    Divisions by expressions of variables count as non-polynomial too, so that the rows are
    polynomials in the variables with rational parameter coefficients."""

    def __init__(self, is_variable):
        self.is_variable = is_variable
        self.memo: dict = {}
        self.inner: dict = {}

    def __call__(self, e):
        if e.is_Symbol or e.is_Number:
            return e
        if e.is_Add or e.is_Mul:
            return e.func(*[self(a) for a in e.args])
        if e.is_Pow and e.exp.is_Integer and (
                e.exp > 0 or not any(self.is_variable(s) for s in e.base.free_symbols)):
            return self(e.base) ** e.exp
        hit = self.memo.get(e)
        if hit is None:
            hit = sympy.Symbol(f"_g{len(self.memo)}_")
            self.memo[e] = hit
            self.inner[hit] = e
        return hit

    def inner_symbols(self, g) -> set:
        """The symbols inside generator `g`, through nested generators."""
        out, todo = set(), [g]
        while todo:
            for s in self.inner[todo.pop()].free_symbols:
                if s in self.inner:
                    todo.append(s)
                else:
                    out.add(s)
        return out

    def restore(self, e):
        while any(s in self.inner for s in e.free_symbols):
            e = e.xreplace(self.inner)
        return e


@dataclass
class _Row:
    coefs: dict  # column -> sympy coefficient
    combo: dict  # original row index -> multiplier
    used: frozenset


class LinearSystem:
    def __init__(self, rows, target, is_unknown, keep_score, variables=()):
        """rows: [(key, expr)]; target: expr; is_unknown(sym): varying and not known;
        keep_score(sym): larger means pivot later (keep it free if anything stays free);
        variables: the knowns (with the unknowns, what is not a parameter)."""
        self.is_unknown = is_unknown
        self.keep_score = keep_score
        self.poly = Polifier(lambda s: is_unknown(s) or s in self.variables)
        self.keys = [key for key, _ in rows]
        self.variables = set(variables)
        exprs = [self.poly(sympy.sympify(e)) for _, e in rows]
        self.target_expr = self.poly(sympy.sympify(target))
        self.split = [self._split(e) for e in exprs]
        self.target_split = self._split(self.target_expr)

    # ---------------------------------------------------------------- rows
    def _columns(self, e) -> set:
        """The unknowns that `e` is affine in, with coefficients free of all of them."""
        hidden = set()
        for g in e.free_symbols & self.poly.inner.keys():
            hidden |= self.poly.inner_symbols(g)
        cols = {s for s in e.free_symbols if self.is_unknown(s)} - hidden
        coefs = {}
        changed = True
        while changed:
            changed = False
            for s in sorted(cols, key=lambda s: s.name):
                coefs[s] = differentiate(e, s.name)
                if coefs[s].free_symbols & cols:
                    cols.discard(s)
                    changed = True
        return {s: coefs[s] for s in cols}

    def _split(self, e):
        """({column: cancelled coefficient}, constant)."""
        cols = self._columns(e)
        coefs = {}
        for s in sorted(cols, key=lambda s: s.name):
            c = cancel(cols[s])
            if c != 0:
                coefs[s] = c
        return coefs, e.xreplace({s: sympy.S.Zero for s in cols})

    def _is_variable(self, sym) -> bool:
        """Unknowns, knowns, time and the generators that hide them (not parameters)."""
        if sym in self.poly.inner:
            return any(self._is_variable(s) for s in self.poly.inner_symbols(sym))
        return sym.name == "time" or sym in self.variables or self.is_unknown(sym)

    def constant(self, combo: dict, own=sympy.S.Zero):
        """own + sum(multiplier * constant of original row), exactly simplified."""
        parts = [cancel(sympy.together(m)) for m in combo.values()]
        total = own + sympy.Add(*[m * self.split[j][1] for j, m in zip(combo, parts) if m != 0])
        return canonical(sympy.expand(total), self._is_variable)

    # ---------------------------------------------------------------- elimination
    def solve(self) -> Outcome:
        rows = [_Row(dict(c), {k: sympy.S.One}, frozenset([self.keys[k]]))
                for k, (c, _) in enumerate(self.split)]
        target = _Row(dict(self.target_split[0]), {}, frozenset())
        by_col: dict = {}
        for k, r in enumerate(rows):
            for s in r.coefs:
                by_col.setdefault(s, set()).add(k)
        emptied = []
        for k in sorted(range(len(rows)), key=lambda k: self._complexity(rows[k])):
            row = rows[k]
            if not row.coefs:
                emptied.append(row)
                continue
            p = min(row.coefs, key=lambda s: (self.keep_score(s), s.name))
            self._normalise(row, p)
            for other in sorted(by_col.get(p, set()) - {k}):
                self._reduce(rows[other], row, p, by_col, other)
            by_col[p] = {k}
            if p in target.coefs:
                self._reduce(target, row, p, None, None)
        return self._outcome(target, emptied)

    def _complexity(self, row: _Row):
        """Rows with coefficients of parameters only first: simple pivots, small multipliers."""
        odd = sum(1 for c in row.coefs.values() for s in c.free_symbols
                  if s.name.startswith("_g") or self.is_unknown(s))
        return (odd, len(row.coefs))

    def _normalise(self, row: _Row, p) -> None:
        inv = 1 / row.coefs[p]
        row.coefs = {s: (sympy.S.One if s == p else cancel(c * inv))
                     for s, c in row.coefs.items()}
        row.combo = {j: m * inv for j, m in row.combo.items()}

    def _reduce(self, row: _Row, pivot: _Row, p, by_col, idx) -> None:
        """row -= row[p] * pivot (pivot normalised on p)."""
        f = row.coefs.pop(p)
        for s, c in pivot.coefs.items():
            if s == p:
                continue
            new = cancel(row.coefs.get(s, sympy.S.Zero) - f * c)
            if new != 0:
                row.coefs[s] = new
                if by_col is not None:
                    by_col.setdefault(s, set()).add(idx)
            else:
                row.coefs.pop(s, None)
                if by_col is not None:
                    by_col.get(s, set()).discard(idx)
        for j, m in pivot.combo.items():
            row.combo[j] = row.combo.get(j, sympy.S.Zero) - f * m
        row.used = row.used | pivot.used

    def _outcome(self, target: _Row, emptied) -> Outcome:
        free = tuple(sorted(target.coefs, key=lambda s: s.name))
        value = self.poly.restore(self.constant(target.combo, self.target_split[1]))
        nonlinear = tuple(sorted((s for s in value.free_symbols
                                  if self.is_unknown(s) or s.name == "time"),
                                 key=lambda s: s.name))
        rels = []
        for row in emptied:
            rel = self.poly.restore(self.constant(row.combo))
            if rel != 0 and not any(self.is_unknown(s) or s.name == "time"
                                    for s in rel.free_symbols):
                rels.append(rel)  # among knowns and parameters only: a dependency
        return Outcome(None if free or nonlinear else value, free, nonlinear, tuple(rels),
                       target.used)
