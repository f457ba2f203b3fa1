"""Clock partitions, clock inference and their lowering onto the hybrid runtime (Modelica 3.3
chapter 16): a FlatModel with synchronous operators -> a FlatModel with when-clauses.

    lower_clocks(flat) -> FlatModel   (the same model when it has no synchronous operator)

1. Partitions (spec 16.7): the variables that the equations tie together, where the operators
   `sample`, `hold`, `subSample`, `superSample` and `shiftSample` are the boundaries (each
   operator is a marker symbol, clockops.ClockOp, whose argument is not in the equation). A
   partition is clocked when an operator result or argument says so; its variables are
   clocked variables, its equations clocked equations.
2. Clock inference: `sample(u, c)` fixes the clock of its partition, the sub/super/shift
   operators relate two partitions' clocks by an exact factor; the relations are propagated
   both ways until every clocked partition has a clock or a conflict or a missing clock is
   reported at the operator or equation concerned.
3. Lowering: each clocked partition becomes one when-clause on a sample whose first tick is
   the run's start time plus the clock's offset (`Sample.from_start`); its equations are
   solved for its variables (a matching; each equation linear in its variable) and sorted,
   `previous(x)` becomes `pre(x)`, `sample(u)`, `hold(u)` and the sub/super/shift operators
   become their argument (held discrete values), `interval()` the clock's interval and
   relations in clocked equations are evaluated at the tick (no events of their own).
   Ticks of related clocks that coincide are one event: the runtime merges samples due at
   the same time (within 1e-12 relative), and the event code orders the when-clauses by
   what they read, so a subSample reads the fast partition's value of the same tick.
"""
from __future__ import annotations

from dataclasses import replace

import sympy

from pshev_dsl.diagnostics import StructureError

from sympy.solvers.solveset import NonlinearError

from compiler.dae import TIME, Sample, WhenClause, pre_symbol

from .clockops import ClockValue

SOURCE_KINDS = ("hold", "sub", "super", "shift")  # their argument lies in a clocked partition
CLOCKED_KINDS = ("sample", "sub", "super", "shift", "previous", "interval", "firstTick",
                 "assign")


def lower_clocks(flat):
    """The stage: partitions, clock inference, lowering (a model without clocks unchanged)."""
    if not flat.clock_ops:
        return flat
    parts = Partitions(flat)
    clocks = infer_clocks(parts)
    return Lowering(flat, parts, clocks).model()


# ---------------------------------------------------------------------------- partitions
class Partitions:
    """Union-find over the model's variables (and operator symbols) through its equations."""

    def __init__(self, flat):
        self.flat = flat
        self.ops = {op.symbol: op for op in flat.clock_ops}
        self.rels = {r.symbol: r.expr for r in flat.relations}
        self.vars = {v.symbol: v for v in flat.variables
                     if v.variability not in ("parameter", "constant")}
        self.by_name = {s.name: s for s in self.vars}
        self.parent: dict = {}
        for eq in flat.equations:
            self.union_all(self.members(eq.lhs) | self.members(eq.rhs))
        for op in flat.clock_ops:
            if op.kind == "previous":
                self.union_all({op.symbol, op.arg})
            elif op.kind in ("interval", "firstTick", "assign") and op.arg is not None:
                self.union_all({op.symbol} | self.members(op.arg))  # of the clock of u
            elif op.kind in SOURCE_KINDS:
                self.union_all(self.members(op.arg))
        self.clocked = set()
        for op in flat.clock_ops:
            if op.kind in CLOCKED_KINDS:
                self.clocked.add(self.find(op.symbol))
            if op.kind in SOURCE_KINDS:
                self.clocked |= {self.find(m) for m in self.members(op.arg)}

    def members(self, expr) -> set:
        """The variables and clocked operator symbols an expression ties into its partition
        (der(x) and pre(x) count as x; a relation as its expression's members)."""
        out = set()
        for s in getattr(expr, "free_symbols", ()):
            if s in self.vars:
                out.add(s)
            elif s in self.ops:
                if self.ops[s].kind != "hold":
                    out.add(s)
            elif s in self.rels:
                out |= self.members(self.rels[s])
            elif s.name.startswith(("der(", "pre(")) and s.name.endswith(")"):
                base = self.by_name.get(s.name[4:-1])
                if base is not None:
                    out.add(base)
        return out

    def find(self, x):
        self.parent.setdefault(x, x)
        root = x
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[x] != root:
            self.parent[x], x = root, self.parent[x]
        return root

    def union_all(self, items) -> None:
        items = list(items)
        for other in items[1:]:
            a, b = self.find(items[0]), self.find(other)
            if a != b:
                self.parent[b] = a

    def root_of(self, expr):
        """The partition of an expression (None: no member)."""
        members = self.members(expr)
        return self.find(next(iter(members))) if members else None


