"""Lowering: a CausalModel becomes a straight-line `Program` of steps over named values.

Passes, in order: blocks become steps (small linear systems are solved symbolically by Cramer's rule
over placeholder entries, larger ones stay numeric solves, nonlinear ones Newton solves);
aliases are appended; whatever depends only on parameters and other knowns is hoisted into
the bind prologue (computed once per parameter set / event, not at every call); common
subexpressions are shared per segment between system solves (sympy's tree CSE).

Internal names start with '@' so they can never clash with model variables (the flattener's
own helper symbols, such as relation symbols, start with '$').
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import count

import sympy

from pshev_dsl.diagnostics import StructureError
from compiler.codegen.printer import CodegenError

TIME_NAME = "time"
SMALL_LINEAR = 3  # linear blocks up to this size are solved symbolically at codegen time


@dataclass
class Step:
    """target := expr. `guard` names a system whose singularity a zero value means."""

    target: str
    expr: object
    guard: int | None = None


@dataclass
class LinearSolve:
    """Solve A z = b numerically at each call (entries are expressions)."""

    unknowns: tuple
    matrix: tuple  # rows of expressions
    rhs: tuple
    system: int  # index into Program.systems


@dataclass
class NewtonSolve:
    """Damped Newton on residuals(z) == 0; inner steps are evaluated before the residuals."""

    unknowns: tuple
    residuals: tuple
    inner: list
    start: tuple
    system: int
    args: tuple = ()  # hot names the residual function takes (set after hoisting)


@dataclass(frozen=True)
class SystemInfo:
    """What a message about an algebraic system names: its label and equations."""

    kind: str  # 'linear' | 'nonlinear'
    label: str
    equations: tuple  # equation texts
    span: object = None  # (file, line, col) of the first equation, or None


@dataclass
class Program:
    states: tuple
    derivatives: tuple
    knowns: tuple  # parameters (in dependency order), then discrete knowns
    bind_steps: list  # computed once per bind (hoisted, knowns-only)
    steps: list  # Step | LinearSolve | NewtonSolve, in evaluation order
    outputs: tuple  # names recorded by outputs(), in order
    systems: list = field(default_factory=list)
    constants: set = field(default_factory=set)  # knowns and bind-step targets
    varying: frozenset = frozenset()  # the knowns that change at events (not parameters)
    memo: dict = field(default_factory=dict)  # hoisted expression -> its bind-time symbol


def names_in(expr) -> frozenset:
    """Names of the free symbols of an expression (memoised: sympy recomputes them)."""
    if isinstance(expr, (int, float)):
        return frozenset()
    try:
        return _NAMES[expr]
    except KeyError:
        out = _NAMES[expr] = frozenset(s.name for s in expr.free_symbols)
        if len(_NAMES) > 200_000:
            _NAMES.clear()
        return out
    except TypeError:  # unhashable
        return frozenset(s.name for s in expr.free_symbols)


_NAMES: dict = {}


def defines(item) -> tuple:
    if isinstance(item, Step):
        return (item.target,)
    if isinstance(item, LinearSolve):
        return tuple(item.unknowns)
    return tuple(item.unknowns) + tuple(s.target for s in item.inner)


def uses(item) -> set:
    if isinstance(item, Step):
        return names_in(item.expr)
    if isinstance(item, LinearSolve):
        out = set()
        for e in [*item.rhs, *(x for row in item.matrix for x in row)]:
            out |= names_in(e)
        return out
    out = set()
    for e in item.residuals:
        out |= names_in(e)
    for s in item.inner:
        out |= names_in(s.expr)
    return out - set(defines(item))


class Symbols:
    """Symbols by name (memoised) and sympification of plain numbers.

    Everything downstream compares symbols by *name* (names_in, the printer, differentiate.py),
    so a symbol carrying assumptions behaves like the plain one the DAE contract promises.
    """

    def __init__(self):
        self.cache: dict[str, sympy.Symbol] = {}

    def symbol(self, name: str) -> sympy.Symbol:
        s = self.cache.get(name)
        if s is None:
            s = self.cache[name] = sympy.Symbol(name)
        return s

    def __call__(self, expr):
        return expr if isinstance(expr, sympy.Basic) else sympy.sympify(expr)


def _equation_texts(equations) -> tuple:
    return tuple(getattr(e, "text", "") or str(getattr(e, "residual", e)) for e in equations)


def _first_span(equations):
    for e in equations:
        span = getattr(e, "span", None)
        if span is not None:
            return (span.file, span.line, span.col)
    return None


class Lowering:
    """Turns a CausalModel into a Program (see module docstring)."""

    def __init__(self, causal, knowns: tuple, varying=()):
        self.causal = causal
        self.syms = Symbols()
        self.knowns = knowns
        self.varying = frozenset(varying)
        self.systems: list[SystemInfo] = []
        self.temp = count()

    def fresh(self, prefix: str) -> str:
        return f"@{prefix}{next(self.temp)}"

    def run(self) -> Program:
        c = self.causal
        steps = []
        for k, block in enumerate(c.blocks):
            steps.extend(self.block(k, block))
        steps.extend(self.alias_steps(steps))
        states = tuple(s.name for s in c.states)
        derivs = tuple(d.name for d in c.derivatives)
        prog = Program(states, derivs, self.knowns, [], steps, (), self.systems,
                       varying=self.varying)
        check_defined(prog)
        hoist(prog, self.syms, self.fresh)
        return prog

    # blocks ------------------------------------------------------------------------------
    def block(self, k, block):
        kind = type(block).__name__
        if kind == "Assign":
            return [Step(block.target.name, self.syms(block.expr))]
        if kind == "LinearSystem":
            return self.linear(k, block)
        if kind == "NonlinearSystem":
            return [self.nonlinear(k, block)]
        raise CodegenError(f"unknown block type {kind}")

    def system_info(self, kind, block, label) -> int:
        eqs = tuple(block.equations)
        self.systems.append(SystemInfo(kind, label, _equation_texts(eqs), _first_span(eqs)))
        return len(self.systems) - 1

    def linear(self, k, block):
        names = tuple(u.name for u in block.unknowns)
        label = f"linear system {k} ({', '.join(names)})"
        sysno = self.system_info("linear", block, label)
        steps: list = []  # entries become steps of their own: shared by CSE, hoisted

        def place(e):
            e = self.syms(e)
            if e.is_Number or e.is_Symbol:
                return e
            name = self.fresh("a")
            steps.append(Step(name, e))
            return self.syms.symbol(name)

        matrix = tuple(tuple(place(a) for a in row) for row in block.matrix)
        rhs = tuple(place(b) for b in block.rhs)
        if len(names) > SMALL_LINEAR:
            return steps + [LinearSolve(names, matrix, rhs, sysno)]
        return self.cramer(names, matrix, rhs, sysno, steps)

    def cramer(self, names, matrix, rhs, sysno, steps):
        """Symbolic solution over placeholder entries: no expression swell."""
        A = sympy.Matrix(matrix)
        b = list(rhs)
        det = sympy.expand(A.det(method="berkowitz")) if len(names) > 1 else A[0, 0]
        if det == 0:
            raise StructureError(f"{self.systems[sysno].label} is singular: "
                                 + "; ".join(self.systems[sysno].equations))
        if not det.is_Number:
            dname = self.fresh("det")
            steps.append(Step(dname, det, guard=sysno))
            det = self.syms.symbol(dname)
        for i, name in enumerate(names):
            Ai = A.copy()
            Ai[:, i] = sympy.Matrix(b)
            num = sympy.expand(Ai.det(method="berkowitz")) if len(names) > 1 else b[0]
            steps.append(Step(name, num / det))
        return steps

    def nonlinear(self, k, block):
        names = tuple(u.name for u in block.unknowns)
        label = block.name or f"nonlinear system {k} ({', '.join(names)})"
        sysno = self.system_info("nonlinear", block, label)
        inner = [Step(a.target.name, self.syms(a.expr)) for a in block.inner]
        residuals = tuple(self.syms(r) for r in block.residuals)
        start = tuple(self.syms(s if s is not None else 0) for s in block.start) or \
            tuple(sympy.Integer(0) for _ in names)
        if len(start) != len(names):
            raise CodegenError(f"{label}: {len(start)} start values for {len(names)} unknowns")
        return NewtonSolve(names, residuals, inner, start, sysno)

    def alias_steps(self, steps):
        """Aliases as steps, ordered so that each one follows what it uses (Kahn)."""
        pending = {s.name: self.syms(e) for s, e in self.causal.aliases}
        waiting, users = {}, {}
        for n, e in pending.items():
            deps = [m for m in names_in(e) if m in pending and m != n]
            waiting[n] = len(deps)
            for m in deps:
                users.setdefault(m, []).append(n)
        ready = deque(n for n in pending if waiting[n] == 0)  # keeps the given order
        out = []
        while ready:
            n = ready.popleft()
            out.append(Step(n, pending[n]))
            for m in users.get(n, ()):
                waiting[m] -= 1
                if waiting[m] == 0:
                    ready.append(m)
        if len(out) != len(pending):
            cyclic = sorted(n for n in pending if waiting[n] > 0)
            raise CodegenError("cyclic aliases: " + ", ".join(cyclic))
        return out


def check_defined(prog: Program) -> None:
    """Every used name is a state, a known, time, or defined by an earlier step."""
    known = set(prog.states) | set(prog.knowns) | {TIME_NAME}
    for item in prog.steps:
        missing = uses(item) - known
        if missing:
            raise CodegenError(f"the causal model uses {', '.join(sorted(missing))} "
                               f"before any block computes it")
        known.update(defines(item))
    for d in prog.derivatives:
        if d not in known:
            raise CodegenError(f"no block computes the state derivative {d}")


# hoisting ----------------------------------------------------------------------------------
def hoist(prog: Program, syms: Symbols, fresh) -> None:
    """Move knowns-only work into the bind prologue (recomputed per parameter set)."""
    prog.constants = set(prog.knowns)
    prog.steps = hoist_steps(prog, prog.steps, syms, fresh)


def hoist_steps(prog: Program, steps: list, syms: Symbols, fresh) -> list:
    """Steps over knowns only go to `prog.bind_steps`; the rest keep their varying part."""
    const, memo, kept = prog.constants, prog.memo, []
    for item in steps:
        if isinstance(item, Step) and names_in(item.expr) <= const and not (
                item.guard is not None and names_in(item.expr) & _varying(prog)) and not (
                _fails_in_a_branch(item.expr) and names_in(item.expr) & _varying(prog)):
            prog.bind_steps.append(item)
            const.add(item.target)
            continue
        if not isinstance(item, (Step, LinearSolve, NewtonSolve)):
            kept.append(item)  # raw code (Jacobian solves): left alone
            continue
        _hoist_item(item, const, memo, prog.bind_steps, syms, fresh)
        kept.append(item)
    return kept


def _varying(prog: Program) -> set:
    """The varying knowns and the bind steps that read them. A singularity check on these
    stays out of bind: bind runs before the relations are settled, and the error must carry
    the time at which the system became singular."""
    out = set(prog.varying)
    for item in prog.bind_steps:
        if names_in(item.expr) & out:
            out.add(item.target)
    return out


def _hoist_item(item, const, memo, sink, syms, fresh):
    h = lambda e: hoist_expr(e, const, memo, sink, syms, fresh)
    if isinstance(item, Step):
        item.expr = h(item.expr)
    elif isinstance(item, LinearSolve):
        item.matrix = tuple(tuple(h(a) for a in row) for row in item.matrix)
        item.rhs = tuple(h(b) for b in item.rhs)
    else:
        for s in item.inner:
            s.expr = h(s.expr)
        item.residuals = tuple(h(r) for r in item.residuals)


def hoist_expr(e, const, memo, sink, syms, fresh):
    """Replace maximal knowns-only, non-trivial subtrees of `e` by bind-time values. Inside a
    branch of an if-expression only what cannot fail is hoisted: bind evaluates its values
    whichever branch is taken, so `if time < T_rise then a*(time - T0)/rising else a` with
    rising = 0 (the MSL Trapezoid's default) must not divide at bind (it did, and stopped)."""
    ctx = (const, memo, sink, syms, fresh)
    new, is_const = _hoist(e, ctx, False)
    return _lift(new, is_const, ctx, False)


def _hoist(e, ctx, branch: bool):
    """(expression with its knowns-only parts hoisted, whether all of it is knowns-only);
    `branch`: e is evaluated only under a condition."""
    const = ctx[0]
    if e.is_Symbol:
        return e, e.name in const
    if e.is_Atom:
        return e, True
    if isinstance(e, sympy.Piecewise):
        pieces = [(_hoist(p.expr, ctx, True), p.cond) for p in e.args]
        if all(c for (_, c), _ in pieces) and all(
                n in const for _, cond in pieces for n in names_in(cond)):
            return e, True
        return e.func(*[(_lift(x, c, ctx, True), cond) for (x, c), cond in pieces]), False
    if not isinstance(e, sympy.Expr):
        return e, all(n in const for n in names_in(e))
    parts = [_hoist(a, ctx, branch) for a in e.args]
    if all(c for _, c in parts):
        return e, True
    if e.is_Add or e.is_Mul:
        fixed = [a for a, c in parts if c and not a.is_Number]
        if len(fixed) >= 2 or (fixed and not fixed[0].is_Atom):
            part = _lift(e.func(*fixed), True, ctx, branch)
            rest = [a for a, c in parts if not (c and not a.is_Number)]
            return e.func(part, *rest), False
    args = [_lift(a, c, ctx, branch) for a, c in parts]
    if all(x is y for x, y in zip(args, e.args)):
        return e, False
    return e.func(*args), False


def _lift(e, is_const: bool, ctx, branch: bool):
    """A knowns-only, non-atomic expression becomes a hoisted symbol (in a branch, only one
    that cannot fail)."""
    if is_const and not e.is_Atom and not (branch and may_fail(e)) and not _fails_in_a_branch(e):
        const, memo, sink, syms, fresh = ctx
        return _hoisted(e, memo, sink, syms, fresh, const)
    return e


@lru_cache(maxsize=1 << 17)
def _fails_in_a_branch(e) -> bool:
    """An if-expression with a branch that can fail stays where it is evaluated: hoisted,
    bind would compute it with the relations' values before they are settled (all false at
    the first binding), `if time < 0.5 then 1 else log(r)` with r = 0 failing at the start.
    (Recursive and memoised per node, so a large table's Piecewise costs linear time.)"""
    if isinstance(e, sympy.Piecewise) and any(may_fail(p.expr) for p in e.args):
        return True
    return any(_fails_in_a_branch(a) for a in e.args)


_PARTIAL = (sympy.log, sympy.asin, sympy.acos, sympy.acosh, sympy.atanh, sympy.Mod)


@lru_cache(maxsize=1 << 17)
def may_fail(e) -> bool:
    """Whether evaluating e can raise for some values: a division by (or a negative or
    fractional power of) anything but a nonzero number, a function defined on part of the
    line, a call of a user function."""
    if isinstance(e, sympy.Pow) and not (e.exp.is_Integer and e.exp >= 0) and not (
            e.base.is_Number and e.base > 0):
        return True
    if isinstance(e, _PARTIAL) or isinstance(e, sympy.core.function.AppliedUndef):
        return True
    return any(may_fail(a) for a in e.args)


def _hoisted(e, memo, sink, syms, fresh, const):
    if e.is_Atom:
        return e
    sym = memo.get(e)
    if sym is None:
        name = fresh("h")
        sink.append(Step(name, e))
        const.add(name)
        sym = memo[e] = syms.symbol(name)
    return sym


# common subexpressions ---------------------------------------------------------------------
def share_subexpressions(steps: list, syms: Symbols, fresh) -> list:
    """CSE per segment of plain steps (systems are segment boundaries)."""
    out, segment = [], []
    for item in steps:
        if isinstance(item, Step):
            segment.append(item)
            continue
        out.extend(_cse_segment(segment, syms, fresh))
        segment = []
        out.append(item)
    out.extend(_cse_segment(segment, syms, fresh))
    return out


def _cheap(e) -> bool:
    """Not worth a temporary: an atom, or a number times an atom (e.g. -x, 2*x)."""
    return e.is_Atom or (e.is_Mul and len(e.args) == 2 and e.args[0].is_Number
                         and e.args[1].is_Atom)


def _tree_cse(exprs, symbols):
    """Common subtrees by hash-consing: (replacements, reduced expressions).

    Like sympy's tree_cse (a subtree seen twice gets a temporary), but one linear pass over
    hashed subtrees: sympy's version was the slowest codegen step on large models.
    """
    counts: dict = {}

    def count(e, branch=False):
        """`branch`: inside an if-expression's branch, where a subtree that can fail (a
        division, log, sqrt, ...) gets no temporary: a temporary is computed whether the
        branch applies or not (log(r) shared by two branches failed with r = 0)."""
        if _cheap(e):
            return
        if not isinstance(e, sympy.Expr):  # conditions, (expr, cond) pairs: look inside only
            for a in e.args:
                count(a, branch)
            return
        inner = branch or isinstance(e, sympy.Piecewise)
        if branch and may_fail(e):
            for a in e.args:
                count(a, inner)
            return
        n = counts.get(e, 0)
        counts[e] = n + 1
        if n == 0:
            for a in e.args:
                count(a, inner)

    for e in exprs:
        count(e)
    repeated = {e for e, n in counts.items() if n > 1}
    if not repeated:
        return [], list(exprs)
    replacements, memo = [], {}

    def rebuild(e):
        if e.is_Atom:
            return e
        done = memo.get(e)
        if done is not None:
            return done
        args = tuple(rebuild(a) for a in e.args)
        new = e if all(x is y for x, y in zip(args, e.args)) else e.func(*args)
        if e in repeated:
            sym = next(symbols)
            replacements.append((sym, new))
            new = sym
        memo[e] = new
        return new

    return replacements, [rebuild(e) for e in exprs]


def _cse_segment(segment, syms, fresh):
    if len(segment) < 2:
        return segment
    exprs = [s.expr for s in segment]
    symbols = (syms.symbol(fresh("c")) for _ in count())
    replacements, reduced = _tree_cse(exprs, symbols)
    if not replacements:
        return segment
    pending = {sym.name: Step(sym.name, e) for sym, e in replacements}
    order = [sym.name for sym, _ in replacements]
    placed: set = set()
    out = []

    def place(name):
        if name in placed:
            return
        placed.add(name)
        for dep in names_in(pending[name].expr):
            if dep in pending:
                place(dep)
        out.append(pending[name])

    for step, expr in zip(segment, reduced):
        for dep in sorted(names_in(expr) & pending.keys(), key=order.index):
            place(dep)
        out.append(Step(step.target, expr, step.guard))
    return out


def needed(steps: list, roots) -> list:
    """The steps that the `roots` depend on (dead-code elimination), in order."""
    want = set(roots)
    keep = []
    for item in reversed(steps):
        if want & set(defines(item)):
            keep.append(item)
            want |= uses(item)
    keep.reverse()
    return keep
