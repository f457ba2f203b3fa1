"""Solving the BLT blocks: explicit assignments, linear systems, and torn nonlinear systems.

* One equation, linear in its unknown (sympy: the derivative does not contain it) -> `Assign`
  (a coefficient that may vanish at run time is accepted: it is a division).
* One equation otherwise -> a one-unknown `NonlinearSystem`.
* Several equations whose residuals are linear in the block unknowns with coefficients free of
  them -> `LinearSystem` (A z = b). Such a block is first torn with safe pivots only (solved
  for unknowns whose coefficient is a number or a parameter expression): if that leaves fewer
  unknowns, the result is a smaller `LinearSystem` in the tear variables followed by `Assign`s
  of the others (unless substituting them nests deeply or swells the residuals).
* Otherwise tearing, Elmqvist-Otter style: equations with a single unsolved unknown that they
  give explicitly become inner assignments, first come first served (breadth-first from the
  tear variables, so each unknown comes from the nearest equation: a limiter's `v_out = if
  ... then vps ...` gives exactly vps, OpAmps.SchmittTrigger), those with a safe pivot (a number or
  parameter coefficient) first: one that divides by a variable coefficient waits until no
  safe one is left (Electrical.Analog.Examples.Resistor: `i` from `v = R_actual*i`, not from
  `LossPower = v*i`, whose v is 0 at t = 0); when none is left, a tear variable is chosen
  (the only unknown of an equation that cannot be solved for it, else the unknown that most
  unsolved equations cannot be solved for, then the one that most cannot be solved for with
  a safe pivot, then the most frequent) -> `NonlinearSystem` with the tear variables as
  iteration unknowns and the unused equations as residuals.
"""
from __future__ import annotations

from collections import deque
from typing import Mapping, Sequence

import sympy

from compiler.structure.causal import Assign, LinearSystem, NonlinearSystem

MAX_NAMES = 6
SWELL = 20  # a torn linear block may grow its residuals to this many times the block
MAX_DEPTH = 40  # ... and nest at most this many substituted assignments (recursion depth)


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


def safe_solution(parameters: frozenset):
    """Like `explicit_solution`, but only where the coefficient is a number or a parameter
    expression, so that a torn linear block never divides by a quantity that may vanish."""
    def solve(residual, v):
        split = linear_split(residual, v)
        if split is None or not split[0].free_symbols <= parameters:
            return None
        return -split[1] / split[0]
    return solve


def block_name(number: int, unknowns: Sequence) -> str:
    shown = ", ".join(v.name for v in unknowns[:MAX_NAMES])
    more = f", ... ({len(unknowns)} unknowns)" if len(unknowns) > MAX_NAMES else ""
    return f"block {number} ({shown}{more})"


def solve_block(equations: Sequence, unknowns: Sequence, incidence: Sequence,
                starts: Mapping, number: int, parameters: frozenset = frozenset()) -> list:
    """The causal blocks for one BLT component (equations matched to unknowns), in order."""
    name = block_name(number, unknowns)
    if len(equations) == 1:
        eq, v = equations[0], unknowns[0]
        expr = explicit_solution(eq.residual, v)
        if expr is not None:
            return [Assign(v, expr, eq)]
        return [NonlinearSystem((v,), (eq.residual,), (), (starts.get(v, 0.0),), (eq,), name)]
    linear = linear_system(equations, unknowns, incidence)
    if linear is not None:
        return torn_linear(equations, unknowns, incidence, parameters) or [linear]
    torn = Tearing(equations, unknowns, incidence, explicit_solution,
                   safe_solution(parameters)).run()
    return [torn.nonlinear(starts, name)]


def linear_rows(residuals, unknowns, incidence):
    """(A, b) with residuals = A z - b, or None if some residual is not linear in z."""
    block = set(unknowns)
    zero = {v: sympy.Integer(0) for v in unknowns}
    matrix, rhs = [], []
    for residual, inc in zip(residuals, incidence):
        row = []
        for v in unknowns:
            if v not in inc:
                row.append(sympy.Integer(0))
                continue
            split = linear_split(residual, v)
            if split is None or split[0].free_symbols & block:
                return None
            row.append(split[0])
        matrix.append(tuple(row))
        rhs.append(-residual.xreplace(zero))
    return tuple(matrix), tuple(rhs)


def linear_system(equations, unknowns, incidence):
    """`LinearSystem` if every residual is linear in the unknowns with coefficients free of them."""
    rows = linear_rows([e.residual for e in equations], unknowns, incidence)
    if rows is None:
        return None
    return LinearSystem(tuple(unknowns), rows[0], rows[1], tuple(equations))


def expression_size(expr, cap: int) -> int:
    n = 0
    for _ in sympy.preorder_traversal(expr):
        n += 1
        if n > cap:
            break
    return n


def substitution_is_small(equations, torn: "Tearing") -> bool:
    """Whether substituting the inner assignments into the residuals stays shallow and small
    (estimated from the assignments before building anything: chains nest deeply)."""
    budget = SWELL * sum(expression_size(e.residual, 10**6) for e in equations) + 200
    depth, size = {}, {}
    for a in torn.inner:
        used = [s for s in a.expr.free_symbols if s in depth]
        depth[a.target] = 1 + max((depth[s] for s in used), default=0)
        size[a.target] = expression_size(a.expr, budget) + sum(size[s] for s in used)
        if depth[a.target] > MAX_DEPTH or size[a.target] > budget:
            return False
    total = 0
    for k in torn.residuals:
        r = equations[k].residual
        total += expression_size(r, budget) + sum(size.get(s, 0) for s in r.free_symbols)
    return total <= budget