# ---------------------------------------------------------------------------- inference
def infer_clocks(parts: Partitions) -> dict:
    """Clocked partition root -> ClockValue; a located StructureError on a conflict."""
    fixed, links = {}, []
    for op in parts.flat.clock_ops:
        if op.kind in ("sample", "assign") and op.clock is not None:
            _assign(fixed, parts.find(op.symbol), op.clock, op)
        elif op.kind in ("sub", "super", "shift"):
            src = parts.root_of(op.arg)
            if src is None:
                raise StructureError(f"the argument of {_name(op)} must be a clocked expression "
                                     "(it has no clocked variable)", op.span)
            links.append((src, parts.find(op.symbol), op))
    changed = True
    while changed:
        changed = False
        for src, dst, op in links:
            if src in fixed:
                changed |= _assign(fixed, dst, _apply(fixed[src], op), op)
            elif dst in fixed:
                changed |= _assign(fixed, src, _inverse(fixed[dst], op), op)
    missing = [r for r in parts.clocked if r not in fixed]
    if missing:
        raise _no_clock(parts, missing[0])
    return fixed


def _assign(fixed, root, clock: ClockValue, op) -> bool:
    old = fixed.get(root)
    if old is None:
        fixed[root] = clock
        return True
    if not same_clock(old, clock):
        raise StructureError(f"clock conflict: this {_name(op)} gives its partition the clock "
                             f"{clock.text()}, but it has {old.text()} already", op.span)
    return False


def same_clock(a: ClockValue, b: ClockValue) -> bool:
    if a.condition is not None or b.condition is not None:
        return a.condition == b.condition and a.base == b.base
    return sympy.simplify(a.interval - b.interval) == 0 and \
        sympy.simplify(a.start - b.start) == 0


def _periodic(clock: ClockValue, op) -> None:
    if clock.condition is not None:
        raise StructureError(f"this {_name(op)} relates a partition to one on the event clock "
                             f"{clock.text()}: only periodic clocks are sub-, super- or "
                             "shift-sampled", op.span)


def _apply(src: ClockValue, op) -> ClockValue:
    _periodic(src, op)
    if op.kind == "shift":
        return ClockValue(src.base, src.factor, src.offset + src.factor * op.factor, op.span)
    return ClockValue(src.base, src.factor * op.factor, src.offset, op.span)


def _inverse(dst: ClockValue, op) -> ClockValue:
    _periodic(dst, op)
    if op.kind == "shift":
        return ClockValue(dst.base, dst.factor, dst.offset - dst.factor * op.factor, op.span)
    return ClockValue(dst.base, dst.factor / op.factor, dst.offset, op.span)


def _name(op) -> str:
    return {"sub": "subSample", "super": "superSample", "shift": "shiftSample",
            "assign": "clocked when-clause"}.get(op.kind, op.kind)


CLOCKED_WHERE_USED = "clocked where the block is used"


def _no_clock(parts, root):
    inputs = sorted(str(s) for s, v in parts.vars.items() if parts.find(s) == root and (
        v.top_input or v.causality == "output" and "." not in v.name))
    for eq in parts.flat.equations:
        if parts.root_of(eq.lhs) == root or parts.root_of(eq.rhs) == root:
            names = sorted(str(s) for s in parts.members(eq.lhs) | parts.members(eq.rhs)
                           if s in parts.vars)
            head = ("the clock of this clocked partition (variables "
                    f"{', '.join(names[:4]) or 'none'}) cannot be inferred: ")
            if inputs:  # a clocked block: its inputs carry the clock of where it is used
                return StructureError(head + f"its connectors {', '.join(inputs[:4])} are "
                                      f"{CLOCKED_WHERE_USED}; on its own, sample an input "
                                      "with a clock, sample(u, Clock(interval))", eq.span)
            return StructureError(head + "sample one of its inputs with a clock, sample(u, "
                                  "Clock(interval))", eq.span)
    op = next((o for o in parts.flat.clock_ops if parts.find(o.symbol) == root), None)
    return StructureError("the clock of this clocked expression cannot be inferred: sample "
                          "an input with a clock, sample(u, Clock(interval))",
                          op.span if op is not None else None)


