"""`derive`: a target (e.g. the vehicle jerk der(vehicle.a)) in closed form over chosen knowns.

The algorithm, on the DAE of the model:
 1. parameters bound to another parameter are renamed to it (lever.i1 -> i1), floats become
    exact rationals;
 2. phase 1 (compiler.symbolic.reduce): aliases, definitions and algebraic variables are
    substituted away, except the variables of the target and of the knowns;
 3. phase 2, by increasing differentiation level n: the residuals that the target needs are
    differentiated (an equation whose highest order is o is used up to n - o times), found by a
    search from the target's unknowns that stops at the knowns; the unknowns that occur
    linearly are eliminated exactly (compiler.symbolic.linear). The first level at which the
    target is determined gives the result, so no equation is differentiated more than needed.
 4. the result is simplified (collected by the knowns, coefficients factored); with
    `solve_for`, the relation target = given is solved for that known.
Failures are PshevErrors that name what is missing: unknown variables, the unknowns that
remain when the knowns are not enough, the relation among the knowns when they are dependent.
"""
from __future__ import annotations

import dataclasses
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

import sympy

from compiler.symbolic.calculus import TimeDerivative, exact_numbers
from compiler.symbolic.linear import LinearSystem, Outcome
from compiler.symbolic.names import (NameResolver, parse_request_expression, split_order,
                                     symbol_at)
from compiler.symbolic.reduce import Residual, canonical, reduce_residuals
from pshev_dsl.diagnostics import PshevError, UsageError

VARYING_KINDS = ("continuous", "input")
PARAMETER_KINDS = ("parameter", "constant")


class DerivationError(PshevError):
    """The target cannot be derived from the given knowns (the message says why)."""

    kind = "error"


@dataclass(frozen=True)
class Derivation:
    """`target == expression`; with `solve_for`, also `solve_for == solved` at target = given.

    symbols: every symbol of `expression`/`solved` -> ('known' | 'parameter' | 'given' |
    'discrete', model name). parameter_values: parameter symbol -> float.
    """

    model: str
    target_text: str
    target: sympy.Expr
    expression: sympy.Expr
    knowns: tuple
    solve_for: Optional[sympy.Symbol] = None
    given: Optional[sympy.Expr] = None
    solved: Optional[sympy.Expr] = None
    symbols: Mapping = field(default_factory=dict)
    parameter_values: Mapping = field(default_factory=dict)
    equations_used: tuple = ()
    level: int = 0
    seconds: float = 0.0

    @property
    def result(self) -> sympy.Expr:
        """The solved rate law when solving, else the target's expression."""
        return self.solved if self.solve_for is not None else self.expression

    @property
    def result_symbol(self):
        return self.solve_for if self.solve_for is not None else self.target

    def unused_knowns(self) -> tuple:
        used = self.expression.free_symbols
        return tuple(k for k in self.knowns if k not in used)


# ====================================================================== the model seen here
class ModelView:
    """The DAE as the derivation needs it: kinds, what varies, parameter aliases and values."""

    def __init__(self, dae):
        self.dae = dae
        self.kinds = {v.name: v.kind for v in dae.variables if v.type != "String"}
        self.varying_bases = {n for n, k in self.kinds.items() if k in VARYING_KINDS}
        self.alias = self._parameter_aliases()
        self.values = self._parameter_values()
        self.ddt = TimeDerivative(self.varying)

    def varying(self, sym) -> bool:
        return split_order(sym.name)[0] in self.varying_bases

    def is_parameter(self, sym) -> bool:
        return self.kinds.get(sym.name) in PARAMETER_KINDS

    def _parameter_aliases(self) -> dict:
        params = {v.symbol: v for v in self.dae.variables if v.kind in PARAMETER_KINDS}
        alias = {}
        for sym, v in params.items():
            target, seen = v.binding, {sym}
            while isinstance(target, sympy.Symbol) and target in params and target not in seen:
                seen.add(target)
                nxt = params[target].binding
                if not (isinstance(nxt, sympy.Symbol) and nxt in params):
                    break
                target = nxt
            if isinstance(target, sympy.Symbol) and target in params and target != sym:
                alias[sym] = target
        return alias

    def _parameter_values(self) -> dict:
        by_sym = {v.symbol: v for v in self.dae.variables if v.kind in PARAMETER_KINDS}
        values: dict = {}
        for sym in self.dae.parameter_order:
            b = by_sym[sym].binding
            if b is None or isinstance(b, (bool, sympy.logic.boolalg.Boolean)):
                continue
            e = sympy.sympify(b).xreplace(values)
            if e.is_number:
                values[sym] = sympy.Float(e)
        return {s: float(v) for s, v in values.items()}

    def residuals(self) -> list:
        out = []
        for k, eq in enumerate(self.dae.equations):
            r = exact_numbers(sympy.sympify(eq.residual).xreplace(self.alias))
            out.append(Residual(canonical(sympy.expand(r), self.varying), frozenset([(k, 0)])))
        return out


