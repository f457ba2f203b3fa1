"""Solving the BLT blocks: explicit assignments, linear systems, and torn nonlinear systems.

* One equation, linear in its unknown (sympy: the derivative does not contain it) -> `Assign`
  (a coefficient that may vanish at run time is accepted: it is a division).
* One equation otherwise -> a one-unknown `NonlinearSystem`.
* Several equations whose residuals are linear in the block unknowns with coefficients free of
  them -> `LinearSystem` (A z = b).
* Otherwise tearing, Elmqvist-Otter style: equations with a single unsolved unknown that they
  give explicitly become inner assignments, in order; when none is left, a tear variable is
  chosen (the only unknown of an equation that cannot be solved for it, else the unknown in the
  most unsolved equations) -> `NonlinearSystem` with the tear variables as iteration unknowns
  and the unused equations as residuals.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import sympy

from compiler.structure.causal import Assign, LinearSystem, NonlinearSystem

MAX_NAMES = 6


def linear_split(residual: sympy.Expr, v: sympy.Symbol):
    """(a, rest) with residual = a*v + rest and both free of v, else None.

    Only the terms that contain v are differentiated (plain `v` and `c*v` terms without
    calling sympy.diff at all): this runs once per equation and must stay cheap.
    """
    terms = sympy.Add.make_args(residual)
    with_v = [t for t in terms if v in t.free_symbols]
    rest = [t for t in terms if v not in t.free_symbols]
    coefficients = [plain_coefficient(t, v) for t in with_v]
    if any(c is None for c in coefficients):
        part = sympy.Add(*with_v)
        a = sympy.diff(part, v)
        if v in a.free_symbols:
            return None
        rest.append(part.xreplace({v: sympy.Integer(0)}))
    else:
        a = sympy.Add(*coefficients)
    if a == 0:
        return None
    return a, sympy.Add(*rest)


def plain_coefficient(term, v):
    """c for a term `v` or `c*v` with c free of v, else None."""
    if term == v:
        return sympy.Integer(1)
    if term.is_Mul:
        factors = term.args
        if sum(1 for f in factors if v in f.free_symbols) == 1 and v in factors:
            return sympy.Mul(*[f for f in factors if f != v])
    return None


def explicit_solution(residual: sympy.Expr, v: sympy.Symbol):
    """expr with v = expr from residual == 0 when the residual is linear in v, else None."""
    split = linear_split(residual, v)
    if split is None:
        return None
    a, rest = split
    return -rest / a


def block_name(number: int, unknowns: Sequence) -> str:
    shown = ", ".join(v.name for v in unknowns[:MAX_NAMES])
    more = f", ... ({len(unknowns)} unknowns)" if len(unknowns) > MAX_NAMES else ""
    return f"block {number} ({shown}{more})"


def solve_block(equations: Sequence, unknowns: Sequence, incidence: Sequence,
                starts: Mapping, number: int):
    """The causal block for one BLT component (equations matched to unknowns)."""
    if len(equations) == 1:
        eq, v = equations[0], unknowns[0]
        expr = explicit_solution(eq.residual, v)
        if expr is not None:
            return Assign(v, expr, eq)
        return NonlinearSystem((v,), (eq.residual,), (), (starts.get(v, 0.0),), (eq,),
                               block_name(number, unknowns))
    linear = linear_system(equations, unknowns, incidence)
    if linear is not None:
        return linear
    return Tearing(equations, unknowns, incidence).system(starts, block_name(number, unknowns))


def linear_system(equations, unknowns, incidence):
    """`LinearSystem` if every residual is linear in the unknowns with coefficients free of them."""
    block = set(unknowns)
    zero = {v: sympy.Integer(0) for v in unknowns}
    matrix, rhs = [], []
    for eq, inc in zip(equations, incidence):
        row = []
        for v in unknowns:
            if v not in inc:
                row.append(sympy.Integer(0))
                continue
            split = linear_split(eq.residual, v)
            if split is None or split[0].free_symbols & block:
                return None
            row.append(split[0])
        matrix.append(tuple(row))
        rhs.append(-eq.residual.xreplace(zero))
    return LinearSystem(tuple(unknowns), tuple(matrix), tuple(rhs), tuple(equations))


class Tearing:
    """Greedy tearing of one nonlinear block (worklist, near-linear in the block size)."""

    def __init__(self, equations, unknowns, incidence):
        self.equations = list(equations)
        self.unknowns = list(unknowns)
        block = set(unknowns)
        self.left = [set(inc) & block for inc in incidence]  # unsolved unknowns per equation
        self.users: dict = {v: set() for v in unknowns}
        for k, vs in enumerate(self.left):
            for v in vs:
                self.users[v].add(k)
        self.active = set(range(len(equations)))
        self.inner, self.tears, self.residuals = [], [], []
        self.stuck: set = set()  # active equations with one unknown they cannot give explicitly

    def system(self, starts: Mapping, name: str) -> NonlinearSystem:
        queue = [k for k in range(len(self.equations)) if len(self.left[k]) <= 1]
        while self.active:
            self.drain(queue)
            if not self.active:
                break
            v = self.choose_tear()
            self.tears.append(v)
            queue = self.remove(v)
        self.tears.extend(v for v in self.unknowns if v in self.users)  # neither solved nor torn
        residuals = tuple(self.equations[k].residual for k in self.residuals)
        return NonlinearSystem(tuple(self.tears), residuals, tuple(self.inner),
                               tuple(starts.get(v, 0.0) for v in self.tears),
                               tuple(self.equations), name)

    def drain(self, queue: list) -> None:
        while queue:
            k = queue.pop()
            if k not in self.active:
                continue
            if not self.left[k]:
                self.active.discard(k)
                self.stuck.discard(k)
                self.residuals.append(k)
                continue
            if len(self.left[k]) > 1:
                continue
            (v,) = self.left[k]
            expr = explicit_solution(self.equations[k].residual, v)
            if expr is None:
                self.stuck.add(k)
                continue
            self.active.discard(k)
            self.stuck.discard(k)
            self.inner.append(Assign(v, expr, self.equations[k]))
            queue.extend(self.remove(v))

    def remove(self, v) -> list:
        """Mark v known; return the equations that may now be solvable or residual."""
        touched = []
        for k in self.users.pop(v, ()):
            self.left[k].discard(v)
            if len(self.left[k]) <= 1 and k in self.active:
                touched.append(k)
        return touched

    def choose_tear(self):
        """The only unknown of a stuck equation, else the unknown in most unsolved equations."""
        if self.stuck:
            return next(iter(self.left[min(self.stuck)]))
        order = {u: i for i, u in enumerate(self.unknowns)}
        return max(self.users, key=lambda u: (sum(1 for k in self.users[u] if k in self.active),
                                              -order[u]))