# ---------------------------------------------------------------------------- lowering
class Lowering:
    """The clocked partitions as when-clauses, the rest with its hold() operators resolved."""

    def __init__(self, flat, parts: Partitions, clocks: dict):
        self.flat, self.parts, self.clocks = flat, parts, clocks
        self.ops = parts.ops
        self.clocked_vars = {s for s in parts.vars if parts.find(s) in clocks}
        self.samples: dict = {}  # (start, interval) -> Sample
        self.ticked: dict = {}  # root -> the hidden Boolean of firstTick()
        self.last: dict = {}  # root -> the hidden time of the last tick (event clocks)
        self._lowered: dict = {}

    def model(self):
        flat = self.flat
        self.check_when_clauses()
        clocked, plain = {}, []
        for eq in flat.equations:
            root = self.parts.root_of(eq.lhs) or self.parts.root_of(eq.rhs)
            if root in self.clocks:
                clocked.setdefault(root, []).append(eq)
            else:
                plain.append(replace(eq, lhs=self.lower(eq.lhs), rhs=self.lower(eq.rhs)))
        self.check_holds(clocked)
        whens = [self.when_clause(root, eqs) for root, eqs in clocked.items()]
        whens = [self.lower_when(w) for w in flat.when_clauses] + whens
        relations = tuple(replace(r, expr=self.lower(r.expr)) for r in flat.relations)
        assertions = tuple((self.lower(c), m, s) for c, m, s in flat.assertions)
        initial = tuple(self.initial_equation(eq) for eq in flat.initial_equations)
        starts = alias_starts(flat.variables, [eq for eqs in clocked.values() for eq in eqs])
        variables = [replace(v, variability="discrete", start=starts.get(v.symbol, v.start))
                     if v.symbol in self.clocked_vars else v
                     for v in flat.variables] + list(self.ticked.values()) + \
            list(self.last.values())
        used = _used_symbols(plain, whens, assertions, initial)
        relations = _closure(relations, used)
        return replace(flat, variables=tuple(variables), equations=tuple(plain),
                       initial_equations=initial, when_clauses=tuple(whens),
                       relations=relations,
                       samples=tuple(flat.samples) + tuple(self.samples.values()),
                       assertions=assertions, clock_ops=())

    # checks ------------------------------------------------------------------------------
    def check_when_clauses(self) -> None:
        for w in self.flat.when_clauses:
            for cond, actions in w.branches:
                for a in actions:
                    if a[0] == "assign" and a[1] in self.clocked_vars:
                        raise StructureError(f"'{a[1]}' is assigned in this when-clause but an "
                                             "equation (a connection) ties it into a clocked "
                                             "partition: sample it there, sample("
                                             f"{a[1]})", w.span)
                exprs = [cond] + [e for a in actions for e in a[1:] if not isinstance(e, str)]
                for e in exprs:
                    hit = self.clocked_in(e)
                    if hit:
                        raise StructureError(f"the clocked variable '{hit}' is used in a "
                                             "when-clause: read it in continuous time with "
                                             f"hold({hit})", w.span)

    def check_holds(self, clocked) -> None:
        """hold() of an operator whose partition has no equation (hold(sample(u, c))) would
        have nothing to hold between the ticks."""
        for op in self.flat.clock_ops:
            if op.kind == "hold":
                root = self.parts.root_of(op.arg)
                if root is not None and root not in clocked:
                    raise StructureError("hold() of a clocked expression that no clocked "
                                         "equation computes: give it a variable (y = "
                                         "sample(u, c); ... hold(y))", op.span)

    def clocked_in(self, expr):
        """A clocked variable an expression reads outside hold(), or None."""
        for s in self.parts.members(expr):
            if s in self.clocked_vars or (s in self.ops and self.parts.find(s) in self.clocks):
                return s if s in self.clocked_vars else self.ops[s].kind + "(...)"
        return None

    def initial_equation(self, eq):
        hit = self.clocked_in(eq.lhs) or self.clocked_in(eq.rhs)
        if hit:
            raise StructureError(f"the clocked variable '{hit}' in an initial equation: give "
                                 "a clocked variable its value before the first tick with "
                                 "start = ...", eq.span)
        return replace(eq, lhs=self.lower(eq.lhs), rhs=self.lower(eq.rhs))

    def check_clocked(self, eq) -> None:
        for s in eq.lhs.free_symbols | eq.rhs.free_symbols:
            name = s.name
            if name.startswith("der("):
                raise StructureError(f"{name} in a clocked equation: clocked continuous-time "
                                     "partitions (a solverMethod discretizing der()) are not "
                                     "supported; read clocked values in continuous time with "
                                     "hold()", eq.span)
            if name.startswith("pre(") and s not in self.ops:
                raise StructureError(f"{name} in a clocked equation: use previous("
                                     f"{name[4:-1]}) for the value at the previous tick",
                                     eq.span)
            if name.startswith("$sample") or name in ("initial()", "terminal()"):
                what = "sample(start, interval)" if name.startswith("$sample") else name
                raise StructureError(f"{what} in a clocked equation is not supported (the "
                                     "equation is evaluated at the ticks of its clock)",
                                     eq.span)

    # expressions -------------------------------------------------------------------------
    def lower(self, expr):
        """`expr` with every operator symbol replaced by what it means at run time."""
        if isinstance(expr, str):
            return expr
        subs = {s: self.lowered(s) for s in getattr(expr, "free_symbols", ()) if s in self.ops}
        return expr.xreplace(subs) if subs else expr

    def lowered(self, sym):
        if sym not in self._lowered:
            op = self.ops[sym]
            if op.kind == "previous":
                value = pre_symbol(op.arg)
            elif op.kind == "interval":
                value = self.interval_of(self.parts.find(sym))
            elif op.kind == "firstTick":
                value = sympy.Not(pre_symbol(self.ticked_var(self.parts.find(sym)).symbol))
            elif op.kind == "sample":
                value = self.left_limit(self.lower(op.arg))
            else:
                value = self.lower(op.arg)
            self._lowered[sym] = value
        return self._lowered[sym]

    def left_limit(self, expr):
        """`sample(u)` is the left limit of u at the tick (spec 16.5.1): its variables as their
        values before the event, pre(v) (of a continuous v: captured when the event starts);
        its relations evaluated with those values."""
        rels = self.parts.rels
        while True:
            subs = {s: rels[s] for s in getattr(expr, "free_symbols", ()) if s in rels}
            if not subs:
                break
            expr = expr.xreplace(subs)
        subs = {s: pre_symbol(s) for s in getattr(expr, "free_symbols", ()) if s in self.parts.vars}
        return expr.xreplace(subs) if subs else expr

    def interval_of(self, root):
        """interval(): a periodic clock's interval; for an event clock the time since its
        previous tick (startInterval at the first)."""
        clock = self.clocks[root]
        if clock.condition is None:
            return clock.interval
        ticked = pre_symbol(self.ticked_var(root).symbol)
        last = pre_symbol(self.last_var(root).symbol)
        return sympy.Piecewise((TIME - last, ticked), (clock.base, True))

    def last_var(self, root):
        if root not in self.last:
            from .flatmodel import FlatVar

            name = f"$lasttick{len(self.last) + 1}"
            self.last[root] = FlatVar(name, sympy.Symbol(name), "Real", "discrete",
                                      start=sympy.Integer(0), fixed=True,
                                      description="interval(): the time of the last tick")
        return self.last[root]

    def ticked_var(self, root):
        if root not in self.ticked:
            from .flatmodel import FlatVar

            name = f"$ticked{len(self.ticked) + 1}"
            self.ticked[root] = FlatVar(name, sympy.Symbol(name), "Boolean", "discrete",
                                        start=sympy.false, fixed=True,
                                        description="firstTick(): false before the first tick")
        return self.ticked[root]

    def inline(self, expr):
        """Clocked equations: operators lowered, relations evaluated at the tick."""
        rels = self.parts.rels
        expr = self.lower(expr)
        subs = {s: rels[s] for s in getattr(expr, "free_symbols", ()) if s in rels}
        return expr.xreplace(subs) if subs else expr

    # partitions --------------------------------------------------------------------------
    def when_clause(self, root, eqs) -> WhenClause:
        for eq in eqs:
            self.check_clocked(eq)
        unknowns = [s for s in self.parts.vars if s in self.clocked_vars and
                    self.parts.find(s) == root and not self.parts.vars[s].top_input]
        sides = [(eq, self.inline(eq.lhs), self.inline(eq.rhs)) for eq in eqs]
        actions = [("assign", v, e) for v, e in solve_partition(sides, unknowns)]
        if root in self.last:
            actions.append(("assign", self.last[root].symbol, TIME))
        if root in self.ticked:
            actions.append(("assign", self.ticked[root].symbol, sympy.true))
        return WhenClause(((self.tick(self.clocks[root]), tuple(actions)),), eqs[0].span)

    def tick(self, clock: ClockValue):
        """The when-condition of a clock: its sample, or an event clock's condition."""
        if clock.condition is not None:
            return clock.condition
        key = (clock.start, clock.interval)
        if key not in self.samples:
            sym = sympy.Symbol(f"$tick{len(self.samples) + 1}")
            self.samples[key] = Sample(sym, clock.start, clock.interval, clock.span,
                                       from_start=True)
        return self.samples[key].symbol

    def lower_when(self, w) -> WhenClause:
        branches = []
        for cond, actions in w.branches:
            acts = tuple((a[0], *[self.lower(x) if k > 0 or a[0] != "assign" else x
                                  for k, x in enumerate(a[1:])]) for a in actions)
            branches.append((self.lower(cond), acts))
        return replace(w, branches=tuple(branches))


