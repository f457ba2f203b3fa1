"""AST expressions to sympy: names to flat symbols, arrays as numpy object arrays, built-ins.

`Evaluator.ev(expr, env)` returns a sympy expression, a Python str (String values), or a numpy
object array of those (arrays of any rank). Relations outside `noEvent`/`smooth` become relation
symbols registered with the flattening context, so that events can be generated for them.
"""
from __future__ import annotations

import math
import operator

import numpy as np
import sympy

from pshev_dsl import ast
from pshev_dsl.diagnostics import (ArraySizeError, LimitError, NameLookupError, PshevError,
                                   TypeMismatchError)

from compiler.dae import TIME, der_symbol, pre_symbol

from . import builtins as bi
from . import clockops
from .scope import enumeration_of

RELATIONS = {"<": sympy.Lt, "<=": sympy.Le, ">": sympy.Gt, ">=": sympy.Ge}
EQUALITIES = {"==": sympy.Eq, "<>": sympy.Ne}
STATE_SELECT = ("never", "avoid", "default", "prefer", "always")


def is_array(v) -> bool:
    return isinstance(v, np.ndarray)


def elementwise(f, a, b):
    if is_array(a) or is_array(b):
        if is_array(a) and is_array(b) and a.shape != b.shape:
            raise ValueError(f"array sizes {list(a.shape)} and {list(b.shape)} differ")
        return np.vectorize(f, otypes=[object])(a, b)
    return f(a, b)


MAX_ELEMENTS = 100_000  # per array or range: every element becomes its own sympy expression
MAX_DIMENSIONS = 32


def check_array_size(dims, span, what: str) -> None:
    """An array of these dimensions is one pshev can build, else a LimitError at `span`."""
    if len(dims) > MAX_DIMENSIONS:
        raise LimitError(f"{what} has {len(dims)} dimensions; pshev supports at most "
                         f"{MAX_DIMENSIONS}", span)
    if math.prod(dims) > MAX_ELEMENTS:
        raise LimitError(f"{what} has {math.prod(dims)} elements; pshev supports at most "
                         f"{MAX_ELEMENTS} in one array", span)


def to_sympy_number(value):
    if isinstance(value, bool):
        return sympy.true if value else sympy.false
    if isinstance(value, int):
        return sympy.Integer(value)
    return sympy.Float(value)


