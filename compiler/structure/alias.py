"""Alias elimination: drop `a = b`, `a = -b` and `a = <parameter expression>` equations.

Each alias class keeps one representative: the variable with the better attributes (a reinit
target, then the class's stateSelect, a fixed start, being differentiated, having a start, a
short name); the class takes the most explicit stateSelect of its members.
The others are replaced by `±representative` (or by the constant) everywhere, their derivatives
by `±der(representative)` (or 0). Start and fixed attributes merge into the representative;
two fixed starts that disagree are an error naming both variables. Passes repeat until no
equation has alias shape any more (substitution can turn `a = b - c` into an alias).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping

import sympy

from compiler.dae import DAE, DaeEquation, DaeVar, der_symbol
from compiler.structure.report import structure_error
from compiler.structure.startpoint import parameter_values, to_float
from compiler.structure.system import System, make_system
from pshev_dsl.diagnostics import InitializationError


@dataclass(frozen=True)
class AliasResult:
    system: System
    aliases: tuple  # ((eliminated Symbol, Expr over remaining symbols), ...)
    substitution: Mapping  # eliminated variable or derivative Symbol -> Expr
    fixed_sources: Mapping  # representative Symbol -> the DaeVar whose fixed start it carries


class SignedUnionFind:
    """Classes of variables equal up to sign; a class may also equal a known expression."""

    def __init__(self):
        self.parent: dict = {}
        self.sign: dict = {}
        self.constant: dict = {}  # root -> (expr, DaeEquation): root = expr

    def find(self, x):
        """(root, s) with x = s * root."""
        path = []
        while self.parent.get(x, x) != x:
            path.append(x)
            x = self.parent[x]
        acc = 1
        for node in reversed(path):
            acc *= self.sign[node]
            self.parent[node], self.sign[node] = x, acc
        return x, (self.sign[path[0]] if path else 1)

    def union(self, a, b, s: int, eq) -> bool:
        """Record a = s*b; False when a and b are already related or both are constants."""
        (ra, sa), (rb, sb) = self.find(a), self.find(b)
        if ra == rb or (ra in self.constant and rb in self.constant):
            return False
        k = s * sa * sb  # ra = k * rb
        if ra in self.constant:
            ra, rb = rb, ra
        self.parent[ra], self.sign[ra] = rb, k
        return True

    def fix(self, a, expr, eq) -> bool:
        """Record a = expr (a known expression); False when the class already has one."""
        root, s = self.find(a)
        if root in self.constant:
            return False
        self.constant[root] = (s * expr, eq)
        return True


def alias_shape(residual: sympy.Expr, candidates, parameters):
    """('pair', a, b, s) for a = s*b, ('const', a, expr) for a = expr, else None."""
    syms = residual.free_symbols
    unknown = [s for s in syms if s in candidates]
    if len(unknown) == 2 and len(syms) == 2:
        return pair_shape(residual)
    if len(unknown) == 1 and all(s in parameters for s in syms if s != unknown[0]):
        return constant_shape(residual, unknown[0])
    return None


def signed_symbol(term):
    """(sign, symbol) if term is `x` or `-x`, else None."""
    if term.is_Symbol:
        return 1, term
    if term.is_Mul and len(term.args) == 2 and term.args[0] == -1 and term.args[1].is_Symbol:
        return -1, term.args[1]
    return None


def pair_shape(residual):
    if not residual.is_Add or len(residual.args) != 2:
        return None
    first, second = (signed_symbol(t) for t in residual.args)
    if first is None or second is None:
        return None
    (s1, a), (s2, b) = first, second
    return ("pair", a, b, -s1 * s2)


def constant_shape(residual, a):
    terms = sympy.Add.make_args(residual)
    with_a = [t for t in terms if a in t.free_symbols]
    if len(with_a) != 1 or signed_symbol(with_a[0]) is None:
        return None
    coefficient = signed_symbol(with_a[0])[0]
    rest = sympy.Add(*[t for t in terms if t is not with_a[0]])
    return ("const", a, -coefficient * rest)


# An alias class takes the most explicit stateSelect of its members: a user's `never` on one
# alias is not overruled by the `default` of a connector variable.
MERGE_RANK = {"default": 0, "avoid": 1, "never": 2, "prefer": 3, "always": 4}


def merged_state_select(variables) -> str:
    return max((v.state_select for v in variables), key=lambda s: MERGE_RANK.get(s, 0))


def representative_key(var: DaeVar, state_select: str, differentiated: bool, reinit: bool,
                       index: int):
    return (reinit, var.state_select == state_select, var.fixed, differentiated,
            var.start is not None, -var.name.count("."), -index)


@dataclass
class AliasPass:
    """Mutable state of one alias-elimination pass."""

    equations: list
    variables: list
    attributes: dict
    derivative: dict
    sources: dict  # symbol -> DaeVar its fixed start came from
    parameters: frozenset
    reinit: frozenset
    parameter_values: dict
    order: dict = dataclasses.field(default_factory=dict)  # variable -> declaration index

    def run(self) -> dict:
        """Eliminate what has alias shape; return the substitution made (empty: nothing)."""
        uf, kept = SignedUnionFind(), []
        candidates = set(self.variables)
        for eq in self.equations:
            shape = alias_shape(eq.residual, candidates, self.parameters)
            if not self.record(uf, shape, eq):
                kept.append(eq)
        substitution = self.substitution(uf)
        self.equations = [substitute(eq, substitution) for eq in kept]
        self.variables = [v for v in self.variables if v not in substitution]
        return substitution

    def record(self, uf: SignedUnionFind, shape, eq) -> bool:
        if shape is None:
            return False
        if shape[0] == "pair":
            return uf.union(shape[1], shape[2], shape[3], eq)
        return uf.fix(shape[1], shape[2], eq)

    def substitution(self, uf: SignedUnionFind) -> dict:
        classes: dict = {}
        self.order = {v: i for i, v in enumerate(self.variables)}
        for v in self.variables:
            root, sign = uf.find(v)
            classes.setdefault(root, []).append((v, sign))
        out: dict = {}
        for root, members in classes.items():
            if root in uf.constant:
                self.eliminate_to_constant(members, *uf.constant[root], out)
            elif len(members) > 1:
                self.eliminate_to_representative(members, out)
        return out

    def eliminate_to_representative(self, members, out: dict) -> None:
        order = self.order
        select = merged_state_select(self.attributes[v] for v, _ in members)
        rep, rep_sign = max(members, key=lambda m: representative_key(
            self.attributes[m[0]], select, m[0] in self.derivative, m[0] in self.reinit,
            order[m[0]]))
        relative = [(v, s * rep_sign) for v, s in members]  # v = sign * rep
        self.merge_attributes(rep, relative)
        self.attributes[rep] = dataclasses.replace(self.attributes[rep], state_select=select)
        for v, sign in relative:
            if v != rep:
                out[v] = sign * rep
                if v in self.derivative:
                    out[self.derivative.pop(v)] = sign * self.derivative_of(rep)

    def derivative_of(self, sym):
        if sym not in self.derivative:
            self.derivative[sym] = der_symbol(sym)
        return self.derivative[sym]

    def eliminate_to_constant(self, members, value, eq, out: dict) -> None:
        for v, sign in members:
            var = self.attributes[v]
            if var.fixed:
                self.check_fixed_constant(v, sign * value, eq)
            out[v] = sign * value
            if v in self.derivative:
                out[self.derivative.pop(v)] = sympy.Integer(0)

    def merge_attributes(self, rep, relative) -> None:
        starts = [(v, plain(s * sympy.sympify(self.attributes[v].start))) for v, s in relative
                  if self.attributes[v].start is not None]
        fixed = [(v, st) for v, st in starts if self.attributes[v].fixed]
        fixed.sort(key=lambda item: item[0] != rep)
        for v, st in fixed[1:]:
            self.check_fixed_pair(fixed[0], (v, st), relative)
        rep_var = self.attributes[rep]
        if fixed:
            source, start = fixed[0]
            self.attributes[rep] = dataclasses.replace(rep_var, start=start, fixed=True)
            self.sources[rep] = self.sources.get(source, self.attributes[source])
        elif rep_var.start is None and starts:
            self.attributes[rep] = dataclasses.replace(rep_var, start=starts[0][1])
        if self.attributes[rep].nominal is None:
            nominal = next((self.attributes[v].nominal for v, _ in relative
                            if self.attributes[v].nominal is not None), None)
            self.attributes[rep] = dataclasses.replace(self.attributes[rep], nominal=nominal)

    def same_value(self, a, b) -> bool:
        x, y = to_float(a, self.parameter_values), to_float(b, self.parameter_values)
        if x is None or y is None:
            return sympy.simplify(sympy.sympify(a) - b) == 0
        return abs(x - y) <= 1e-12 * max(1.0, abs(x), abs(y))

    def check_fixed_pair(self, first, second, relative) -> None:
        if self.same_value(first[1], second[1]):
            return
        signs = dict(relative)
        (a, _), (b, _) = first, second
        va, vb = self.sources.get(a, self.attributes[a]), self.sources.get(b, self.attributes[b])
        relation = f"`{a.name} = {'-' if signs[a] * signs[b] < 0 else ''}{b.name}`"
        raise structure_error(
            f"conflicting fixed start values: `{va.name}` (start = {va.start}) and `{vb.name}` "
            f"(start = {vb.start}) are aliases ({relation}), so both starts cannot hold",
            variables=[a, b], attributes={a: va, b: vb}, cls=InitializationError)

    def check_fixed_constant(self, v, value, eq) -> None:
        var = self.sources.get(v, self.attributes[v])
        if self.same_value(self.attributes[v].start, value):
            return
        raise structure_error(
            f"conflicting fixed start value: `{var.name}` has fixed start {var.start}, but the "
            f"equations make `{v.name}` = {value}", equations=[eq], variables=[v],
            attributes={v: var}, cls=InitializationError)


def plain(value):
    """Numbers as Python floats, expressions (of parameters) as they are."""
    return float(value) if isinstance(value, sympy.Basic) and value.is_number else value


def substitute(eq: DaeEquation, substitution: Mapping) -> DaeEquation:
    if not substitution or not (eq.residual.free_symbols & substitution.keys()):
        return eq
    return dataclasses.replace(eq, residual=eq.residual.xreplace(substitution))


def reinit_targets(dae: DAE) -> frozenset:
    out = set()
    for clause in dae.when_clauses:
        for _condition, actions in clause.branches:
            out.update(a[1] for a in actions if a and a[0] == "reinit")
    return frozenset(out)


def with_default_start(var: DaeVar) -> DaeVar:
    """A fixed start without a value is 0 (the default start of a Real)."""
    return dataclasses.replace(var, start=0.0) if var.fixed and var.start is None else var


def eliminate_aliases(dae: DAE) -> AliasResult:
    """Remove alias equations from the DAE; the rest as a `System` over the representatives."""
    continuous = [v.symbol for v in dae.of_kind("continuous")]
    known = set(continuous)
    work = AliasPass(
        equations=list(dae.equations), variables=continuous,
        attributes={v.symbol: with_default_start(v) for v in dae.of_kind("continuous")},
        derivative={s: d for s, d in dae.derivatives.items() if s in known},
        sources={}, parameters=frozenset(v.symbol for v in dae.of_kind("parameter", "constant")),
        reinit=reinit_targets(dae), parameter_values=parameter_values(dae))
    total: dict = {}
    while True:
        step = work.run()
        if not step:
            break
        total = {k: e.xreplace(step) for k, e in total.items()}
        total.update(step)
    return AliasResult(build_system(dae, work), ordered_aliases(dae, total), total,
                       dict(work.sources))


def build_system(dae: DAE, work: AliasPass) -> System:
    present = set()
    for eq in work.equations:
        present |= eq.residual.free_symbols
    derivative = {s: d for s, d in work.derivative.items() if d in present}
    attributes = {v: work.attributes[v] for v in work.variables}
    inputs = frozenset(v.symbol for v in dae.of_kind("input"))
    return make_system(work.equations, work.variables, derivative, attributes,
                       parameters=work.parameters, inputs=inputs, time=dae.time)


def ordered_aliases(dae: DAE, total: Mapping) -> tuple:
    out = []
    for v in dae.of_kind("continuous"):
        if v.symbol in total:
            out.append((v.symbol, total[v.symbol]))
        d = dae.derivatives.get(v.symbol)
        if d is not None and d in total:
            out.append((d, total[d]))
    return tuple(out)