def alias_starts(variables, equations) -> dict:
    """Start values for clocked variables without one that an alias equation `a = b` (a
    connection) ties to one with a start value: an alias set is one variable, whose value
    before the first tick (what previous() reads there) is the start value given in the set.
    Where the set has several different start values, each variable keeps its own."""
    by_symbol = {v.symbol: v for v in variables}
    groups: dict = {}
    for eq in equations:
        if isinstance(eq.lhs, sympy.Symbol) and isinstance(eq.rhs, sympy.Symbol) and \
                eq.lhs in by_symbol and eq.rhs in by_symbol:
            merged = groups.get(eq.lhs, {eq.lhs}) | groups.get(eq.rhs, {eq.rhs})
            for s in merged:
                groups[s] = merged
    out = {}
    for s, group in groups.items():
        if by_symbol[s].start is not None:
            continue
        given = {by_symbol[x].start for x in group if by_symbol[x].start is not None}
        if len(given) == 1:
            out[s] = given.pop()
    return out


def solve_partition(sides, unknowns) -> list:
    """[(variable, value)] in evaluation order: each equation solved for the variable a
    matching gives it (its left side when that is a variable of its own), sorted so that a
    value follows those it reads; an algebraic loop (a strongly connected block) is solved
    as one linear system. Refuses (located) a count mismatch, a singular partition, an
    equation not linear in its variable and a nonlinear or singular loop."""
    unknown_set = set(unknowns)
    if len(sides) != len(unknowns):
        eq = sides[0][0]
        raise StructureError(f"this clocked partition has {len(sides)} equations for "
                             f"{len(unknowns)} variables ({_names(unknowns)})", eq.span)
    adj = [[s for s in _free(l) | _free(r) if s in unknown_set] for _, l, r in sides]
    match = _matching(sides, adj, unknown_set)
    return _ordered({match[i]: side for i, side in enumerate(sides)}, unknowns, unknown_set)


