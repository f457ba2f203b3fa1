"""The initial problem's equations (the user's `initial equation`s and `v = start` for fixed
starts) and what the runtime needs to complete it (which states carry a start, their stateSelect).

Alias-eliminated variables appear through their alias: their fixed starts were merged into the
representative (one equation per alias class), and user initial equations are substituted.
"""
from __future__ import annotations

import sympy

from compiler.dae import DAE, DaeEquation
from compiler.structure.alias import AliasResult, substitute
from compiler.structure.system import System


def fixed_start_equation(sym, var, source) -> DaeEquation:
    """`sym - start == 0`; the text names the variable whose fixed start it is."""
    start = sympy.sympify(var.start)
    if source is None or source.name == var.name:
        text = f"{var.name} = {var.start} (fixed start)"
        span = var.span
    else:
        text = f"{source.name} = {source.start} (fixed start, as {var.name} = {start})"
        span = source.span if source.span is not None else var.span
    return DaeEquation(sym - start, text, span)


def initial_equations(dae: DAE, aliases: AliasResult, system: System) -> tuple:
    user = [substitute(eq, aliases.substitution) for eq in dae.initial_equations]
    fixed = [fixed_start_equation(v, system.attributes[v], aliases.fixed_sources.get(v))
             for v in system.variables if system.attributes[v].fixed
             and system.attributes[v].start is not None]
    return tuple(user + fixed)


def start_of(system: System, sym):
    """The start value (number or parameter expression) of a symbol; 0.0 when it has none."""
    var = system.attributes.get(sym)
    return var.start if var is not None and var.start is not None else 0.0


def state_init(system: System, states) -> tuple:
    """Per state: (whether it has an explicit start, its stateSelect). The runtime fills an
    under-determined initial problem with the starts of states, these first."""
    out = []
    for s in states:
        var = system.attributes.get(s)
        out.append((var is not None and var.start is not None,
                    var.state_select if var is not None else "default"))
    return tuple(out)


def start_equations(system: System, states) -> tuple:
    """Candidates that may complete an under-determined initial problem besides the states'
    own starts: `v = start` for each differentiated variable with an explicit start, no
    fixed, that state selection made algebraic (a tool that selected it would use its
    start). Returns (equations, their stateSelect)."""
    chosen = set(states)
    eqs, selects = [], []
    for v in system.variables:
        var = system.attributes.get(v)
        if v in chosen or v not in system.derivative or var is None:
            continue
        if var.start is None or var.fixed:
            continue
        text = f"{var.name} = {var.start} (start value)"
        eqs.append(DaeEquation(v - sympy.sympify(var.start), text, var.span))
        selects.append(var.state_select)
    return tuple(eqs), tuple(selects)
