"""Literal parameter values from a parsed .pshev record, and the ObserverGain record text.

Reads `parameter Real name = <expr>;` declarations (any scalar type: Real, SI.Inertia, ...)
whose value is arithmetic (+ - * / ^, parentheses, sqrt/abs/exp/log) of numbers and of
parameters declared earlier in the same class. Other elements are ignored.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pshev_dsl import ast
from pshev_dsl.diagnostics import Span, UsageError

_FUNCTIONS = {"sqrt": math.sqrt, "abs": abs, "exp": math.exp, "log": math.log}


@dataclass(frozen=True)
class ParameterValue:
    value: float
    span: Span | None


class _NotLiteral(Exception):
    pass


def parameter_classes(stored: ast.StoredDefinition) -> list[tuple[str, ast.ClassDef]]:
    """All classes (nested ones as 'Outer.Inner') that declare at least one parameter."""
    found: list[tuple[str, ast.ClassDef]] = []

    def walk(cls: ast.ClassDef, prefix: str) -> None:
        name = prefix + cls.name
        if any(_is_parameter(e) for e in cls.elements):
            found.append((name, cls))
        for e in cls.elements:
            if isinstance(e, ast.ClassDef):
                walk(e, name + ".")

    for cls in stored.classes:
        walk(cls, "")
    return found


def literal_parameters(stored: ast.StoredDefinition,
                       class_name: str | None = None) -> dict[str, ParameterValue]:
    """Evaluate the literal scalar parameters of one class of a parsed file."""
    cls = _pick_class(stored, class_name)
    env: dict[str, ParameterValue] = {}
    for e in cls.elements:
        if not _is_parameter(e) or e.dims or e.modification is None:
            continue
        if e.modification.value is None:
            continue
        try:
            env[e.name] = ParameterValue(_eval(e.modification.value, env), e.span)
        except _NotLiteral:
            continue
    return env


def literal_failures(stored: ast.StoredDefinition, class_name: str | None,
                     wanted) -> list[tuple[str, Span | None]]:
    """Parameters named in `wanted` whose values are not literal arithmetic."""
    cls = _pick_class(stored, class_name)
    values = literal_parameters(stored, class_name)
    return [(e.name, e.span) for e in cls.elements
            if _is_parameter(e) and e.name in wanted and e.name not in values]


def _is_parameter(e) -> bool:
    return isinstance(e, ast.Component) and e.prefixes.variability in ("parameter", "constant")


def _pick_class(stored: ast.StoredDefinition, class_name: str | None) -> ast.ClassDef:
    classes = parameter_classes(stored)
    if class_name is not None:
        for name, cls in classes:
            if name == class_name or name.split(".")[-1] == class_name:
                return cls
        raise UsageError(f"{stored.file}: no class '{class_name}' with parameters",
                         notes=(f"classes with parameters: {', '.join(n for n, _ in classes)}"
                                if classes else "the file declares no parameters",))
    if len(classes) == 1:
        return classes[0][1]
    if not classes:
        raise UsageError(f"{stored.file}: the file declares no parameters")
    raise UsageError(f"{stored.file}: several classes declare parameters; name one",
                     notes=(f"candidates: {', '.join(n for n, _ in classes)}",))


def _eval(e, env: dict[str, ParameterValue]) -> float:
    if isinstance(e, ast.Number):
        return float(e.value)
    if isinstance(e, ast.UnaryOp) and e.op in "+-":
        v = _eval(e.operand, env)
        return -v if e.op == "-" else v
    if isinstance(e, ast.BinaryOp) and e.op in ("+", "-", "*", "/", "^"):
        return _binary(e.op, _eval(e.left, env), _eval(e.right, env))
    if isinstance(e, ast.ComponentRef) and not e.has_subscripts and e.dotted in env:
        return env[e.dotted].value
    if isinstance(e, ast.Call) and e.func.dotted in _FUNCTIONS and len(e.args) == 1 \
            and not e.kwargs:
        try:
            return float(_FUNCTIONS[e.func.dotted](_eval(e.args[0], env)))
        except (ValueError, OverflowError) as exc:
            raise _NotLiteral from exc
    raise _NotLiteral


# ---------------------------------------------------------------- emitting the gain record
def gain_record(fields: list[tuple[str, float, str, str]], description: str,
                within: str | None = "PSHEV", name: str = "ObserverGain",
                comment: str = "") -> str:
    """Modelica text of `record name` with `parameter Real f(unit=u) = v "doc";` lines."""
    lines = [f"within {within};"] if within else []
    if comment:
        lines += [f"// {c}" if c else "//" for c in comment.splitlines()]
    lines.append(f'record {name} "{_escape(description)}"')
    for field, value, unit, doc in fields:
        mod = f'(unit="{unit}")' if unit else ""
        lines.append(f'  parameter Real {field}{mod} = {_number(value)} "{_escape(doc)}";')
    lines.append(f"end {name};")
    return "\n".join(lines) + "\n"


def _binary(op: str, a: float, b: float) -> float:
    try:
        if op == "+":
            v = a + b
        elif op == "-":
            v = a - b
        elif op == "*":
            v = a * b
        elif op == "/":
            v = a / b
        else:
            v = a ** b
    except (OverflowError, ZeroDivisionError) as exc:
        raise _NotLiteral from exc
    if not isinstance(v, float) or not math.isfinite(v):
        raise _NotLiteral
    return v


def _number(v: float) -> str:
    if not math.isfinite(v):
        raise UsageError(f"cannot write the non-finite value {v} into a .pshev record")
    return repr(float(v))


def _escape(s: str) -> str:
    return s.replace("\\", "\\\\").replace('"', '\\"')