# ====================================================================== the request
@dataclass(frozen=True)
class Request:
    target_text: str
    target: sympy.Expr
    knowns: tuple
    known_texts: tuple
    solve_for: Optional[sympy.Symbol]
    given: Optional[sympy.Expr]


def parse_request(view: ModelView, target: str, knowns: Sequence[str],
                  solve_for: Optional[str] = None, given: Optional[str] = None) -> Request:
    resolver = NameResolver(view.kinds)
    target_expr = _parse(view, resolver, target, "--target").xreplace(view.alias)
    if not any(view.varying(s) for s in target_expr.free_symbols):
        raise UsageError(f"--target '{target}' has no model variable in it")
    known_syms = []
    for text in knowns:
        sym = _parse(view, resolver, text, "--known")
        if not isinstance(sym, sympy.Symbol) or not view.varying(sym):
            raise UsageError(f"--known '{text}' must be a model variable or der(...) of one "
                             "(parameters are known anyway)")
        if sym in known_syms:
            raise UsageError(f"--known '{text}' is given twice")
        if sym in target_expr.free_symbols:
            raise UsageError(f"--known '{text}' occurs in the target itself")
        known_syms.append(sym)
    solve_sym = given_expr = None
    if solve_for is not None:
        solve_sym = _parse(view, resolver, solve_for, "--solve-for")
        if solve_sym not in known_syms:
            raise UsageError(f"--solve-for '{solve_for}' must be one of the knowns "
                             f"({', '.join(str(k) for k in known_syms) or 'none given'})")
        given_expr = _given(view, resolver, given, target_expr, target)
    elif given is not None:
        raise UsageError("--given needs --solve-for (the known to solve for)")
    return Request(target, target_expr, tuple(known_syms), tuple(knowns), solve_sym, given_expr)


def _parse(view, resolver, text, what, free_names=False):
    return parse_request_expression(text, resolver, what, view.ddt, free_names)


def _given(view, resolver, given, target_expr, target_text):
    if given is None:
        if isinstance(target_expr, sympy.Symbol):
            return target_expr
        raise UsageError("--solve-for needs --given TARGET=VALUE when the target is an expression")
    lhs, sep, rhs = given.partition("=")
    if not sep or not rhs.strip():
        raise UsageError(f"--given needs TARGET=VALUE, got '{given}'")
    left = _parse(view, resolver, lhs, "--given").xreplace(view.alias)
    if sympy.expand(left - target_expr) != 0:
        raise UsageError(f"--given: '{lhs.strip()}' is not the target '{target_text}'")
    return _parse(view, resolver, rhs, "--given", free_names=True).xreplace(view.alias)


