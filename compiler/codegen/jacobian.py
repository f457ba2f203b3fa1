"""Symbolic Jacobians by forward propagation through the step chain (sparse).

For each computed value v, `D[v]` maps a seed (a state, or a Newton unknown) to the symbol or
number holding dv/dseed: dv/ds = sum over the names u in v's expression of d(expr)/du * du/ds.
Only non-zero entries are kept, so the cost follows the sparsity of the model.

Algebraic systems are differentiated implicitly, never by finite differences:
* a numeric linear solve A z = b gives dz/ds = A^-1 (db/ds - dA/ds z), one extra solve with
  the same matrix for all seed columns;
* a Newton solve F(z) = 0 gives dz/ds = -(dF/dz)^-1 dF/ds|z, with dF/dz the Newton Jacobian
  at the converged solution; the torn (inner) variables are then propagated with dz/ds.
Small linear systems were already turned into explicit steps by the lowering.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy

from compiler.codegen.differentiate import differentiate
from compiler.codegen.lower import LinearSolve, NewtonSolve, Step, names_in

ONE = 1


def _number(e):
    """e as a Python number if it is a (sympy) number, else None."""
    if isinstance(e, (int, float)):
        return e
    if e.is_Integer:
        return int(e)
    if e.is_Number:
        return float(e)
    return None


@dataclass
class Raw:
    """Lines of code made at emission time: `make(printer) -> list[str]`; defines `names`."""

    make: object
    names: tuple = ()


class Propagator:
    """Accumulates derivative steps; `D` is the derivative table (see module docstring)."""

    def __init__(self, syms, fresh):
        self.syms = syms
        self.fresh = fresh

    def total(self, expr, D: dict) -> dict:
        """d(expr)/d(seed) for every seed that expr depends on.

        Entries are Python numbers where both factors are numbers (fast, and cancellations
        such as d(phi_i - phi_(i-1)) through long sums cost no sympy work), else sympy.
        """
        num: dict = {}
        sym: dict = {}
        for u in sorted(names_in(expr)):
            du = D.get(u)
            if not du:
                continue
            pu = differentiate(expr, u)
            if pu == 0:
                continue
            pnum = _number(pu)
            for seed, d in du.items():
                dnum = _number(d)
                if pnum is not None and dnum is not None:
                    num[seed] = num.get(seed, 0) + pnum * dnum
                else:
                    sym.setdefault(seed, []).append(pu if dnum == 1 else pu * d)
        out = {}
        for seed in [*num, *(s for s in sym if s not in num)]:
            terms, n = sym.get(seed), num.get(seed, 0)
            if terms:
                e = sympy.Add(*terms, n) if n else sympy.Add(*terms)
                if e != 0:
                    out[seed] = e
            elif n != 0:
                out[seed] = n
        return out

    def named(self, derivs: dict, sink: list) -> dict:
        """Give each non-trivial derivative expression a temp step; return the table row."""
        row = {}
        for seed, e in derivs.items():
            if isinstance(e, (int, float)) or e.is_Number or e.is_Symbol:
                row[seed] = e
            else:
                name = self.fresh("d")
                sink.append(Step(name, e))
                row[seed] = self.syms.symbol(name)
        return row

    def step(self, step: Step, D: dict, sink: list) -> None:
        row = self.named(self.total(step.expr, D), sink)
        if row:
            D[step.target] = row

    def steps(self, steps, D, sink) -> None:
        for s in steps:
            self.step(s, D, sink)


def jacobian_items(prog, forward: list, propagator: Propagator, newton_jac: dict):
    """Items (steps and raw code) computing d(derivatives)/d(states), plus the entries.

    `forward` is the rhs body (its values are available); `newton_jac[k]` gives, for
    NewtonSolve system k, the code name of its residual function (returns r, dF/dz).
    Returns (items, entries) with entries = [(row, col, sympy expr)], sparse.
    """
    D: dict = {s: {s: ONE} for s in prog.states}
    items: list = []
    for item in forward:
        if isinstance(item, Step):
            propagator.step(item, D, items)
        elif isinstance(item, LinearSolve):
            _linear(item, D, items, propagator)
        else:
            _newton(item, D, items, propagator, newton_jac[item.system])
    col = {s: j for j, s in enumerate(prog.states)}
    entries = []
    for i, d in enumerate(prog.derivatives):
        for seed, e in D.get(d, {}).items():
            entries.append((i, col[seed], e))
    return items, sorted(entries, key=lambda entry: entry[:2])


def _solve_columns(n, rows, seeds, matrix_code, items, propagator, names, D):
    """Emit M[i, c] = rows[i][seed]; DZ = solve(matrix, M); D[name_i][seed] = DZ[i][c]."""
    tag = propagator.fresh("M").lstrip("@")
    outs = [[propagator.fresh("d") for _ in seeds] for _ in range(n)]

    def make(pr):
        lines = [f"_{tag} = _zeros(({n}, {len(seeds)}))"]
        for i, row in enumerate(rows):
            for c, seed in enumerate(seeds):
                e = row.get(seed)
                if e is not None:
                    lines.append(f"_{tag}[{i}, {c}] = {pr(e)}")
        lines.append(f"_{tag} = _solve({matrix_code(pr)}, _{tag}).tolist()")
        for i in range(n):
            for c in range(len(seeds)):
                lines.append(f"{pr(propagator.syms.symbol(outs[i][c]))} = _{tag}[{i}][{c}]")
        return lines

    items.append(Raw(make, tuple(x for r in outs for x in r)))
    for i, name in enumerate(names):
        D[name] = {seed: propagator.syms.symbol(outs[i][c]) for c, seed in enumerate(seeds)}


def _linear(item: LinearSolve, D, items, propagator):
    n = len(item.unknowns)
    z = [propagator.syms.symbol(u) for u in item.unknowns]
    rows = []
    for i in range(n):
        acc = dict(propagator.total(item.rhs[i], D))
        for k in range(n):
            for seed, e in propagator.total(item.matrix[i][k], D).items():
                acc[seed] = acc.get(seed, 0) - e * z[k]
        rows.append({s: e for s, e in acc.items() if e != 0})
    seeds = sorted({s for r in rows for s in r})
    if seeds:
        _solve_columns(n, rows, seeds, lambda pr: f"A{item.system}", items, propagator,
                       item.unknowns, D)


def _newton(item: NewtonSolve, D, items, propagator, fname):
    n = len(item.unknowns)
    fixed = dict(D)  # z held fixed: dF/ds at constant z, through the inner steps
    propagator.steps(item.inner, fixed, items)
    rows = [propagator.total(r, fixed) for r in item.residuals]
    seeds = sorted({s for r in rows for s in r})
    if seeds:
        tag = propagator.fresh("Fz").lstrip("@")

        def make_fz(pr, tag=tag):
            z = [pr(propagator.syms.symbol(u)) for u in item.unknowns]
            zarg = z[0] if n == 1 else "[" + ", ".join(z) + "]"
            args = "".join(", " + pr(propagator.syms.symbol(a)) for a in item.args)
            return [f"_{tag} = {fname}({zarg}{args})[1]"]

        items.append(Raw(make_fz))
        if n == 1:
            rows = [{s: -e / sympy.Symbol("@" + tag) for s, e in rows[0].items()}]
            D[item.unknowns[0]] = propagator.named(rows[0], items)
        else:
            neg = [{s: -e for s, e in r.items()} for r in rows]
            _solve_columns(n, neg, seeds, lambda pr, tag=tag: f"_{tag}", items, propagator,
                           item.unknowns, D)
    propagator.steps(item.inner, D, items)