def torn_linear(equations, unknowns, incidence, parameters) -> list | None:
    """A linear block torn with safe pivots: a LinearSystem in the tear variables, followed by
    the inner assignments. None when tearing gains nothing or the substitution grows too much."""
    torn = Tearing(equations, unknowns, incidence, safe_solution(parameters)).run()
    if len(torn.tears) == len(unknowns) or not substitution_is_small(equations, torn):
        return None
    substitution: dict = {}
    for a in torn.inner:
        substitution[a.target] = a.expr.xreplace(substitution)
    residuals = [equations[k].residual.xreplace(substitution) for k in torn.residuals]
    tears = frozenset(torn.tears)
    rows = linear_rows(residuals, torn.tears, [r.free_symbols & tears for r in residuals])
    if rows is None:
        return None
    return [LinearSystem(tuple(torn.tears), rows[0], rows[1], tuple(equations)), *torn.inner]


class Tearing:
    """Greedy tearing of one block (worklist, near-linear in the block size).

    `solve(residual, v)` gives v explicitly or None; `run()` fills `inner` (Assigns in order),
    `tears` (iteration variables) and `residuals` (indices of the equations left over).
    """

    def __init__(self, equations, unknowns, incidence, solve, safe=None):
        self.equations = list(equations)
        self.unknowns = list(unknowns)
        self.solve = solve
        self.safe = safe  # the solutions that never divide by a variable (None: all are)
        self.safe_solutions: dict = {}
        self.deferred: list = []  # equations whose one unknown needs a division by a variable
        block = set(unknowns)
        self.left = [set(inc) & block for inc in incidence]  # unsolved unknowns per equation
        self.users: dict = {v: set() for v in unknowns}
        for k, vs in enumerate(self.left):
            for v in vs:
                self.users[v].add(k)
        self.active = set(range(len(equations)))
        self.solutions: dict = {}  # (equation index, unknown) -> expr or None
        self.inner, self.tears, self.residuals = [], [], []
        self.stuck: set = set()  # active equations with one unknown they cannot give explicitly

    def run(self) -> "Tearing":
        queue = deque(k for k in range(len(self.equations)) if len(self.left[k]) <= 1)
        while self.active:
            self.drain(queue)
            if not self.active:
                break
            if self.take_deferred():
                queue = deque()
                continue
            v = self.choose_tear()
            self.tears.append(v)
            queue = deque(self.remove(v))
        self.tears.extend(v for v in self.unknowns if v in self.users)  # neither solved nor torn
        return self

    def nonlinear(self, starts: Mapping, name: str) -> NonlinearSystem:
        residuals = tuple(self.equations[k].residual for k in self.residuals)
        return NonlinearSystem(tuple(self.tears), residuals, tuple(self.inner),
                               tuple(starts.get(v, 0.0) for v in self.tears),
                               tuple(self.equations), name)

    def drain(self, queue: deque) -> None:
        """Assign the equations that have one unknown left, first come first served: an
        equation that gives its unknown directly from the tear variables is used for it
        before a longer chain of assignments can reach that unknown and leave the equation as
        a residual (each unknown from the fewest steps, so the least rounding: a limiter's
        `v_out = if ... then vps ...` gives exactly vps, not v_in - r2.v rounded)."""
        while queue:
            k = queue.popleft()
            if k not in self.active or len(self.left[k]) > 1:
                continue
            if not self.left[k]:
                self.active.discard(k)
                self.stuck.discard(k)
                self.residuals.append(k)
                continue
            (v,) = self.left[k]
            expr = self.solution(k, v)
            if expr is None:
                self.stuck.add(k)
                continue
            if self.safe is not None and self.safe_solution(k, v) is None:
                self.deferred.append(k)  # solved only when no safe pivot is left
                continue
            self.assign(k, v, expr, queue)

    def assign(self, k: int, v, expr, queue: deque) -> None:
        self.active.discard(k)
        self.stuck.discard(k)
        self.inner.append(Assign(v, expr, self.equations[k]))
        queue.extend(self.remove(v))

    def take_deferred(self) -> bool:
        """Solve the first deferred equation that still has one unknown (a division by a
        variable coefficient), when no equation has a safe pivot; False if there is none."""
        while self.deferred:
            k = self.deferred.pop(0)
            if k in self.active and len(self.left[k]) == 1:
                (v,) = self.left[k]
                queue: deque = deque()
                self.assign(k, v, self.solution(k, v), queue)
                self.drain(queue)
                return True
        return False

    def safe_solution(self, k: int, v):
        if (k, v) not in self.safe_solutions:
            self.safe_solutions[k, v] = self.safe(self.equations[k].residual, v)
        return self.safe_solutions[k, v]

    def remove(self, v) -> list:
        """Mark v known; return the equations that may now be solvable or residual."""
        touched = []
        for k in self.users.pop(v, ()):
            self.left[k].discard(v)
            if len(self.left[k]) <= 1 and k in self.active:
                touched.append(k)
        return touched

    def solution(self, k: int, v):
        if (k, v) not in self.solutions:
            self.solutions[k, v] = self.solve(self.equations[k].residual, v)
        return self.solutions[k, v]

    def choose_tear(self):
        """The only unknown of a stuck equation; else the unknown that most unsolved equations
        cannot be solved for (it must be known for them anyway), then the most frequent one."""
        if self.stuck:
            return next(iter(self.left[min(self.stuck)]))
        order = {u: i for i, u in enumerate(self.unknowns)}

        def score(u):
            active = [k for k in self.users[u] if k in self.active]
            implicit = sum(1 for k in active if self.solution(k, u) is None)
            unsafe = 0 if self.safe is None else \
                sum(1 for k in active if self.safe_solution(k, u) is None)
            return (implicit, unsafe, len(active), -order[u])
        return max(self.users, key=score)
