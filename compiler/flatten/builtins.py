"""Built-in mathematical functions of the language and their sympy counterparts."""
from __future__ import annotations

import numpy as np
import sympy

from pshev_dsl.diagnostics import TypeMismatchError


def _mod(x, y):
    return x - sympy.floor(x / y) * y


def _rem(x, y):
    return x - y * sympy.Piecewise((sympy.floor(x / y), x / y >= 0), (sympy.ceiling(x / y), True))


def _div(x, y):
    return sympy.Piecewise((sympy.floor(x / y), x / y >= 0), (sympy.ceiling(x / y), True))


MATH = {
    "sin": (1, sympy.sin), "cos": (1, sympy.cos), "tan": (1, sympy.tan),
    "asin": (1, sympy.asin), "acos": (1, sympy.acos), "atan": (1, sympy.atan),
    "atan2": (2, sympy.atan2), "sinh": (1, sympy.sinh), "cosh": (1, sympy.cosh),
    "tanh": (1, sympy.tanh), "exp": (1, sympy.exp), "log": (1, sympy.log),
    "log10": (1, lambda x: sympy.log(x, 10)), "sqrt": (1, sympy.sqrt), "abs": (1, sympy.Abs),
    "sign": (1, sympy.sign), "floor": (1, sympy.floor), "ceil": (1, sympy.ceiling),
    "mod": (2, _mod), "rem": (2, _rem), "div": (2, _div),
}


# The built-in functions and operators of Modelica 3.6 (sections 3.7, 10.3, 16.5, 17): the
# names an evaluator may dispatch on as Modelica. A name the evaluator dispatches on that is
# not here is a pshev extension (expressions.pshev_only_builtins()), which a bundled model
# must not call (tests/test_bundled_models_are_modelica.py).
MODELICA_BUILTINS = frozenset({
    # 3.7.1 numeric functions and conversion; 3.7.2 event-triggering mathematical functions
    "abs", "sign", "sqrt", "Integer", "String", "div", "mod", "rem", "ceil", "floor", "integer",
    # 3.7.3 elementary mathematical functions
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "exp", "log",
    "log10",
    # 3.7.4 derivative and special purpose operators with function syntax
    "der", "delay", "cardinality", "homotopy", "semiLinear", "inStream", "actualStream",
    "spatialDistribution", "getInstanceName",
    # 3.7.5 event-related operators with function syntax
    "initial", "terminal", "noEvent", "smooth", "sample", "pre", "edge", "change", "reinit",
    # 8.3.7, 8.3.8 assert and terminate
    "assert", "terminate",
    # 10.3 array functions
    "ndims", "size", "scalar", "vector", "matrix", "identity", "diagonal", "zeros", "ones",
    "fill", "linspace", "min", "max", "sum", "product", "transpose", "outerProduct",
    "symmetric", "cross", "skew", "cat", "array",
    # 16.5 clocks and clocked expressions
    "Clock", "hold", "previous", "subSample", "superSample", "shiftSample", "backSample",
    "noClock", "interval", "firstTick",
    # 17 state machines
    "transition", "initialState", "activeState", "ticksInState", "timeInState",
})


def apply_math(name: str, args: list, span):
    arity, f = MATH[name]
    if len(args) != arity:
        raise TypeMismatchError(f"'{name}' takes {arity} argument{'s' * (arity != 1)}, "
                                f"{len(args)} given", span)
    if any(isinstance(a, str) for a in args):
        raise TypeMismatchError(f"'{name}' needs a number, not a String", span)
    if any(isinstance(a, np.ndarray) for a in args):
        return np.vectorize(f, otypes=[object])(*args)
    return f(*args)


# ---------------------------------------------------------------------- table interpolation
def interpolate(xs, ys, xi, span):
    """`interpolate(x, y, xi)`: 1-D linear table interpolation (friction curves, maps).

    As Modelica.Math.Vectors.interpolate(x, y, xi) (without its iLast argument): `x` strictly
    increasing, `y` of the same length; between the points linear, outside the first or last
    segment linear extrapolation; a table of one point is constant. `interpolate(table, xi)`
    takes a two-column matrix [x, y] (as `mu_pos`). The result is a sympy Piecewise whose
    segment tests are plain relations: like relations inside a function they generate no
    events (the curve is continuous), and the code generator differentiates and prints it
    as any other if-expression.
    """
    xs, ys = _table_column(xs, span), _table_column(ys, span)
    if len(xs) != len(ys) or not len(xs):
        raise TypeMismatchError(f"'interpolate' needs x and y of the same, non-zero length "
                                f"(got {len(xs)} and {len(ys)})", span)
    if isinstance(xi, (str, np.ndarray)):
        raise TypeMismatchError("'interpolate' needs a scalar number as its last argument", span)
    _check_increasing(xs, span)
    if len(xs) == 1:
        return ys[0]
    pieces = []
    for k in range(len(xs) - 1):
        x0, x1, y0, y1 = xs[k], xs[k + 1], ys[k], ys[k + 1]
        line = y0 + (y1 - y0) * (xi - x0) / (x1 - x0)
        last = k == len(xs) - 2
        pieces.append((line, sympy.true if last else sympy.Lt(xi, x1)))
    return sympy.Piecewise(*pieces)


def table_interpolate(table, xi, span):
    """`interpolate(table, xi)` with table = [x1, y1; x2, y2; ...]."""
    if not isinstance(table, np.ndarray) or table.ndim != 2 or table.shape[1] != 2:
        raise TypeMismatchError("'interpolate(table, xi)' needs a matrix with two columns "
                                "[x, y]", span)
    return interpolate(table[:, 0], table[:, 1], xi, span)


def _table_column(v, span):
    if not isinstance(v, np.ndarray) or v.ndim != 1:
        raise TypeMismatchError("'interpolate' needs vectors x and y (or a two-column table)",
                                span)
    return list(v)


def _check_increasing(xs, span):
    for a, b in zip(xs, xs[1:]):
        d = sympy.sympify(b - a)
        if d.is_number and not d > 0:
            raise TypeMismatchError("'interpolate' needs strictly increasing x values "
                                    f"(found {a} followed by {b})", span)
