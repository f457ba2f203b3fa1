"""The DAE IR: the flat model as sympy equations over a variable table (IR 3 of the pipeline).

Contract
--------
* Every scalar variable of the flat model is one `DaeVar` with a plain `sympy.Symbol` named as
  in the flat model (``inertia1.w``, ``x[2]``).
* Time derivatives are symbols too: ``der_symbol(x)`` is ``Symbol('der(x)')``; a second
  derivative is ``der(der(x))``. `DAE.derivatives` maps each differentiated variable to its
  derivative symbol (only first derivatives occur in a fresh DAE; index reduction adds more).
* `equations` are residuals ``r == 0`` over: time, continuous unknowns and their derivative
  symbols, parameters, discrete variables, `pre(...)` symbols and relation symbols. The
  continuous unknowns are the `DaeVar`s with kind 'continuous' plus the derivative symbols.
* Relations outside `noEvent` are replaced by Boolean symbols (`Relation.symbol`) so that the
  runtime can freeze them between events; `Relation.expr` is the sympy relational whose sign
  change is the zero crossing. Inside `noEvent` relations stay inline.
* `sample(start, interval)` becomes a Boolean symbol listed in `samples`.
* Discrete variables (kind 'discrete') are defined by `discrete_equations` (``v = expr``) or
  by the assignments of `when_clauses`; the continuous part treats them as known.
* Parameters (kind 'parameter' or 'constant') carry `binding`, a sympy expression of other
  parameters (or a number); `parameter_order` lists them so that each binding only uses
  earlier ones. Parameters stay symbols in the equations, so a compiled model can be run with
  other parameter values without recompiling (structural parameters are already evaluated by
  the flattener).

Nothing in this module imports lark or the parse tree.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Optional

import sympy

from pshev_dsl.diagnostics import Span

TIME = sympy.Symbol("time")
# delay(expr, T, Tmax) as DELAY(k, time, T, Tmax): the value of the helper variable of delay k
# (`Delay.symbol`, bound to expr) at time - T, from the runtime's history; it depends on no
# current unknown. homotopy(actual, simplified) as HOMOTOPY(actual, simplified): `actual`,
# except while the initialization follows its homotopy path (compiler/runtime/support.py).
DELAY = sympy.Function("__delay")
# A function evaluated at run time (compiler/flatten/pyfunction.py): FUNCTION(k, j, *args) is
# output j of the generated Python function _fn<k>; FUNCTION_D(k, j, i, *args) its derivative
# by argument i (central differences).
FUNCTION = sympy.Function("__fn")
FUNCTION_D = sympy.Function("__fnd")
HELPERS = ("delay#", "string#", "share#")  # (floor#k, discrete_events.py, are when-clause targets)  # helper variables of the flattener (delay, String(x), shared subexpressions)
HOMOTOPY = sympy.Function("__homotopy")


def der_symbol(sym: sympy.Symbol) -> sympy.Symbol:
    """The symbol that stands for the time derivative of `sym`."""
    return sympy.Symbol(f"der({sym.name})")


def pre_symbol(sym: sympy.Symbol) -> sympy.Symbol:
    """The symbol that stands for `pre(sym)`, the value of `sym` before the current event."""
    return sympy.Symbol(f"pre({sym.name})")


@dataclass(frozen=True)
class DaeVar:
    """One scalar variable. kind: 'continuous' | 'discrete' | 'parameter' | 'constant' | 'input'.

    type: 'Real' | 'Integer' | 'Boolean'. `start` is a number or a sympy expression of
    parameters; `fixed` says whether start must hold at the initial time. `state_select` is one
    of 'never', 'avoid', 'default', 'prefer', 'always'.
    """

    name: str
    symbol: sympy.Symbol
    kind: str
    type: str = "Real"
    start: object = None
    fixed: bool = False
    nominal: Optional[float] = None
    state_select: str = "default"
    unit: str = ""
    min: Optional[float] = None
    max: Optional[float] = None
    binding: object = None  # parameters: sympy expression or number
    description: str = ""
    span: Optional[Span] = field(default=None, compare=False)
    free: bool = False  # declared with `fixed = false` (its start is a guess)


@dataclass(frozen=True)
class DaeEquation:
    """`residual == 0`. `text` is the equation as the user wrote it (for messages)."""

    residual: sympy.Expr
    text: str = ""
    span: Optional[Span] = field(default=None, compare=False)
    origin: str = ""  # instance path of the component that declared it, '' for the top


@dataclass(frozen=True)
class Relation:
    """A relation that generates events: `symbol` is True while `expr` holds."""

    symbol: sympy.Symbol
    expr: sympy.Basic  # a sympy relational (<, <=, >, >=) over continuous and known symbols
    span: Optional[Span] = field(default=None, compare=False)


@dataclass(frozen=True)
class Sample:
    """`sample(start, interval)`: `symbol` is True exactly at start + k*interval; with
    `from_start` (a clock of chapter 16, compiler/flatten/clocks.py) `start` counts from the
    start time of the run."""

    symbol: sympy.Symbol
    start: object  # number or parameter expression
    interval: object
    span: Optional[Span] = field(default=None, compare=False)
    from_start: bool = False


@dataclass(frozen=True)
class Delay:
    """`delay(expr, T, Tmax)`: number `index` (from 0); `symbol` is its helper variable, whose
    equation `symbol = expr` the runtime records a history of; `constant`: T depends on
    parameters only (the integrator's step is then bounded by it)."""

    index: int
    symbol: sympy.Symbol
    time: object
    max: object
    constant: bool = True
    span: Optional[Span] = field(default=None, compare=False)


@dataclass(frozen=True)
class WhenClause:
    """`when condition then ... elsewhen ...`: one branch per (condition, actions).

    actions: tuple of ('assign', Symbol, Expr) | ('reinit', Symbol, Expr) |
    ('assert', cond Expr, message str) | ('terminate', message str).
    """

    branches: tuple  # ((condition sympy Boolean, actions), ...)
    span: Optional[Span] = field(default=None, compare=False)
    algorithm: bool = False  # from an algorithm section: reads of a target are its pre value


@dataclass(frozen=True)
class Experiment:
    start_time: float = 0.0
    stop_time: float = 1.0
    interval: Optional[float] = None  # None: stop_time / 500
    tolerance: float = 1e-6


@dataclass(frozen=True)
class DAE:
    name: str
    variables: tuple  # tuple[DaeVar, ...], every scalar of the flat model
    equations: tuple  # tuple[DaeEquation, ...], continuous equations
    initial_equations: tuple = ()  # tuple[DaeEquation, ...], from `initial equation`
    derivatives: Mapping = field(default_factory=dict)  # Symbol -> der Symbol
    parameter_order: tuple = ()  # tuple[Symbol, ...]
    discrete_equations: tuple = ()  # tuple[(Symbol, Expr, Span)], outside when-clauses
    when_clauses: tuple = ()
    relations: tuple = ()
    samples: tuple = ()
    experiment: Experiment = Experiment()
    time: sympy.Symbol = TIME
    assertions: tuple = ()  # ((condition, message, span), ...) checked during simulation
    delays: tuple = ()  # tuple[Delay, ...]
    functions: tuple = ()  # (qualified name, Python source, number of outputs) per FUNCTION k
    evaluated: tuple = ()  # parameters evaluated when compiled (flatten/zeros.py): names
    structural: tuple = ()  # parameters the structure depends on (array sizes, conditions of
    #                         components, if-equations, Evaluate = true, zeros.py): names
    final: tuple = ()  # final parameters (not settable by a value): (name, "file:line:col")

    def var(self, name: str) -> DaeVar:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    def of_kind(self, *kinds: str) -> tuple:
        return tuple(v for v in self.variables if v.kind in kinds)

    def unknowns(self) -> tuple:
        """Continuous unknowns: continuous variables and the derivative symbols."""
        return tuple(v.symbol for v in self.of_kind("continuous")) + tuple(self.derivatives.values())


# ---------------------------------------------------------------------------- stage 3
def from_flat(flat) -> DAE:
    """Stage 3: the flat model (compiler.flatten.FlatModel) as a DAE."""
    variables = tuple(_dae_var(v) for v in flat.variables if v.type != "String")
    kinds = {v.symbol: v.kind for v in variables}
    equations, discrete, aliases = [], [], []
    in_when = _when_targets(flat.when_clauses)
    defined = defined_on_the_left(flat.equations, kinds, in_when)
    for eq in flat.equations:
        if all(isinstance(x, sympy.Symbol) and kinds.get(x) == "discrete"
               for x in (eq.lhs, eq.rhs)):
            aliases.append(eq)  # `a = b` between discrete variables: oriented below
            continue
        target = _discrete_target(eq, kinds, in_when, defined)
        if target is not None:
            discrete.append(target)
        else:
            equations.append(DaeEquation(_residual(eq), eq.text, eq.span, eq.origin))
    discrete.extend(_orient_discrete_aliases(aliases, in_when | {d[0] for d in discrete}))
    initial = tuple(DaeEquation(_residual(eq), eq.text, eq.span, eq.origin)
                    for eq in flat.initial_equations)
    derivatives = _derivatives(equations, initial, flat.when_clauses, kinds)
    exp = flat.experiment
    experiment = Experiment(
        start_time=exp.start_time if exp and exp.start_time is not None else 0.0,
        stop_time=exp.stop_time if exp and exp.stop_time is not None else 1.0,
        interval=exp.interval if exp else None,
        tolerance=exp.tolerance if exp and exp.tolerance is not None else 1e-6)
    return DAE(flat.name, variables, tuple(equations), initial, derivatives,
               _parameter_order(variables), tuple(discrete), flat.when_clauses, flat.relations,
               flat.samples, experiment, assertions=flat.assertions,
               delays=flat.delays, functions=flat.functions, evaluated=flat.evaluated,
               structural=tuple(v.name for v in flat.variables
                                if v.structural and v.variability == "parameter"),
               final=tuple((v.name, v.final) for v in flat.variables
                           if v.final and v.variability == "parameter"))


def _dae_var(v) -> DaeVar:
    kind = v.variability
    if kind == "continuous" and v.top_input:
        kind = "input"
    fixed = v.fixed if v.fixed is not None else kind in ("parameter", "constant")
    return DaeVar(v.name, v.symbol, kind, v.type, _number(v.start), fixed, _number(v.nominal),
                  v.state_select, v.unit, _number(v.min), _number(v.max), v.binding,
                  v.description, v.span, free=v.fixed is False)


def _number(x):
    if x is None or isinstance(x, (int, float)):
        return x
    if isinstance(x, sympy.Basic) and x.is_number:
        try:
            return float(x)
        except TypeError:
            return bool(x)
    return x


def _residual(eq):
    return sympy.sympify(_as_number(eq.lhs) - _as_number(eq.rhs))


def _as_number(e):
    """A Boolean value as 1/0, as discrete Booleans are stored, so that a Boolean equation
    (an initial equation `b = true`) has a residual; other expressions unchanged."""
    if e is sympy.true or e is sympy.false:
        return sympy.Integer(int(bool(e)))
    if isinstance(e, sympy.logic.boolalg.Boolean) and not isinstance(e, sympy.Symbol):
        return sympy.Piecewise((1, e), (0, True))
    return e


def defined_on_the_left(equations, kinds, in_when) -> set:
    """Discrete variables that an equation `v = expr` defines with v on its left side."""
    return {eq.lhs for eq in equations if isinstance(eq.lhs, sympy.Symbol)
            and kinds.get(eq.lhs) == "discrete" and eq.lhs not in in_when}


def _discrete_target(eq, kinds, in_when=frozenset(), defined=frozenset()):
    """(symbol, expr, span) when the equation defines a discrete variable, else None.

    A discrete variable that a when-clause assigns is defined there: an equation such as
    `plant.tau = controller.y` (from a connect) is then a continuous equation that uses it.
    So is `der(y) = k` when another equation `k = ...` has k on its left (`defined`).
    """
    if isinstance(eq.lhs, sympy.Symbol) and eq.lhs.name.startswith(HELPERS):
        return None  # `delay#k = expr`, `string#k = expr`: defines the helper
    for a, b in ((eq.lhs, eq.rhs), (eq.rhs, eq.lhs)):
        if isinstance(a, sympy.Symbol) and kinds.get(a) == "discrete" and a not in in_when \
                and (a is eq.lhs or a not in defined):
            return (a, b, eq.span)
    return None


def _orient_discrete_aliases(aliases, defined) -> list:
    """Connect equations between discrete variables (`a = b`) carry a value from the one that
    is defined (by a when-clause or an equation) to the other, whichever side it stands on."""
    defined, pending, out = set(defined), list(aliases), []
    while pending:
        rest = []
        for eq in pending:
            a, b = eq.lhs, eq.rhs
            if b in defined and a not in defined:
                out.append((a, b, eq.span))
                defined.add(a)
            elif a in defined and b not in defined:
                out.append((b, a, eq.span))
                defined.add(b)
            else:
                rest.append(eq)
        if len(rest) == len(pending):  # nothing oriented: keep the written direction
            out.extend((eq.lhs, eq.rhs, eq.span) for eq in rest)
            break
        pending = rest
    return out


def _when_targets(whens) -> frozenset:
    """The variables assigned by when-clauses."""
    return frozenset(a[1] for w in whens for _, actions in w.branches for a in actions
                     if a[0] == "assign")


def _derivatives(equations, initial, whens, kinds) -> dict:
    found = {}
    symbols = set()
    for eq in list(equations) + list(initial):
        symbols |= eq.residual.free_symbols
    by_name = {s.name: s for s in kinds}
    for s in symbols:
        if s.name.startswith("der(") and s.name.endswith(")"):
            base = by_name.get(s.name[4:-1])
            if base is not None:
                found[base] = s
    return dict(sorted(found.items(), key=lambda kv: kv[0].name))


def _parameter_order(variables) -> tuple:
    params = {v.symbol: v for v in variables if v.kind in ("parameter", "constant")}
    order, seen = [], set()

    def visit(sym, stack=()):
        if sym in seen:
            return
        binding = params[sym].binding
        deps = getattr(binding, "free_symbols", set()) & params.keys()
        for d in sorted(deps, key=lambda s: s.name):
            if d in stack:
                from pshev_dsl.diagnostics import StructureError
                raise StructureError(f"parameter '{d}' depends on itself through "
                                     f"{' -> '.join(str(s) for s in stack)}", params[d].span)
            visit(d, stack + (sym,))
        seen.add(sym)
        order.append(sym)

    for sym in params:
        visit(sym)
    return tuple(order)