class Evaluator:
    """Translates expressions in an environment; `ctx` is the flattening context."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.no_event = 0
        self.clocks = clockops.ClockCalls(self)
        self.assigned: dict = {}  # variable -> value assigned so far by a model algorithm

    # ------------------------------------------------------------------ dispatch
    def ev(self, e, env):
        method = getattr(self, "_" + type(e).__name__)
        return method(e, env)

    def _Number(self, e, env):
        return to_sympy_number(e.value)

    def _String(self, e, env):
        return e.value

    def _Boolean(self, e, env):
        return sympy.true if e.value else sympy.false

    def _ArrayLit(self, e, env):
        items = [self.ev(x, env) for x in e.elements]
        return _stack(items, e.span)

    def _MatrixLit(self, e, env):
        rows = []
        for row in e.rows:
            parts = [_as_2d(self.ev(x, env)) for x in row]
            rows.append(np.concatenate(parts, axis=1))
        try:
            return np.concatenate(rows, axis=0)
        except ValueError:
            raise ArraySizeError("matrix rows have different numbers of columns", e.span) from None

    def _Range(self, e, env):
        start = self.ctx.structural_value(e.start, env)
        step = self.ctx.structural_value(e.step, env) if e.step is not None else 1
        stop = self.ctx.structural_value(e.stop, env)
        if step == 0:
            raise LimitError("the step of a range cannot be 0", e.span)
        check_array_size((max(0, math.floor((stop - start) / step + 1e-9) + 1),), e.span,
                         "the range")
        values = []
        v = start
        while (step > 0 and v <= stop + 1e-12) or (step < 0 and v >= stop - 1e-12):
            values.append(v)
            v += step
        arr = np.empty(len(values), dtype=object)
        arr[:] = [to_sympy_number(x) for x in values]
        return arr

    def _Comprehension(self, e, env):
        (name, rng), *rest = e.indices
        values = self.ev(rng, env)
        items = []
        for v in values:
            sub = env.with_loop(name, v)
            inner = e.expr if not rest else ast.Comprehension(e.expr, tuple(rest), e.span)
            items.append(self.ev(inner, sub))
        return _stack(items, e.span)

    def _UnaryOp(self, e, env):
        v = self.ev(e.operand, env)
        if e.op == "-":
            return -v if not is_array(v) else np.vectorize(operator.neg, otypes=[object])(v)
        if e.op == "+":
            return v
        return _logical_not(v)

    def _BinaryOp(self, e, env):
        chain = [e]  # a left-associative chain a + b + c ..., folded without recursion
        while isinstance(chain[-1].left, ast.BinaryOp) and chain[-1].left.op != "^":
            chain.append(chain[-1].left)
        value = self.ev(chain[-1].left, env)
        for link in reversed(chain):
            right = self.ev(link.right, env)
            if link.op in RELATIONS or link.op in EQUALITIES:
                self._check_enumerations(link, value, right, env)
            value = self._fold(link, value, right)
        return value

    def _check_enumerations(self, e, a, b, env):
        """Modelica compares enumeration values of one type only (3.6, 4.9.5): two
        different enumeration types, or an enumeration value and a number, are an error
        (pshev computes with ordinals, so it would otherwise compare them silently)."""
        ta, tb = self._enumeration(e.left, a, env), self._enumeration(e.right, b, env)
        if ta == tb or (ta is None and tb is None):
            return
        if ta is not None and tb is not None:
            raise TypeMismatchError(f"'{e.op}' compares values of two enumeration types, "
                                    f"{ta} and {tb}", e.span)
        other = e.right if ta is not None else e.left
        if isinstance(other, ast.Number):
            raise TypeMismatchError(f"'{e.op}' compares a value of the enumeration "
                                    f"{ta or tb} with a number: compare with a literal of "
                                    f"{ta or tb}, or convert it with Integer()", e.span)

    def _enumeration(self, expr, value, env):
        """The enumeration type of an operand, when it is a literal (E.a) or an instance
        of an enumeration type; None otherwise (unknown counts as no enumeration)."""
        if not isinstance(expr, ast.ComponentRef):  # Integer(e) is no enumeration value
            return None
        if env.locals is not None and expr.parts[0].name in env.locals:
            return None  # a function's variable: its value may be an argument's symbol
        if isinstance(value, sympy.Symbol):
            node = self.ctx.node_of.get(value)
            return getattr(node, "enum", None)
        if len(expr.parts) >= 2 and env.lex and not any(p.subscripts for p in expr.parts):
            head = ast.ComponentRef(expr.parts[:-1], expr.global_, expr.span)
            try:
                found = enumeration_of(env.lex, head)
            except PshevError:
                return None
            return found.qualname if found is not None else None
        return None

    def _fold(self, e, a, b):
        try:
            return self._binary(e.op, a, b, e)
        except ValueError as err:
            raise ArraySizeError(f"{err} in '{e.op}'", e.span) from None
        except OverflowError as err:
            raise LimitError(str(err), e.span) from None
        except TypeError as err:
            raise TypeMismatchError(f"operands of '{e.op}' do not fit: {err}", e.span) from None

    def _binary(self, op, a, b, e):
        if op in ("+", "-", ".+", ".-"):
            if isinstance(a, str) or isinstance(b, str):
                if op != "+":
                    raise TypeError("Strings can only be joined with '+'")
                return self.ctx.text(a, e.span) + self.ctx.text(b, e.span)
            f = operator.add if op in ("+", ".+") else operator.sub
            return elementwise(f, a, b)
        if op == "*":
            if is_array(a) and is_array(b):
                return _matmul(a, b)
            return elementwise(operator.mul, a, b)
        if op in (".*",):
            return elementwise(operator.mul, a, b)
        if op in ("/", "./"):
            return elementwise(_divide, a, b)
        if op in ("^", ".^"):
            return elementwise(_power, a, b)
        if op in RELATIONS:
            return elementwise(lambda x, y: self.relation(op, x, y, e), a, b)
        if op in EQUALITIES:
            return elementwise(lambda x, y: _equality(op, x, y), a, b)
        if op == "and":
            return elementwise(lambda x, y: sympy.And(_boolean(x), _boolean(y)), a, b)
        if op == "or":
            return elementwise(lambda x, y: sympy.Or(_boolean(x), _boolean(y)), a, b)
        raise TypeMismatchError(f"unknown operator '{op}'", e.span)

    def relation(self, op, x, y, e):
        rel = RELATIONS[op](x, y)
        if rel in (sympy.true, sympy.false) or self.no_event:
            return rel
        if all(self.ctx.is_parameter(s) for s in rel.free_symbols):
            return rel  # parameters and constants only: no events needed
        return self.ctx.relation_symbol(rel, e.span)

    def _IfExpr(self, e, env):
        pieces = []
        for cond, val in e.branches:
            c = self.ev(cond, env)
            if not _is_boolean(c):
                raise TypeMismatchError("the condition of an if-expression must be a Boolean; "
                                        "a number is not a Boolean", cond.span)
            if c is sympy.false:
                continue
            v = self.ev(val, env)
            if c is sympy.true:
                if not pieces:
                    return v
                pieces.append((v, sympy.true))
                break
            pieces.append((v, c))
        else:
            pieces.append((self.ev(e.else_, env), sympy.true))
        if len(pieces) == 1:
            return pieces[0][0]
        return _piecewise(pieces, e.span)

    def _ComponentRef(self, e, env):
        v = self.ctx.reference(e, env)
        if self.assigned:  # inside a model's algorithm: the values assigned so far
            from .functions import _xreplace
            v = _xreplace(v, self.assigned)
        return v

    def _Colon(self, e, env):
        raise TypeMismatchError("':' is only allowed as a subscript", e.span)

    def _End(self, e, env):
        raise TypeMismatchError("'end' is only allowed in a subscript", e.span)

    # ------------------------------------------------------------------ calls
    def _Call(self, e, env):
        name = e.func.dotted
        special = getattr(self, "_call_" + name, None)
        if special is not None and not self.ctx.is_user_function(e.func, env):
            return special(e, env)
        if name in clockops.OPERATORS and not self.ctx.is_user_function(e.func, env):
            return self.clocks.call(name, e, env)
        extra = _more_builtins().get(name)
        if extra is not None and not self.ctx.is_user_function(e.func, env):
            return extra(self, e, env)
        if name in bi.MATH and not self.ctx.is_user_function(e.func, env):
            args = [self.ev(a, env) for a in e.args]
            return bi.apply_math(name, args, e.span)
        return self.ctx.call_function(e, env, [self.ev(a, env) for a in e.args],
                                      {k: self.ev(v, env) for k, v in e.kwargs})

    def _call_der(self, e, env):
        _arity(e, 1)
        v = self.ev(e.args[0], env)
        if is_array(v):
            return np.vectorize(self.derivative, otypes=[object])(v)
        return self.derivative(v)

    def derivative(self, v):
        if isinstance(v, sympy.Symbol):
            return der_symbol(v) if self.ctx.is_continuous(v) else sympy.Integer(0)
        total = sympy.diff(v, TIME)
        for s in v.free_symbols:
            if self.ctx.is_continuous(s):
                total += sympy.diff(v, s) * der_symbol(s)
        return total

    def _call_pre(self, e, env):
        return _map(pre_symbol, self._variable_argument(e, env))

    def _call_edge(self, e, env):
        return _map(lambda s: sympy.And(s, sympy.Not(pre_symbol(s))),
                    self._variable_argument(e, env))

    def _call_change(self, e, env):
        return _map(lambda s: sympy.Ne(s, pre_symbol(s)), self._variable_argument(e, env))

    def _variable_argument(self, e, env):
        """The argument of pre/edge/change: a variable (or an array of variables)."""
        _arity(e, 1)
        v = self.ev(e.args[0], env)
        items = v.ravel() if is_array(v) else [v]
        if not all(isinstance(s, sympy.Symbol) and not self.ctx.is_parameter(s) for s in items):
            raise TypeMismatchError(f"{e.func.dotted}() needs a variable as its argument, not an "
                                    "expression (introduce a variable for it)", e.span)
        return v

    def _call_initial(self, e, env):
        _arity(e, 0)
        return sympy.Symbol("initial()")

    def _call_terminal(self, e, env):
        _arity(e, 0)
        return sympy.Symbol("terminal()")

    def _call_sample(self, e, env):
        """`sample(start, interval)` (an event at start + k*interval), or the synchronous
        `sample(u, clock)` / `sample(u)` of chapter 16 (clockops)."""
        if len(e.args) not in (1, 2) or e.kwargs:
            _arity(e, 2)
        args = [self.ev(a, env) for a in e.args]
        if len(args) == 1 or isinstance(args[1], clockops.ClockValue):
            return self.clocks.sample(e, args[0], args[1] if len(args) == 2 else None)
        start, interval = args
        return self.ctx.sample_symbol(start, interval, e.span)

    def _call_noEvent(self, e, env):
        _arity(e, 1)
        self.no_event += 1
        try:
            return self.ev(e.args[0], env)
        finally:
            self.no_event -= 1

    def _call_smooth(self, e, env):
        _arity(e, 2)
        self.no_event += 1
        try:
            return self.ev(e.args[1], env)
        finally:
            self.no_event -= 1

    def _call_size(self, e, env):
        v = self.ev(e.args[0], env)
        shape = v.shape if is_array(v) else ()
        if len(e.args) == 2:
            k = self.ctx.structural_int(e.args[1], env)
            if not 1 <= k <= len(shape):
                raise ArraySizeError(f"size(..., {k}) of an array with {len(shape)} dimensions",
                                     e.span)
            return sympy.Integer(shape[k - 1])
        return _stack([sympy.Integer(s) for s in shape], e.span)

    def _call_sum(self, e, env):
        v = self.ev(e.args[0], env)
        return sympy.Add(*v.ravel()) if is_array(v) else v

    def _call_product(self, e, env):
        v = self.ev(e.args[0], env)
        return sympy.Mul(*v.ravel()) if is_array(v) else v

    def _call_min(self, e, env):
        return self._minmax(e, env, sympy.Min)

    def _call_max(self, e, env):
        return self._minmax(e, env, sympy.Max)

    def _minmax(self, e, env, f):
        vals = [self.ev(a, env) for a in e.args]
        if len(vals) == 1 and is_array(vals[0]):
            return f(*vals[0].ravel())
        return elementwise(f, *vals) if len(vals) == 2 else f(*vals)

    def _call_fill(self, e, env):
        v = self.ev(e.args[0], env)
        dims = [self.ctx.structural_int(a, env) for a in e.args[1:]]
        if any(d < 0 for d in dims):
            raise ArraySizeError(f"negative array size in '{e.func.dotted}'", e.span)
        check_array_size(dims, e.span, f"the array of '{e.func.dotted}'")
        arr = np.empty(dims, dtype=object)
        arr.fill(v)
        return arr

    def _call_zeros(self, e, env):
        return self._call_fill(ast.Call(e.func, (ast.Number(0),) + e.args, (), e.span), env)

    def _call_ones(self, e, env):
        return self._call_fill(ast.Call(e.func, (ast.Number(1),) + e.args, (), e.span), env)

    def _call_identity(self, e, env):
        n = self.ctx.structural_int(e.args[0], env)
        check_array_size((max(n, 0), max(n, 0)), e.span, "the array of 'identity'")
        arr = np.empty((max(n, 0), max(n, 0)), dtype=object)
        for i in range(n):
            for j in range(n):
                arr[i, j] = sympy.Integer(int(i == j))
        return arr

    def _call_transpose(self, e, env):
        return self.ev(e.args[0], env).T

    def _call_Integer(self, e, env):  # the ordinal of an enumeration value
        _arity(e, 1)
        v = self.ev(e.args[0], env)
        if self.ctx.type_of(v) not in ("Integer", None) and not isinstance(v, sympy.Symbol):
            raise TypeMismatchError("'Integer()' takes an enumeration value (use integer() "
                                    "to round a Real down)", e.span)
        return v

    def _call_integer(self, e, env):
        return sympy.floor(self.ev(e.args[0], env))

    def _call_interpolate(self, e, env):  # 1-D table interpolation, see builtins.interpolate
        args = [self.ev(a, env) for a in e.args]
        if len(args) == 2:
            return bi.table_interpolate(*args, e.span)
        if len(args) != 3:
            raise TypeMismatchError("'interpolate' takes (x, y, xi) or (table, xi), "
                                    f"{len(args)} arguments given", e.span)
        return bi.interpolate(*args, e.span)


# ---------------------------------------------------------------------- the built-in names
def builtin_names() -> frozenset:
    """Every name `Evaluator._Call` takes as a built-in when no user function of that name is
    in scope: its `_call_*` operators, the clock operators, the array built-ins and the
    mathematical functions."""
    own = {m[len("_call_"):] for m in vars(Evaluator) if m.startswith("_call_")}
    return frozenset(own | set(clockops.OPERATORS) | set(_more_builtins()) | set(bi.MATH))


def pshev_only_builtins() -> frozenset:
    """The built-ins of pshev that Modelica does not have (docs/language.md): a model that
    calls one is not Modelica another tool could read."""
    return builtin_names() - bi.MODELICA_BUILTINS


# ---------------------------------------------------------------------- helpers
def _more_builtins() -> dict:
    from .arraybuiltins import CALLS  # imports this module

    return CALLS


def _arity(e: ast.Call, n: int) -> None:
    if len(e.args) != n:
        raise TypeMismatchError(f"'{e.func.dotted}' takes {n} argument{'s' * (n != 1)}, "
                                f"{len(e.args)} given", e.span)


def _map(f, v):
    return np.vectorize(f, otypes=[object])(v) if is_array(v) else f(v)


def _stack(items, span):
    if not items:
        return np.empty(0, dtype=object)
    if any(is_array(x) for x in items):
        shapes = {x.shape if is_array(x) else () for x in items}
        if len(shapes) != 1:
            raise ArraySizeError("array elements have different sizes", span)
        return np.stack(items)
    arr = np.empty(len(items), dtype=object)
    arr[:] = items
    return arr


def _as_2d(v):
    if not is_array(v):
        arr = np.empty((1, 1), dtype=object)
        arr[0, 0] = v
        return arr
    return v.reshape(1, -1) if v.ndim == 1 else v


def _matmul(a, b):
    if a.ndim == 1 and b.ndim == 1:
        if a.shape != b.shape:
            raise ValueError(f"vectors of sizes {a.shape[0]} and {b.shape[0]}")
        return sympy.Add(*[x * y for x, y in zip(a, b)])
    if a.shape[-1] != b.shape[0]:
        raise ValueError(f"matrix sizes {list(a.shape)} and {list(b.shape)} do not agree")
    return np.dot(a, b)


def _divide(a, b):
    return a / b


def _power(a, b):
    if _is_number(a) and _is_number(b) and a != 0 and abs(a) != 1:
        magnitude = float(b) * math.log10(abs(float(a)))  # of the result, in decades
        if magnitude > 308:
            raise OverflowError(f"{a}^{b} is too large: a Real is at most about 1.8e308")
        if magnitude < -330:
            return sympy.Float(0.0)  # below the smallest Real (and no exact 1/9^387420489)
    return a ** b


def _is_number(v) -> bool:
    return isinstance(v, sympy.Number) and v.is_finite


def _equality(op, x, y):
    if isinstance(x, str) or isinstance(y, str):
        eq = str(x) == str(y)
        return sympy.true if (eq == (op == "==")) else sympy.false
    return EQUALITIES[op](x, y)


def _is_boolean(v) -> bool:
    if isinstance(v, bool) or v in (sympy.true, sympy.false):
        return True
    if is_array(v):
        return all(_is_boolean(x) for x in v.ravel())
    return isinstance(v, sympy.Basic) and (v.is_Boolean or v.is_Relational or
                                           (v.is_Symbol and not v.is_number))


def _boolean(v):
    if isinstance(v, bool):
        return sympy.true if v else sympy.false
    if isinstance(v, (sympy.Integer, sympy.Float)) or v in (sympy.S.Zero, sympy.S.One):
        raise TypeError("a number is not a Boolean")
    return v


def _logical_not(v):
    return _map(lambda x: sympy.Not(_boolean(x)), v)


def _piecewise(pieces, span):
    if any(is_array(v) for v, _ in pieces):
        shape = next(v.shape for v, _ in pieces if is_array(v))
        out = np.empty(shape, dtype=object)
        for idx in np.ndindex(shape):
            out[idx] = sympy.Piecewise(*[((v[idx] if is_array(v) else v), c) for v, c in pieces])
        return out
    if all(v.is_Boolean if hasattr(v, "is_Boolean") else False for v, _ in pieces):
        # a Boolean-valued if-expression: build it from logic so it stays a Boolean
        expr = pieces[-1][0]
        for v, c in reversed(pieces[:-1]):
            expr = sympy.Or(sympy.And(c, v), sympy.And(sympy.Not(c), expr))
        return expr
    return sympy.Piecewise(*pieces)


__all__ = ["Evaluator", "is_array", "to_sympy_number", "STATE_SELECT", "math"]