# ====================================================================== the search
class Search:
    """Phase 2: differentiation levels, equation instances and elimination attempts."""

    def __init__(self, view: ModelView, residuals: list, request: Request, protected: set):
        self.view = view
        self.res = residuals
        self.request = request
        self.protected = protected
        self.knowns = set(request.knowns)
        self.instances: dict = {}
        self.orders = []
        self.occ: dict = {}
        for rid, r in enumerate(residuals):
            orders: dict = {}
            for s in r.expr.free_symbols:
                if view.varying(s):
                    b, k = split_order(s.name)
                    orders.setdefault(b, set()).add(k)
            self.orders.append(orders)
            for b in orders:
                self.occ.setdefault(b, set()).add(rid)
        self.top = [max((max(ks) for ks in o.values()), default=0) for o in self.orders]
        self.rough = [_nonsmooth_bases(r.expr, view.varying) for r in residuals]
        self.target_bases = {split_order(s.name)[0] for s in request.target.free_symbols}
        self.protected_order: dict = {}  # base -> lowest order of it in the request
        for s in list(request.knowns) + [t for t in request.target.free_symbols
                                         if view.varying(t)]:
            b, k = split_order(s.name)
            self.protected_order[b] = min(self.protected_order.get(b, k), k)
        for orders in self.orders:  # a = R*der(der(phi)): phi is the target too, for messages
            if len(orders) == 2 and set(orders) & self.target_bases:
                self.target_bases |= set(orders)

    def unknown(self, sym) -> bool:
        return self.view.varying(sym) and sym not in self.knowns

    def instance(self, rid: int, d: int):
        key = (rid, d)
        if key not in self.instances:
            base = self.res[rid].expr if d == 0 else self.view.ddt(self.instance(rid, d - 1))
            self.instances[key] = base
        return self.instances[key]

    def select(self, level: int, leading: bool) -> list:
        """The instances (residual, times differentiated) reachable from the target's unknowns.

        A needed unknown x^(k) brings in every residual with x at some order j <= k,
        differentiated k - j times if that stays within `level`. The unknowns of a chosen
        instance become needed in turn; with `leading`, only each base's highest order there
        (lower orders are coefficients that cancel in the combination, as the spring and
        damper terms do). Never followed: the variables of the knowns and the target below
        their orders in the request (state-like terms, whose own equations do not help), and
        a variable into a residual that holds it only inside min, max, abs or if-expressions
        (limiters, whose derivatives are piecewise and do not help either).
        """
        seeds = [s for s in self.request.target.free_symbols if self.unknown(s)]
        needed, seen, chosen = deque(seeds), set(seeds), set()
        while needed:
            base, k = split_order(needed.popleft().name)
            for rid in sorted(self.occ.get(base, ())):
                if base in self.rough[rid]:
                    continue
                for j in sorted(self.orders[rid][base]):
                    d = k - j
                    if d < 0 or self.top[rid] + d > level or (rid, d) in chosen:
                        continue
                    chosen.add((rid, d))
                    for t in self._followed(self.instance(rid, d), leading):
                        if t in seen or not self.unknown(t):
                            continue
                        tb, tk = split_order(t.name)
                        if tk < self.protected_order.get(tb, -1):
                            continue
                        seen.add(t)
                        needed.append(t)
        return sorted(chosen)

    def _followed(self, expr, leading: bool):
        syms = [s for s in expr.free_symbols if self.view.varying(s)]
        if not leading:
            return syms
        top: dict = {}
        for s in syms:
            b, k = split_order(s.name)
            top[b] = max(top.get(b, -1), k)
        return [symbol_at(b, k) for b, k in top.items()]

    def attempt(self, level: int, leading: bool = True, keep=None) -> Outcome:
        keys = self.select(level, leading)
        rows = [(key, self.instance(*key)) for key in keys]
        return LinearSystem(rows, self.request.target, self.unknown, keep or _keep_score,
                            self.knowns).solve()

    def report_score(self, sym):
        """For messages: keep free what a user would add as a known (not the target's own
        variables; top-level names; high orders, like the knowns of a jerk law)."""
        base, order = split_order(sym.name)
        return (base not in self.target_bases, -base.count("."), order, -len(base))

    def check_known_relations(self) -> None:
        """Residuals made only of the knowns' variables (lever kinematics between measured
        angles, say) give relations among the knowns once differentiated to their orders."""
        rels = []
        for rid, orders in enumerate(self.orders):
            if not orders or not set(orders) <= self.protected:
                continue
            for d in range(0, self.levels()[-1] - self.top[rid] + 1):
                inst = self.instance(rid, d)
                syms = [s for s in inst.free_symbols if self.view.varying(s)]
                if syms and all(s in self.knowns for s in syms) and not any(
                        s.name == "time" for s in inst.free_symbols):
                    rels.append(inst)
        _check_relations(Outcome(None, (), (), tuple(rels)), self.knowns)

    def levels(self) -> range:
        orders = [split_order(s.name)[1] for s in self.request.target.free_symbols
                  if self.view.varying(s)] + [split_order(k.name)[1] for k in self.knowns]
        low = max(1, min(orders, default=1))
        return range(low, max(orders, default=1) + 1)

    def run(self):
        """(outcome, level) of the first level that determines the target, else
        (the failure to report, None).

        Levels run from the lowest order in the request to the highest, with the search that
        follows leading orders; at the top level the search that follows every order comes
        as a fallback.
        """
        self.check_known_relations()
        last = None
        for level in self.levels():
            out = self.attempt(level)
            _check_relations(out, self.knowns)
            if out.value is not None:
                return out, level
            last = out
        top = self.levels()[-1]
        out = self.attempt(top, leading=False)
        _check_relations(out, self.knowns)
        if out.value is not None:
            return out, top
        return self.report(), None

    def report(self) -> Outcome:
        """The failure to show: at the top level, or the highest level below it that leaves
        unknowns other than the target's own variables (the target left free says nothing)."""
        out = None
        for level in reversed(self.levels()):
            out = self.attempt(level, keep=self.report_score)
            free = [s for s in out.free if split_order(s.name)[0] not in self.target_bases]
            out = Outcome(out.value, tuple(free), out.nonlinear, out.relations, out.used)
            if free or out.nonlinear:
                break
        return out


