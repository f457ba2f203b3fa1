"""Structural error messages: the span of the first equation involved and notes naming the rest."""
from __future__ import annotations

from typing import Iterable, Mapping

from pshev_dsl.diagnostics import PshevError, StructureError

MAX_NOTES = 200


def describe_equation(eq) -> str:
    text = eq.text or f"0 = {eq.residual}"
    where = f" ({eq.span})" if eq.span is not None else ""
    return f"equation `{text}`{where}"


def describe_variable(sym, attributes: Mapping) -> str:
    var = attributes.get(sym)
    where = f" ({var.span})" if var is not None and var.span is not None else ""
    return f"variable `{sym.name}`{where}"


def names(symbols: Iterable) -> str:
    return ", ".join(f"`{s.name}`" for s in symbols)


def structure_error(message: str, equations=(), variables=(), attributes: Mapping | None = None,
                    cls: type[PshevError] = StructureError) -> PshevError:
    """An error at the first equation involved (else the first variable), noting all of them."""
    attributes = attributes or {}
    equations, variables = list(equations), list(variables)
    span = next((e.span for e in equations if e.span is not None), None)
    if span is None:
        span = next((attributes[v].span for v in variables
                     if v in attributes and attributes[v].span is not None), None)
    notes = [describe_equation(e) for e in equations]
    notes += [describe_variable(v, attributes) for v in variables]
    if len(notes) > MAX_NOTES:
        notes = notes[:MAX_NOTES] + [f"... and {len(notes) - MAX_NOTES} more"]
    return cls(message, span, tuple(notes))
