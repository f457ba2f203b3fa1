"""Calls of functions with a `derivative` annotation (Modelica 3.6, section 12.7.1), kept as
calls until index reduction has differentiated them, then inlined.

pshev inlines functions when it flattens. Index reduction would then differentiate the
inlined body, and for `position(u, time)` with `derivative(noDerivative = u) =
position_der` (Rotational.Sources.Move) that body is `u[1]`: its derivative needs der(u[1]),
which the annotation says is not needed (der(phi) = position_der(u, time, 1) = u[2]). So the
flattener keeps such a call as `DerivativeCall(entry, n, inputs..., d1..., dn...)`: the
function of level n of an entry (0: f; 1: its derivative function; 2: that one's
`derivative(order = 2)` function, ...), applied to f's flattened inputs and the n groups of
derivatives of the inputs that have them (the Real inputs not named in noDerivative or
zeroDerivative). The entry holds each level's inlined body over placeholder symbols.
Index reduction (compiler/structure/pantelides.py) differentiates a call of level n into
the call of level n+1 with one group more, the time derivative of its last group (of
the differentiated inputs for n = 0), or, past the last level, the body of level n
differentiated as any expression. After index reduction every call becomes its body
(`inline`), so no later stage sees one.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import sympy


@dataclass(frozen=True)
class Entry:
    """One annotated call site: `levels[n]` = (placeholders of level n's inputs in order,
    the inlined body over them); `n_inputs` flattened inputs, `n_diff` of them with
    derivatives (the first n_diff placeholders of each derivative group)."""

    name: str
    levels: tuple
    n_inputs: int
    differentiated: tuple  # indices into the flattened inputs that have derivatives


ENTRIES: list = []  # the entries made in this process (a compiled model holds no kept call)


class DerivativeCall(sympy.Function):
    """args: (entry number, level, flattened inputs, derivative groups...)."""

    is_real = True

    @classmethod
    def eval(cls, *args):
        return None

    def _sympystr(self, printer):
        entry = ENTRIES[int(self.args[0])]
        level = int(self.args[1])
        args = ", ".join(printer.doprint(a) for a in self.args[2:])
        return f"{entry.name}{'_der' * level}({args})"


def register(name: str, levels: list, n_inputs: int, differentiated: tuple) -> int:
    ENTRIES.append(Entry(name, tuple(levels), n_inputs, tuple(differentiated)))
    return len(ENTRIES) - 1


def body(call: DerivativeCall) -> sympy.Expr:
    """The inlined body of the call's level over its arguments."""
    entry = ENTRIES[int(call.args[0])]
    placeholders, expr = entry.levels[int(call.args[1])]
    return expr.xreplace(dict(zip(placeholders, call.args[2:])))


def time_derivative(call: DerivativeCall, total) -> sympy.Expr:
    """d/dt of the call; `total(expr)` is the time derivative of an ordinary expression."""
    entry, level = ENTRIES[int(call.args[0])], int(call.args[1])
    if level + 1 >= len(entry.levels):
        return total(body(call))
    args = call.args[2:]
    if level == 0:
        last = [args[i] for i in entry.differentiated]
    else:
        last = list(args[len(args) - len(entry.differentiated):])
    return DerivativeCall(call.args[0], sympy.Integer(level + 1), *args,
                          *[total(a) for a in last])


def inline(expr):
    """expr with every DerivativeCall replaced by its body (innermost first)."""
    if not isinstance(expr, sympy.Basic) or not expr.has(DerivativeCall):
        return expr
    return expr.replace(lambda e: isinstance(e, DerivativeCall), lambda e: inline(body(e)))


def _equations(eqs) -> tuple:
    return tuple(dataclasses.replace(e, residual=inline(e.residual)) for e in eqs)


def inline_system(system):
    """A structure System (compiler/structure/system.py) with its calls inlined."""
    from compiler.structure.system import incidence_of

    unknowns = set().union(*system.incidence) if system.incidence else set()
    unknowns |= set(system.variables) | set(system.derivative.values())
    eqs = _equations(system.equations)
    return dataclasses.replace(system, equations=eqs,
                               incidence=tuple(incidence_of(e.residual, unknowns) for e in eqs))


def inline_dae(dae):
    """The DAE with its calls inlined everywhere (after index reduction: what the later
    stages see: equations, relations, discrete equations, when-clauses, ...)."""
    return _deep(dae)


def _deep(obj):
    if isinstance(obj, sympy.Basic):
        return inline(obj)
    if isinstance(obj, tuple):
        return tuple(_deep(x) for x in obj)
    if isinstance(obj, list):
        return [_deep(x) for x in obj]
    if isinstance(obj, dict):
        return {k: _deep(v) for k, v in obj.items()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        changes = {f.name: _deep(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                   if f.init}
        return dataclasses.replace(obj, **changes)
    return obj


def inline_aliases(result):
    """An AliasResult (compiler/structure/alias.py) with its calls inlined."""
    return dataclasses.replace(
        result, system=inline_system(result.system),
        aliases=tuple((s, inline(e)) for s, e in result.aliases),
        substitution={k: inline(v) for k, v in result.substitution.items()})