def _is_bool(x) -> bool:
    """A logical value (a Symbol may be either, so it is not counted)."""
    return isinstance(x, (sympy.logic.boolalg.BooleanFunction, sympy.logic.boolalg.BooleanAtom,
                          sympy.core.relational.Relational))


def _free(x):
    return getattr(x, "free_symbols", set())


def _matching(sides, adj, unknown_set) -> dict:
    """Equation index -> variable: the left sides first, then augmenting paths (Kuhn)."""
    owner, match = {}, {}
    for i, (_, l, r) in enumerate(sides):
        for side, other in ((l, r), (r, l)):
            if side in unknown_set and side not in owner and side not in _free(other):
                owner[side], match[i] = i, side
                break

    def augment(i, seen):
        for v in adj[i]:
            if v in seen:
                continue
            seen.add(v)
            if v not in owner or augment(owner[v], seen):
                owner[v], match[i] = i, v
                return True
        return False

    for i in range(len(sides)):
        if i not in match and not augment(i, set()):
            eq = sides[i][0]
            raise StructureError("this clocked equation determines no variable the other "
                                 "equations of its partition leave open (the partition is "
                                 "structurally singular)", eq.span)
    return match


def _solve(l, r, v, eq):
    if l == v and v not in _free(r):
        return r
    if r == v and v not in _free(l):
        return l
    if _is_bool(l) or _is_bool(r) or l.has(sympy.Piecewise) or r.has(sympy.Piecewise):
        raise StructureError(f"cannot solve this clocked equation for '{v}' (a logical or "
                             f"conditional equation): write it as {v} = ...", eq.span)
    res = l - r
    slope = sympy.diff(res, v)
    if slope == 0 or v in _free(slope):
        raise StructureError(f"cannot solve this clocked equation for '{v}' (it is not linear "
                             f"in it): write it as {v} = ...", eq.span)
    return -res.xreplace({v: 0}) / slope


