"""How deep a parsed file may nest: expressions, equations and statements, classes, modifiers.

The compiler walks these trees recursively, and Python compiles the generated code only up to
200 nested parentheses, so a file nested deeper than the limits here is a ParseError at the
first node past the limit, before any later stage sees it.  A chain of left-associative
operators (`a + b + c + ...`, a flat sum for the compiler) is not nesting; `^` is
right-associative, so `a ^ b ^ c` is.  The walk uses its own stack, so it cannot overflow.
"""
from __future__ import annotations

import dataclasses

from . import ast
from .diagnostics import ParseError

MAX_EXPRESSION = 60
MAX_STATEMENT = 100
MAX_CLASS = 100
MAX_MODIFIER = 50

_EXPRESSIONS = (ast.Call, ast.BinaryOp, ast.UnaryOp, ast.IfExpr, ast.ArrayLit, ast.MatrixLit,
                ast.Range, ast.Comprehension, ast.ComponentRef)
_STATEMENTS = (ast.EqIf, ast.EqFor, ast.EqWhen, ast.StIf, ast.StFor, ast.StWhile, ast.StWhen)
_KINDS = ((_EXPRESSIONS, 0, MAX_EXPRESSION, "expressions"),
          (_STATEMENTS, 1, MAX_STATEMENT, "if/for/when/while blocks"),
          ((ast.ClassDef,), 2, MAX_CLASS, "classes"),
          ((ast.ElementModification,), 3, MAX_MODIFIER, "modifiers"))


def check(stored: ast.StoredDefinition) -> None:
    """Raise a ParseError at the first node nested deeper than its limit."""
    stack = [(stored, (0, 0, 0, 0))]
    while stack:
        node, depth = stack.pop()
        for child in _children(node):
            below = _deeper(node, child, depth)
            stack.append((child, below))


def _deeper(parent, child, depth: tuple) -> tuple:
    if isinstance(parent, ast.BinaryOp) and child is parent.left \
            and isinstance(child, ast.BinaryOp) and child.op != "^":
        return depth  # a left-associative chain is flat
    if isinstance(child, ast.ComponentRef) and not child.has_subscripts:
        return depth  # a plain name is a leaf
    for types, i, limit, what in _KINDS:
        if isinstance(child, types):
            if depth[i] + 1 > limit:
                raise ParseError(f"{what} nested more than {limit} deep; pshev supports at "
                                 f"most {limit} levels", child.span)
            return depth[:i] + (depth[i] + 1,) + depth[i + 1:]
    return depth


def _children(node) -> list:
    out: list = []
    for name in _fields(type(node)):
        _collect(getattr(node, name), out)
    return out


def _collect(value, out: list) -> None:
    if type(value) is tuple or type(value) is list:
        for item in value:
            _collect(item, out)
    elif _fields(type(value)):
        out.append(value)


_FIELDS: dict = {}


def _fields(cls) -> tuple:
    """The names of the fields of an AST class that can hold nodes (not its span)."""
    names = _FIELDS.get(cls)
    if names is None:
        names = tuple(f.name for f in dataclasses.fields(cls) if f.name != "span") \
            if dataclasses.is_dataclass(cls) else ()
        _FIELDS[cls] = names
    return names
