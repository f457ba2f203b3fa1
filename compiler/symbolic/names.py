"""Derivative-order names (`der(der(x))` is x at order 2) and the parsing of request expressions.

A request (target, knowns, --given) names model variables as the user reads them in the flat
model (`vehicle.a`, `der(MG2.tau)`, `der(der(der(ring.phi)))`). `parse_request_expression`
turns such text into a sympy expression over the DAE's symbols: names are resolved exactly, or
by a unique dotted suffix (`ring.phi` for `stage.ring.phi`); `der(...)` of an expression is its
time derivative.
"""
from __future__ import annotations

import difflib
import re
from functools import lru_cache
from typing import Callable, Mapping, Optional

import sympy

from pshev_dsl.diagnostics import NameLookupError, UsageError

TIME_NAME = "time"


@lru_cache(maxsize=None)
def split_order(name: str) -> tuple[str, int]:
    """('x', 2) for 'der(der(x))'."""
    order = 0
    while name.startswith("der(") and name.endswith(")"):
        name = name[4:-1]
        order += 1
    return name, order


def base_of(sym: sympy.Symbol) -> str:
    return split_order(sym.name)[0]


def order_of(sym: sympy.Symbol) -> int:
    return split_order(sym.name)[1]


@lru_cache(maxsize=None)
def symbol_at(base: str, order: int) -> sympy.Symbol:
    """The symbol of `base` differentiated `order` times."""
    return sympy.Symbol("der(" * order + base + ")" * order)


def shifted(sym: sympy.Symbol, by: int = 1) -> sympy.Symbol:
    base, order = split_order(sym.name)
    return symbol_at(base, order + by)


# ------------------------------------------------------------------ request parsing
_TOKEN = re.compile(r"""
    (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_]\w*(?:\[[^\]]*\])?(?:\.[A-Za-z_]\w*(?:\[[^\]]*\])?)*)
  | (?P<other>\S)
  | (?P<space>\s+)
""", re.VERBOSE)

_FUNCTIONS = {"der", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh",
              "tanh", "exp", "log", "sqrt", "abs", "sign", "min", "max"}
_SYMPY_FUNCTION = {"abs": "Abs", "min": "Min", "max": "Max"}


class NameResolver:
    """Resolves a user-written name to a DAE variable name (exact, else unique suffix)."""

    def __init__(self, names: Mapping[str, str]):
        self.kinds = dict(names)  # name -> kind

    def resolve(self, name: str, what: str) -> Optional[str]:
        if name in self.kinds:
            return name
        tail = "." + name
        hits = sorted(n for n in self.kinds if n.endswith(tail))
        if len(hits) == 1:
            return hits[0]
        if hits:
            raise UsageError(f"{what}: the name '{name}' is ambiguous; it may mean "
                             f"{', '.join(hits[:8])}{' ...' if len(hits) > 8 else ''}")
        return None

    def unknown(self, name: str, what: str) -> NameLookupError:
        close = difflib.get_close_matches(name, list(self.kinds), n=4, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        return NameLookupError(f"{what}: the model has no variable or parameter '{name}'{hint}")


def parse_request_expression(text: str, resolver: NameResolver, what: str,
                             derivative: Callable[[sympy.Expr], sympy.Expr],
                             free_names: bool = False) -> sympy.Expr:
    """`text` as a sympy expression over the model's symbols.

    `derivative(e)` is the time derivative used for `der(...)`. With `free_names`, names the
    model does not have become plain symbols (for `--given TARGET=j_set`); else they are errors.
    """
    pieces, table = [], {}
    tokens = [m for m in _TOKEN.finditer(text)]
    for k, m in enumerate(tokens):
        kind, value = m.lastgroup, m.group()
        if kind == "name":
            nxt = next((t.group() for t in tokens[k + 1:] if t.lastgroup != "space"), "")
            if nxt == "(" and value in _FUNCTIONS:
                pieces.append(_SYMPY_FUNCTION.get(value, value))
                continue
            if nxt == "(":
                raise UsageError(f"{what}: unknown function '{value}' in '{text}'")
            pieces.append(_placeholder(value, resolver, what, table, free_names))
        elif kind != "space":
            pieces.append(value)
    source = " ".join(pieces)
    local = {p: s for p, s in table.items()}
    local["der"] = sympy.Function("der")
    try:
        expr = sympy.sympify(source, locals=local, convert_xor=True)
    except (sympy.SympifyError, SyntaxError, TypeError) as err:
        raise UsageError(f"{what}: cannot read the expression '{text}' ({err})") from None
    return _apply_der(expr, derivative, what, text)


def _placeholder(name, resolver, what, table, free_names) -> str:
    if name == TIME_NAME:
        key = "_t_"
        table[key] = sympy.Symbol(TIME_NAME)
        return key
    resolved = resolver.resolve(name, what)
    if resolved is None:
        if not free_names:
            raise resolver.unknown(name, what)
        resolved = name
    key = f"_v{len(table)}_"
    table[key] = sympy.Symbol(resolved)
    return key


def _apply_der(expr, derivative, what, text):
    der = sympy.Function("der")
    calls = sorted(expr.atoms(sympy.core.function.AppliedUndef),
                   key=lambda e: sympy.count_ops(e))
    if not calls:
        return expr
    for call in calls:
        if call.func != der:
            raise UsageError(f"{what}: unknown function '{call.func}' in '{text}'")
        if len(call.args) != 1:
            raise UsageError(f"{what}: der() takes one argument in '{text}'")
    replace = {}
    for call in calls:
        inner = call.args[0].xreplace(replace)
        replace[call] = derivative(inner)
    return expr.xreplace(replace)
