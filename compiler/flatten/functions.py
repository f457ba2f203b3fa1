"""Algorithm sections by symbolic execution: user functions are inlined, model algorithms and
when-statements become assignments.

Statements run on sympy values: `:=` updates a value table; an `if` whose condition is known
runs one branch, otherwise both run and each assigned value becomes a `Piecewise`; `for` loops
over known ranges are unrolled; `while` loops run while their condition is known. This covers
the closed-form functions of control laws (such as the generated jerk-limit functions) and
keeps them differentiable and visible to code generation.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import sympy

from pshev_dsl import ast
from pshev_dsl.diagnostics import LimitError, NameLookupError, SimulationError, TypeMismatchError

from .expressions import is_array
from .instance import Env, contents
from .pyfunction import RuntimeLoop, runtime_call
from .scope import resolve_class

MAX_WHILE = 100000


class _Return(Exception):
    pass


class _Break(Exception):
    pass


class Executor:
    """Runs statements. mode 'function': targets are local names; mode 'model': targets are
    model variables (symbols), and later reads see the values assigned so far."""

    def __init__(self, ctx, env: Env, mode: str):
        self.ctx, self.env, self.mode = ctx, env, mode
        self.values: dict = env.locals if mode == "function" else {}
        self.reinits: list = []
        self.asserts: list = []
        # Conditional break/return (under a condition known only at run time): from then on
        # each assignment keeps the old value where the condition holds. `outer`: the guard
        # inherited from enclosing branches and loops; `broken`/`returned`: where the
        # innermost loop was left by break / the function by return, since then.
        self.outer = sympy.false
        self.broken = sympy.false
        self.returned = sympy.false

    def value(self, expr):
        """The value of expr; in a model's algorithm, variables read as the values assigned
        to them so far (also inside relations, so `y > 1` after `y := u` is `u > 1`)."""
        if self.mode != "model":
            return self.ctx.evaluator.ev(expr, self.env)
        ev = self.ctx.evaluator
        saved, ev.assigned = ev.assigned, self.values
        try:
            return ev.ev(expr, self.env)
        finally:
            ev.assigned = saved

    def run(self, statements) -> None:
        for st in statements:
            getattr(self, "_" + type(st).__name__)(st)

    def _StAssign(self, st):
        self.assign(st.target, self.value(st.value), st)

    def _StTupleAssign(self, st):
        results = self.value(st.value)
        if not isinstance(results, tuple):
            results = (results,)
        for target, v in zip(st.targets, results):
            if target is not None:
                self.assign(target, v, st)

    @property
    def guard(self):
        """Where the statements being run are not executed (left by a break or return)."""
        return sympy.Or(self.outer, self.broken, self.returned)

    def assign(self, target: ast.ComponentRef, v, st) -> None:
        guard = self.guard
        if self.mode == "function":
            name = target.parts[0].name
            if target.parts[0].subscripts:
                arr = np.array(self.values[name], dtype=object, copy=True)
                idx = tuple(self.ctx.structural_int(s, self.env) - 1 for s in target.parts[0].subscripts)
                arr[idx] = v
                v = arr
            if guard is not sympy.false:
                v = _select(guard, self._unassigned(name, self.values), v)
            self.values[name] = v
            return
        keys = self.ctx.reference(target, self.env)
        if is_array(keys):
            for k, x in zip(keys.ravel(), np.broadcast_to(v, keys.shape).ravel()):
                self.values[k] = x if guard is sympy.false else \
                    _select(guard, self.values.get(k, k), x)
        else:
            self.values[keys] = v if guard is sympy.false else \
                _select(guard, self.values.get(keys, keys), v)

    def _StIf(self, st):
        pending = []
        for cond, body in st.branches:
            c = self.value(cond)
            if c is sympy.false:
                continue
            if c is sympy.true and not pending:
                self.run(body)
                return
            pending.append((c, body))
            if c is sympy.true:
                break
        else:
            pending.append((sympy.true, st.else_))
        self._merge_branches(pending)

    def _merge_branches(self, pending) -> None:
        """Run each branch from the same values; each assigned value becomes a Piecewise
        over the conditions (in order: the first that holds). A branch may break or return:
        its values at that point count, and where its condition holds the statements after
        are not executed (self.broken, self.returned)."""
        before = dict(self.values)
        saved = (self.outer, self.broken, self.returned)
        self.outer = self.guard
        outcomes = []
        for cond, body in pending:
            self.values.clear()
            self.values.update(before)
            self.broken = self.returned = sympy.false
            try:
                self.run(body)
            except _Break:
                self.broken = sympy.true
            except _Return:
                self.returned = sympy.true
            outcomes.append((cond, dict(self.values), self.broken, self.returned))
        self.outer, broken, returned = saved
        earlier = sympy.false  # the effective condition of a branch: no earlier one holds
        for cond, _, b, r in outcomes:
            here = sympy.And(cond, sympy.Not(earlier))
            broken = sympy.Or(broken, sympy.And(here, b))
            returned = sympy.Or(returned, sympy.And(here, r))
            earlier = sympy.Or(earlier, cond)
        self.broken, self.returned = broken, returned
        keys = {k for _, vals, _, _ in outcomes for k in vals}
        self.values.clear()
        self.values.update(before)
        for k in keys:
            branch_values = [vals[k] if k in vals else self._unassigned(k, before)
                             for _, vals, _, _ in outcomes]
            if all(_same(x, branch_values[0]) for x in branch_values[1:]) and \
                    (pending[-1][0] is sympy.true or _same(branch_values[0], before.get(k))):
                self.values[k] = branch_values[0]
                continue
            pieces = [(x, c) for x, (c, _, _, _) in zip(branch_values, outcomes)]
            if pieces[-1][1] is not sympy.true:
                pieces.append((self._unassigned(k, before), sympy.true))
            self.values[k] = _piecewise(pieces)

    def _unassigned(self, key, before):
        if key in before:
            return before[key]
        if self.mode == "model":
            return key
        raise TypeMismatchError(f"'{key}' may be used before it is assigned in a function",
                                None)

    def _StFor(self, st):
        (name, rng), *rest = st.indices
        values = self.ctx.evaluator.ev(rng, self.env)
        body = st.body if not rest else [ast.StFor(tuple(rest), st.body, st.span)]
        self._loop([(lambda v=v: self.env.with_loop(name, v)) for v in values], body, None)

    def _loop(self, iterations, body, condition) -> None:
        """Run `body` once per item of `iterations` (a function giving the loop's Env), or,
        for a while-loop, while `condition` holds (iterations None); a break under a
        run-time condition guards what follows (see _merge_branches)."""
        saved_env, saved = self.env, (self.outer, self.broken, self.returned)
        self.outer, self.broken, self.returned = self.guard, sympy.false, sympy.false
        try:
            count = 0
            for make_env in iterations if iterations is not None else _forever():
                if iterations is not None:
                    self.env = make_env()
                elif not self._while_holds(condition, count):
                    break
                count += 1
                try:
                    self.run(body)
                except _Break:
                    break
                except _Return:
                    self.returned = sympy.true
                if sympy.Or(self.broken, self.returned) is sympy.true:
                    break
            returned = self.returned
        finally:
            self.env = saved_env
            self.outer, self.broken, self.returned = saved
        self.returned = sympy.Or(self.returned, returned)

    def _while_holds(self, condition, count: int) -> bool:
        if count >= MAX_WHILE:
            raise SimulationError(f"while-loop did not end after {MAX_WHILE} iterations",
                                  condition.span)
        c = self.value(condition)
        if c is sympy.false or self.guard is sympy.true:
            return False
        if c is not sympy.true and self.mode == "model":
            raise TypeMismatchError("a while-loop in a model's algorithm needs a condition "
                                    "known when the model is compiled (put the loop in a "
                                    "function: pshev calls such a function at run time)",
                                    condition.span)
        if c is not sympy.true:
            raise RuntimeLoop("a while-loop condition depends on run-time values",
                              condition.span)
        return True

    def _StWhile(self, st):
        self._loop(None, st.body, st.condition)

    def _StReturn(self, st):
        raise _Return()

    def _StBreak(self, st):
        raise _Break()

    def _StCall(self, st):
        name = st.call.func.dotted
        if name == "reinit" and self.mode == "model":
            target = self.ctx.reference(st.call.args[0], self.env)
            self.reinits.append((target, self.value(st.call.args[1])))
        elif name == "assert":
            msg = self.value(st.call.args[1]) if len(st.call.args) > 1 else "assertion failed"
            self.asserts.append((self.value(st.call.args[0]), self.ctx.text(msg, st.span),
                                 st.span))
        elif name == "terminate":
            self.asserts.append((sympy.false, self.ctx.text(self.value(st.call.args[0]),
                                                            st.span), st.span))
        else:
            self.value(st.call)

    def _StWhen(self, st):
        raise TypeMismatchError("a when-statement is only allowed in the algorithm section of a "
                                "model, not nested", st.span)


def call_user_function(ctx, call: ast.Call, env: Env, args: list, kwargs: dict):
    """Inline a user function: bind its inputs, run its algorithm, return its output(s)."""
    try:
        scope = resolve_class(env.lex, call.func)
    except NameLookupError:
        raise NameLookupError(f"unknown function '{call.func.dotted}'", call.span) from None
    if scope.kind != "function":
        raise TypeMismatchError(f"'{call.func.dotted}' is a {scope.kind}, not a function",
                                call.span)
    comps, inputs, outputs, local_env = bind_arguments(ctx, scope, call, args, kwargs)
    values = local_env.locals
    if scope.cls.external is not None:  # external "C": called, not inlined
        from .external import external_call

        lexes = {c.name: lex for c, lex, _ in comps}
        return external_call(ctx, scope, call, [(c, lexes[c.name]) for c in inputs],
                             [(c, lexes[c.name]) for c in outputs], values, local_env)
    arguments = [values[c.name] for c in inputs]
    annotated = _derivative_annotation(scope)
    if annotated is not None and not getattr(ctx, "plain_inline", False):
        kept = _kept_call(ctx, scope, call, inputs, outputs, arguments, annotated)
        if kept is not None:
            return kept
    try:
        _run_body(ctx, scope, local_env, call)
    except RuntimeLoop:  # a while-loop on run-time values: the function runs at run time
        return runtime_call(ctx, scope, arguments, call.span)
    missing = [c.name for c in outputs if c.name not in values or
               (is_array(values[c.name]) and any(x is None for x in values[c.name].ravel()))]
    if missing:
        raise TypeMismatchError(f"function '{scope.qualname}' does not assign its output(s) "
                                f"{', '.join(missing)}", call.span)
    results = tuple(values[c.name] for c in outputs)
    return results[0] if len(results) == 1 else results


def _derivative_annotation(scope):
    """(derivative function name, names without derivatives, order) of a function's
    `annotation(derivative(...) = f_der)`, or None."""
    ann = scope.cls.annotation
    for arg in (ann.arguments if ann is not None else ()):
        if getattr(arg, "name", None) != "derivative" or arg.modification is None:
            continue
        mod = arg.modification
        if not isinstance(mod.value, ast.ComponentRef):
            return None
        without, order = set(), 1
        for sub in mod.arguments:
            value = sub.modification.value if sub.modification is not None else None
            if sub.name in ("noDerivative", "zeroDerivative") and \
                    isinstance(value, ast.ComponentRef):
                without.add(value.dotted)
            elif sub.name == "order" and isinstance(value, ast.Number):
                order = int(value.value)
        return mod.value, frozenset(without), order
    return None


NOT_DIFFERENTIATED = ("Integer", "Boolean", "String")


def flat_of(values) -> list:
    return [x for v in values for x in (list(v.ravel()) if is_array(v) else [v])]


def _kept_call(ctx, scope, call, inputs, outputs, arguments, annotated):
    """A call of a function with a derivative annotation: kept as a DerivativeCall with the
    bodies of f and of its derivative functions over placeholders
    (compiler/derivative_calls.py); None (inline it as usual) where its inputs are all
    numbers or it has not one scalar Real output."""
    from compiler import derivative_calls as dc

    flat = flat_of(arguments)
    varying = {x for a in flat if isinstance(a, sympy.Basic) for x in a.free_symbols
               if not ctx.is_parameter(x)}
    if len(outputs) != 1 or outputs[0].dims or not varying:
        return None  # a parameter expression is evaluated as it is
    k = len(dc.ENTRIES)
    holders, diff, shapes = [], [], []  # placeholders per input; flat indices, shapes of diff.
    for c, v in zip(inputs, arguments):
        shape = v.shape if is_array(v) else ()
        syms = [sympy.Symbol(f"{scope.qualname}#{k}.{c.name}{i}") for i in
                range(int(np.prod(shape)) if shape else 1)]
        if c.name not in annotated[1] and c.type_name.dotted not in NOT_DIFFERENTIATED:
            diff.extend(range(len(flat_of(holders)), len(flat_of(holders)) + len(syms)))
            shapes.append(shape)
        holders.append(np.array(syms, dtype=object).reshape(shape) if shape else syms[0])
    levels, fscope, groups, order = [], scope, [], 0
    while fscope is not None:
        args = holders + [g for group in groups for g in group]
        levels.append((tuple(flat_of(args)), _plain_inline(ctx, fscope, call, args)))
        nxt = _derivative_annotation(fscope)
        if nxt is None or (order > 0 and nxt[2] != order + 1):
            break
        try:
            fscope = resolve_class(fscope.parent, nxt[0])
        except NameLookupError:
            raise NameLookupError(f"unknown derivative function '{nxt[0].dotted}' of "
                                  f"'{fscope.qualname}'", call.span) from None
        order += 1
        group = []
        for j, shape in enumerate(shapes):
            n = int(np.prod(shape)) if shape else 1
            syms = [sympy.Symbol(f"{scope.qualname}#{k}.d{order}.{j}.{i}") for i in range(n)]
            group.append(np.array(syms, dtype=object).reshape(shape) if shape else syms[0])
        groups.append(group)
    if len(levels) == 1:
        return None
    key = dc.register(scope.qualname, levels, len(flat), tuple(diff))
    return dc.DerivativeCall(sympy.Integer(key), sympy.Integer(0), *flat)


def _plain_inline(ctx, scope, call, args):
    """f(args) inlined, without keeping annotated calls (the bodies of an entry)."""
    was = getattr(ctx, "plain_inline", False)
    ctx.plain_inline = True
    try:
        comps, inputs, outputs, local_env = bind_arguments(ctx, scope, call, args, {})
        _run_body(ctx, scope, local_env, call)
        out = local_env.locals.get(outputs[0].name)
    finally:
        ctx.plain_inline = was
    if out is None:
        raise TypeMismatchError(f"function '{scope.qualname}' does not assign its output "
                                f"{outputs[0].name}", call.span)
    return out


def bind_arguments(ctx, scope, call: ast.Call, args: list, kwargs: dict):
    """(components, inputs, outputs, the function's Env with its inputs and defaults bound)."""
    comps = contents(scope).components
    inputs = [c for c, _, _ in comps if c.prefixes.causality == "input"]
    outputs = [c for c, _, _ in comps if c.prefixes.causality == "output"]
    if len(args) > len(inputs):
        raise TypeMismatchError(f"'{scope.qualname}' takes {len(inputs)} inputs, {len(args)} "
                                "given", call.span)
    local_env = Env(None, scope, (), {})
    values = local_env.locals
    for comp, a in zip(inputs, args):
        values[comp.name] = a
    for name, a in kwargs.items():
        if name not in {c.name for c in inputs}:
            raise TypeMismatchError(f"'{scope.qualname}' has no input '{name}'", call.span)
        values[name] = a
    for comp, lex, _ in comps:
        if comp.name in values:
            continue
        if comp.modification is not None and comp.modification.value is not None:
            values[comp.name] = ctx.evaluator.ev(comp.modification.value, local_env)
        elif comp.prefixes.causality == "input":
            raise TypeMismatchError(f"input '{comp.name}' of '{scope.qualname}' is not given",
                                    call.span)
        elif comp.dims:  # an array assigned element by element: its size from the declaration
            dims = [ctx.structural_int(d, local_env) for d in comp.dims]
            values[comp.name] = np.full(dims, None, dtype=object)
    return comps, inputs, outputs, local_env


MAX_CALL_DEPTH = 50  # functions inlined inside functions


def _run_body(ctx, scope, local_env: Env, call: ast.Call) -> None:
    """Run the function's algorithm, inlined; a function that is being inlined already calls
    itself, which inlining cannot end."""
    active = ctx.inlining
    if scope in active:
        cycle = " -> ".join(s.qualname for s in active[active.index(scope):] + [scope])
        raise TypeMismatchError(f"function '{scope.qualname}' calls itself ({cycle}); pshev "
                                "inlines functions, so recursion is not supported", call.span)
    if len(active) >= MAX_CALL_DEPTH:
        raise LimitError(f"functions call each other more than {MAX_CALL_DEPTH} deep "
                         f"({active[0].qualname} -> ... -> {scope.qualname}); pshev inlines "
                         f"them and supports at most {MAX_CALL_DEPTH} levels", call.span)
    active.append(scope)
    ctx.evaluator.no_event += 1  # relations inside functions never generate events
    try:
        for alg, lex in contents(scope).algorithms:  # inherited ones too (`function f = g`)
            ex = Executor(ctx, replace(local_env, lex=lex), "function")
            ex.run(alg.statements)
    except _Return:
        pass
    finally:
        ctx.evaluator.no_event -= 1
        active.pop()


def _forever():
    while True:
        yield None


def _same(a, b) -> bool:
    if is_array(a) or is_array(b):
        return is_array(a) and is_array(b) and a.shape == b.shape and \
            all(_same(x, y) for x, y in zip(a.ravel(), b.ravel()))
    return a is b or (a is not None and b is not None and a == b)


def _piecewise(pieces):
    """Piecewise over (value, condition) pairs; arrays element by element; a Boolean value
    as logic, so that it stays a Boolean."""
    first = pieces[0][0]
    if any(is_array(v) for v, _ in pieces):
        shape = next(v.shape for v, _ in pieces if is_array(v))
        out = np.empty(shape, dtype=object)
        for idx in np.ndindex(shape):
            out[idx] = _piecewise([(v[idx] if is_array(v) else v, c) for v, c in pieces])
        return out
    if isinstance(first, str):
        raise TypeMismatchError("a String assigned under a condition known only at run time "
                                "is not supported", None)
    if all(getattr(v, "is_Boolean", False) for v, _ in pieces):
        expr = pieces[-1][0]
        for v, c in reversed(pieces[:-1]):
            expr = sympy.Or(sympy.And(c, v), sympy.And(sympy.Not(c), expr))
        return expr
    return sympy.Piecewise(*pieces)


def _select(guard, old, new):
    """`old` where `guard` holds, else `new` (element by element for arrays)."""
    if _same(old, new) or old is None:  # None: not assigned yet, so any value will do
        return new
    if is_array(old) and is_array(new) and any(x is None for x in old.ravel()):
        old = np.where(np.vectorize(lambda x: x is None, otypes=[bool])(old), new, old)
    return _piecewise([(old, guard), (new, sympy.true)])


def _xreplace(v, table):
    if is_array(v):
        return np.vectorize(lambda x: _xreplace(x, table), otypes=[object])(v)
    if isinstance(v, sympy.Basic):
        return v.xreplace(table)
    return v