def _ordered(eqs, unknowns, unknown_set) -> list:
    deps = {v: {s for s in _free(l) | _free(r) if s in unknown_set and s != v}
            for v, (_, l, r) in eqs.items()}
    out, done, pending = [], set(), list(unknowns)
    while pending:
        ready = [v for v in pending if deps[v] <= done]
        for v in ready:
            eq, l, r = eqs[v]
            out.append((v, _solve(l, r, v, eq)))
        if not ready:
            ready = _first_block(pending, deps)
            out += _solve_block(ready, eqs)
        done |= set(ready)
        pending = [v for v in pending if v not in done]
    return out


def _first_block(pending, deps) -> list:
    """The variables of an algebraic loop that depends on nothing still pending outside it."""
    import networkx as nx

    g = nx.DiGraph()
    g.add_nodes_from(pending)
    g.add_edges_from((d, v) for v in pending for d in deps[v] if d in g)
    c = nx.condensation(g)
    first = next(n for n in nx.topological_sort(c) if c.in_degree(n) == 0)
    members = c.nodes[first]["members"]
    return [v for v in pending if v in members]


def _solve_block(block, eqs) -> list:
    """An algebraic loop of clocked equations, solved as a linear system in its variables."""
    rows = [eqs[v] for v in block]
    span = rows[0][0].span
    if any(_is_bool(l) or _is_bool(r) for _, l, r in rows):
        raise StructureError(f"these clocked equations form a logical algebraic loop, which "
                             f"is not supported: {_names(block)}", span)
    try:
        A, b = sympy.linear_eq_to_matrix([l - r for _, l, r in rows], block)
    except (NonlinearError, ValueError):
        A = None
    if A is None or any(x in _free(A) for x in block) or len(block) > 12:
        raise StructureError("these clocked equations form an algebraic loop that is not "
                             f"linear (or larger than 12), which is not supported: "
                             f"{_names(block)} (break it with previous())", span)
    if sympy.simplify(A.det()) == 0:
        raise StructureError(f"these clocked equations form a singular linear loop: "
                             f"{_names(block)}", span)
    return list(zip(block, A.LUsolve(b)))


def _names(syms) -> str:
    names = sorted(str(s) for s in syms)
    return ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")


def _used_symbols(equations, whens, assertions, initial) -> set:
    used = set()
    for eq in [*equations, *initial]:
        used |= _free(eq.lhs) | _free(eq.rhs)
    for w in whens:
        for cond, actions in w.branches:
            used |= _free(cond)
            for a in actions:
                for x in a[1:]:
                    used |= _free(x)
    for c, _, _ in assertions:
        used |= _free(c)
    return used


def _closure(relations, used) -> tuple:
    """The relations some expression still reads (those only in clocked equations are
    evaluated inline at the ticks now)."""
    by_symbol = {r.symbol: r for r in relations}
    keep, todo = set(), [s for s in used if s in by_symbol]
    while todo:
        s = todo.pop()
        if s in keep:
            continue
        keep.add(s)
        todo += [x for x in _free(by_symbol[s].expr) if x in by_symbol]
    return tuple(r for r in relations if r.symbol in keep)
