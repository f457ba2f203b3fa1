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
