"""Parameter values: defaults and user overrides by name, evaluated in dependency order."""
from __future__ import annotations

import difflib
import math
from typing import Mapping, Optional

from pshev_dsl.diagnostics import UsageError


def resolve_parameters(compiled, params: Optional[Mapping[str, float]] = None) -> list:
    """Values of `compiled.parameter_names`; an override replaces a binding, and every
    parameter bound to it is recomputed from the new value."""
    names = compiled.parameter_names
    index = {n: i for i, n in enumerate(names)}
    given = [None] * len(names)
    for name, value in (params or {}).items():
        if name not in index:
            raise UsageError(_unknown(name, names, compiled))
        if name in compiled.constant_names:
            raise UsageError(f"'{name}' is a constant; only parameters can be changed")
        _refuse_final(compiled, name, value, index[name])
        _refuse_structural(compiled, name, value, index[name])
        try:
            given[index[name]] = float(value)
        except (TypeError, ValueError):
            raise UsageError(f"parameter '{name}' needs a number, not {value!r}") from None
        if not math.isfinite(given[index[name]]):
            raise UsageError(f"parameter '{name}' needs a finite number, not {value!r} "
                             "(Modelica.Constants.inf is 1e60)")
    return [float(v) for v in compiled.parameters(given)]


def _refuse_final(compiled, name: str, value, i: int) -> None:
    """A `final` parameter keeps the value its declaration gives (Modelica 7.2.6: a final
    element cannot be modified; FMI calls it a calculatedParameter): a new value is an error
    that names the declaration (its own value is accepted)."""
    finals = getattr(compiled, "final_names", ())
    if name not in finals:
        return
    try:
        if float(value) == compiled.parameters()[i]:
            return
    except (TypeError, ValueError):
        return  # not a number: refused by the caller with its own message
    where = compiled.final_places[finals.index(name)]
    at = f" (made final at {where})" if where else ""
    raise UsageError(f"parameter '{name}' is final{at}: its value comes from its declaration "
                     "and cannot be set; change the parameters its binding uses")


def _refuse_structural(compiled, name: str, value, i: int) -> None:
    """A new value for a parameter the compiled structure depends on is an error that says
    to compile again (the value it was compiled with is accepted)."""
    evaluated = name in getattr(compiled, "evaluated_names", ())
    if not evaluated and name not in getattr(compiled, "structural_names", ()):
        return
    try:
        same = float(value) == compiled.parameters()[i]
    except (TypeError, ValueError):
        return  # not a number: refused by the caller with its own message
    if same:
        return
    why = ("a zero coefficient of a derivative, such as J = 0 of a massless inertia, or a "
           "parameter it is bound to" if evaluated else
           "the structure depends on it: an array size, the condition of a conditional "
           "component or of an if-equation, annotation(Evaluate = true), or a parameter "
           "one of those is bound to")
    raise UsageError(f"parameter '{name}' was evaluated when the model was compiled ({why}); "
                     f"compile the model again for {name} = {value!r}: the API's simulate "
                     "and linearize, pshev simulate --param and pshev sweep do that")


def knowns(compiled, params: Optional[Mapping[str, float]] = None) -> list:
    """The knowns vector that `bind` takes: parameters, then the discrete values."""
    return resolve_parameters(compiled, params) + [float(v) for v in compiled.discrete_starts]


def _unknown(name: str, names, compiled=None) -> str:
    base = name[:-len(".start")] if name.endswith(".start") else None
    if base is not None and compiled is not None and base in compiled.output_names:
        return (f"'{name}' is the start value of {base}, which the compiled model has built "
                "in: pshev simulate --param and the API's Model.simulate compile the model "
                "again for it")
    close = difflib.get_close_matches(name, names, n=3)
    hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
    return f"the model has no parameter '{name}'{hint}"