_ROUGH = (sympy.Min, sympy.Max, sympy.Abs, sympy.sign, sympy.Piecewise, sympy.floor,
          sympy.ceiling, sympy.Heaviside)


def _nonsmooth_bases(expr, varying) -> set:
    """Bases of the variables that occur inside min, max, abs, sign, if-expressions ..."""
    out = set()
    for node in expr.atoms(*_ROUGH):
        out |= {split_order(s.name)[0] for s in node.free_symbols if varying(s)}
    return out


def _keep_score(sym):
    base, order = split_order(sym.name)
    return (order, -base.count("."), -len(base))


def _check_relations(out: Outcome, knowns: set) -> None:
    for rel in out.relations:
        involved = sorted((s for s in rel.free_symbols if s in knowns), key=lambda s: s.name)
        if involved:
            text = _relation_text(rel, involved)
            raise DerivationError(
                "ambiguous: the knowns are not independent; the model implies "
                f"{text}, so the target has no unique expression in them; drop one of "
                f"{', '.join(s.name for s in involved)} from --known")


def _relation_text(rel, involved) -> str:
    rel = sympy.factor_terms(sympy.cancel(rel))
    num, _ = sympy.fraction(sympy.together(rel))
    first = involved[0]
    coef = sympy.expand(num).coeff(first)
    if coef != 0:
        rest = sympy.expand(num - coef * first)
        return f"{first.name} = {sympy.factor_terms(sympy.cancel(-rest / coef))}"
    return f"0 = {num}"


# ====================================================================== the driver
def derive(dae, target: str, knowns: Sequence[str], solve_for: Optional[str] = None,
           given: Optional[str] = None) -> Derivation:
    """Derive `target` over `knowns` from the DAE `dae` (compiler.dae.DAE)."""
    t0 = time.perf_counter()
    view = ModelView(dae)
    request = parse_request(view, target, knowns, solve_for, given)
    protected = {split_order(s.name)[0] for s in request.target.free_symbols
                 if view.varying(s)} | {split_order(k.name)[0] for k in request.knowns}
    residuals = reduce_residuals(view.residuals(), view.ddt, protected)
    search = Search(view, residuals, request, protected)
    outcome, level = search.run()
    if level is None:
        raise _not_expressible(request, outcome)
    expression = tidy(outcome.value, request.knowns)
    solved = None
    if request.solve_for is not None:
        solved = solve_linear(expression, request.given, request.solve_for, request.knowns)
    used = _equations_used(dae, residuals, outcome.used)
    result = solved if solved is not None else expression
    symbols = _symbol_roles(view, request, result, expression)
    params = {s: view.values[s] for s in symbols if s in view.values}
    return Derivation(dae.name, request.target_text, request.target, expression,
                      request.knowns, request.solve_for, request.given, solved, symbols,
                      params, used, level, time.perf_counter() - t0)


def solve_for(d: Derivation, known, given="j_set") -> Derivation:
    """`d` solved for one of its knowns at target = `given` (a name, number or sympy
    expression), without deriving again; `known` is the known's symbol or name."""
    names = {k.name: k for k in d.knowns}
    sym = names.get(known if isinstance(known, str) else known.name)
    if sym is None:
        raise UsageError(f"'{known}' is not one of the knowns ({', '.join(names)})")
    value = sympy.Symbol(given) if isinstance(given, str) and given.isidentifier() \
        else sympy.sympify(given)
    solved = solve_linear(d.expression, value, sym, d.knowns)
    symbols = dict(d.symbols)
    for s in value.free_symbols:
        symbols.setdefault(s, ("given", s.name))
    return dataclasses.replace(d, solve_for=sym, given=value, solved=solved, symbols=symbols)


def _not_expressible(request: Request, outcome: Outcome) -> DerivationError:
    given = ", ".join(request.known_texts) or "none"
    head = f"'{request.target_text}' cannot be expressed in the knowns ({given}): "
    free = [s.name for s in outcome.free]
    nonlinear = [s.name if s.name != "time" else "time (the model's signal sources: add their "
                 "outputs as knowns)" for s in outcome.nonlinear if s not in outcome.free]
    if free:
        need = ("one more known is needed" if len(free) == 1
                else f"{len(free)} more knowns are needed")
        msg = head + f"{need}, for example {', '.join(free[:6])}"
        if nonlinear:
            msg += f"; it also depends on {', '.join(nonlinear[:6])} through nonlinear terms"
    elif nonlinear:
        msg = head + f"it still depends on {', '.join(nonlinear[:8])}"
    else:
        msg = head + ("no equation of the model relates it to them (up to the orders "
                      "asked for)")
    return DerivationError(msg + " (add them to --known, or quantities that determine them)")


def solve_linear(expression, given, unknown, knowns) -> sympy.Expr:
    """`unknown` from `given == expression` (expression affine in `unknown`)."""
    coef = sympy.cancel(sympy.diff(expression, unknown))
    if coef == 0:
        raise DerivationError(f"the target does not depend on '{unknown.name}', so it cannot "
                              "be solved for it")
    if unknown in coef.free_symbols:
        raise DerivationError(f"the target is not linear in '{unknown.name}'")
    rest = sympy.expand(expression - coef * unknown)
    return tidy((given - rest) / coef, tuple(knowns) + tuple(sorted(
        given.free_symbols, key=lambda s: s.name)))


def tidy(expr, keep) -> sympy.Expr:
    """Collected by the symbols in `keep`, each coefficient cancelled and factored."""
    expr = sympy.expand(sympy.cancel(sympy.together(expr)))
    syms = [s for s in keep if s in expr.free_symbols]
    if not syms:
        return sympy.factor(expr)
    parts = sympy.collect(expr, syms, evaluate=False)
    terms = []
    for key, coef in parts.items():
        terms.append(sympy.factor(sympy.cancel(coef)) * key)
    return sympy.Add(*terms)


def _symbol_roles(view, request, result, expression) -> dict:
    roles = {}
    extra = {request.solve_for} if request.solve_for is not None else set()
    for s in sorted(result.free_symbols | expression.free_symbols | extra, key=lambda s: s.name):
        if s in request.knowns:
            roles[s] = ("known", s.name)
        elif view.is_parameter(s):
            roles[s] = ("parameter", s.name)
        elif s.name in view.kinds and view.kinds[s.name] == "discrete":
            roles[s] = ("discrete", s.name)
        elif s.name == "time":
            roles[s] = ("time", "time")
        elif view.varying(s):
            roles[s] = ("target", s.name)
        else:
            roles[s] = ("given", s.name)
    return roles


def _equations_used(dae, residuals, keys) -> tuple:
    """(text, component, times differentiated) of each model equation in the result."""
    deepest: dict = {}
    for rid, d in keys:
        for src, k in residuals[rid].sources:
            deepest[src] = max(deepest.get(src, 0), d + k)
    out = []
    for src in sorted(deepest):
        eq = dae.equations[src]
        out.append((eq.text or str(eq.residual), eq.origin, deepest[src]))
    return tuple(out)


__all__ = ["derive", "solve_for", "Derivation", "DerivationError", "tidy", "solve_linear"]
