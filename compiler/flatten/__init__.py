"""Instantiation and flattening: a class on the library path to a `FlatModel` (stage 2).

    flatten(library, "Examples.First") -> FlatModel

Steps: resolve the class; build the instance tree (extends, modifiers, arrays, conditional
components); translate equations, algorithms and when-clauses; close the connection sets;
collect every scalar variable with its evaluated attributes; lower the clocked partitions
(Modelica 3.3 clocks) onto when-clauses and samples (clocks.lower_clocks, a stage of its own).
"""
from __future__ import annotations

import dataclasses

import sympy

from pshev_dsl import ast
from pshev_dsl.diagnostics import ModifierError, NameLookupError, TypeMismatchError

from compiler.dae import der_symbol, pre_symbol

from .clocks import lower_clocks
from .connections import connection_equations
from .context import STATE_SELECT, Flattener
from .discrete_events import add_events
from .equations import EquationBuilder, source_text
from .flatmodel import FlatEquation, FlatModel, FlatVar
from .instance import Env, Node, check_mod_names
from .modification import EMPTY, root_modification
from .scope import Registry, top_scope
from .semilinear import apply_rules
from .sharing import share_large_equations
from .zeros import evaluate_zero_coefficients

SIMULATABLE = ("model", "block", "class")


def flatten(library, qualname: str, span=None, modifiers=None, lower=True) -> FlatModel:
    """Instantiate `qualname` and return its flat model. `modifiers` (dotted name -> bool or
    number) modify the model as `M(name = value)` would, so structural parameters take them.
    The synchronous operators (clocks) are lowered onto when-clauses by `lower_clocks`
    (clocks.py); lower=False returns the flat model before that stage."""
    scope = top_scope(Registry(library), qualname, span)
    _check_simulatable(scope, qualname, span)
    ctx = Flattener(scope.library)
    root = Node("", None, scope, None, EMPTY, ast.Prefixes(), None, ctx=ctx)
    root.mod = root_modification(modifiers, Env(root, scope))
    check_mod_names(root)
    structured, scalars = _instantiate(root)
    builder = EquationBuilder(ctx)
    for node in structured:
        if node.scope.kind not in ("connector", "record", "type"):
            builder.node_sections(node)
    flows = [n for n in scalars if n.prefixes.flow]
    equations = builder.equations + connection_equations(builder.connections, flows)
    when_targets = {a[1] for w in builder.whens for _, acts in w.branches for a in acts
                    if a[0] == "assign"}
    variables, binding_eqs = [], []
    for node in scalars:
        if node.builtin == "Clock":
            ctx.clock_value(node, None)  # a clock variable is its binding (clockops)
            continue
        if node.builtin == "ExternalObject":  # its constructor call, used by external calls
            from .external import external_object

            external_object(ctx, node)
            continue
        var, eq = _flat_var(ctx, node, root, when_targets)
        variables.append(var)
        if eq is not None:
            binding_eqs.append(eq)
        if node.prefixes.variability == "parameter" and var.variability != "parameter" \
                and eq is None:
            binding_eqs.append(_free_parameter_equation(node, var))
    delay_vars, delay_eqs = _delay_helpers(ctx)
    flat = FlatModel(qualname, tuple(variables) + delay_vars,
                     tuple(binding_eqs + equations) + delay_eqs,
                     tuple(builder.initial), tuple(builder.whens),
                     tuple(ctx.relations.values()), tuple(ctx.samples.values()),
                     tuple(builder.assertions), ast.experiment_of(scope.cls), scope.cls.span,
                     delays=tuple(d for d, _ in ctx.delays), functions=tuple(ctx.functions),
                     clock_ops=tuple(ctx.clock_ops.values()))
    flat = share_large_equations(evaluate_zero_coefficients(apply_rules(ctx, flat)))
    return _with_events(ctx, lower_clocks(flat)) if lower else flat


def _with_events(ctx, flat: FlatModel) -> FlatModel:
    """The continuous-time discrete equations with their events (discrete_events.py), after
    the clocked partitions have become when-clauses (their relations are evaluated at the
    ticks and need no events)."""
    targets = {a[1] for w in flat.when_clauses for _, acts in w.branches for a in acts
               if a[0] == "assign"}
    before = set(ctx.relations)
    eqs, helpers, whens = add_events(ctx, list(flat.equations), list(flat.variables), targets)
    new = tuple(r for k, r in ctx.relations.items() if k not in before)  # the helpers' own
    return dataclasses.replace(flat, variables=flat.variables + tuple(helpers),
                               equations=tuple(eqs),
                               when_clauses=flat.when_clauses + tuple(whens),
                               relations=flat.relations + new)


def _delay_helpers(ctx):
    """The helper variable `delay#k` of each delay(expr, ...) and its equation
    `delay#k = expr` (the runtime records its history)."""
    variables, equations = [], []
    for d, u in ctx.delays:
        name = d.symbol.name
        variables.append(FlatVar(name=name, symbol=d.symbol, description=f"the expression "
                                 f"delayed by {source_text(d.span)}", span=d.span))
        equations.append(FlatEquation(d.symbol, u, f"{name} = {u}", "", d.span))
    for sym, v, span in ctx.strings:  # String(v) in a message: v is recorded
        variables.append(FlatVar(name=sym.name, symbol=sym, description=f"the value of "
                                 f"{source_text(span)}", span=span))
        equations.append(FlatEquation(sym, v, f"{sym.name} = {v}", "", span))
    return tuple(variables), tuple(equations)


def _after_initialization(ctx, value) -> bool:
    """The binding of a parameter reads a parameter with fixed = false (or one that does):
    it is known after the initialization only, so it becomes an equation."""
    syms = getattr(value, "free_symbols", ())
    return any(s in ctx.initialized or (ctx.node_of.get(s) is not None and
                                        ctx.node_of[s].prefixes.variability == "parameter" and
                                        ctx.free_parameter(ctx.node_of[s])) for s in syms)


def _free_parameter_equation(node, var) -> FlatEquation:
    """der(p) = 0 of a Real parameter with fixed = false (context.free_parameter), p =
    pre(p) of an Integer or Boolean one (a discrete variable that no event changes)."""
    parent = node.parent.path if node.parent else ""
    note = "(parameter with fixed = false: constant after the initialization)"
    if var.variability == "discrete":
        return FlatEquation(var.symbol, pre_symbol(var.symbol),
                            f"{var.name} = pre({var.name}) {note}", parent, var.span)
    return FlatEquation(der_symbol(var.symbol), sympy.Integer(0),
                        f"der({var.name}) = 0 {note}", parent, var.span)


def _check_simulatable(scope, qualname, span):
    if scope.kind not in SIMULATABLE:
        raise NameLookupError(f"'{qualname}' is a {scope.kind}; choose a model or block to "
                              "flatten", span or scope.cls.span)
    if scope.cls.partial:
        raise NameLookupError(f"'{qualname}' is partial and cannot be instantiated",
                              span or scope.cls.span)


def _instantiate(root: Node):
    """Create every instance; return the structured nodes and the scalar variables in order."""
    structured, scalars = [], []

    def visit(node):
        if node.is_array:
            for el in node.elements.ravel():
                visit(el)
        elif node.builtin is not None:
            scalars.append(node)
        else:
            structured.append(node)
            for child in node.all_children():
                visit(child)

    visit(root)
    return structured, scalars


def _flat_var(ctx: Flattener, node: Node, root: Node, when_targets: set):
    variability = ctx.variability(node)
    if variability == "continuous" and node.symbol in when_targets:
        variability = "discrete"
    attrs = {k: _attribute(ctx, node, k) for k in node.mod.subs}
    for name in ("start", "min", "max", "nominal"):
        if attrs.get(name) is not None and node.builtin in ("Integer", "Boolean"):
            sub = node.mod.subs[name]
            ctx.check_fits(node.builtin, attrs[name], getattr(sub.value.expr, "span", None)
                           or _span(node), f"the {name} value of '{node.path}'")
    binding, eq = None, None
    if node.mod.value is not None:
        value = ctx.binding_value(node, node.mod.value)
        if isinstance(value, str) != (node.builtin == "String") or hasattr(value, "shape"):
            raise TypeMismatchError(f"the binding of '{node.path}' does not fit a scalar "
                                    f"{node.builtin}", getattr(node.mod.value.expr, "span", None))
        ctx.check_fits(node.builtin, value, getattr(node.mod.value.expr, "span", None)
                       or _span(node), f"'{node.path}'")
        if variability == "parameter" and _after_initialization(ctx, value):
            # it depends on a parameter with fixed = false
            variability = "continuous" if node.builtin == "Real" else "discrete"
            ctx.initialized.add(node.symbol)
        if variability in ("parameter", "constant"):
            binding = value
        else:
            span = getattr(node.mod.value.expr, "span", None) or _span(node)
            eq = FlatEquation(node.symbol, value,
                              f"{node.path} = {source_text(span)}", node.parent.path
                              if node.parent else "", span)
    elif variability in ("parameter", "constant") and node.builtin != "String":
        if attrs.get("start") is None:
            raise ModifierError(f"parameter '{node.path}' has no value: give it one with a "
                                "binding or a modifier", _span(node))
        binding = attrs["start"]
    return FlatVar(
        name=node.path, symbol=node.symbol, type=node.builtin, variability=variability,
        causality=node.prefixes.causality, flow=node.prefixes.flow,
        start=attrs.get("start"), fixed=_fixed(ctx, node),
        nominal=attrs.get("nominal"), min=attrs.get("min"), max=attrs.get("max"),
        unit=attrs.get("unit") or "", state_select=_state_select(attrs.get("stateSelect"), node),
        binding=binding, structural=node.symbol in ctx.structural or _evaluate(node),
        final=_final_place(node),
        top_input=(node.prefixes.causality == "input" and node.parent is root and eq is None
                   and binding is None),
        description=node.decl.description if node.decl is not None else "",
        span=_span(node)), eq


def _final_place(node) -> str:
    """Where a variable is made final: its `final` declaration, or the `final` modifier that
    reaches it ("file:line:col"; "" when it is not final)."""
    if node.decl is not None and node.decl.prefixes.final:
        span = _span(node)
    elif node.mod.final:
        span = node.mod.span or _span(node)
    else:
        return ""
    return f"{span.file}:{span.line}:{span.col}" if span is not None else "?"


STRUCTURAL_ATTRIBUTES = ("stateSelect", "unit", "quantity", "displayUnit")
NUMERIC_ATTRIBUTES = ("nominal", "min", "max")


def _attribute(ctx, node, name):
    sub = node.mod.subs[name]
    if sub.value is None or name == "fixed":
        return None
    value = ctx.binding_value(node, sub.value)
    if name in STRUCTURAL_ATTRIBUTES:
        return ctx.to_python(value, sub.value.expr)
    if name in NUMERIC_ATTRIBUTES:  # scaling and bounds: values at the parameter defaults
        return ctx.to_python(value, sub.value.expr, structural=False)
    return value


def _evaluate(node) -> bool:
    """A parameter declared with annotation(Evaluate = true): fixed when compiled."""
    ann = node.decl.annotation if node.decl is not None else None
    if ann is None or node.prefixes.variability != "parameter":
        return False
    for arg in ann.arguments:
        value = getattr(getattr(arg, "modification", None), "value", None)
        if getattr(arg, "name", None) == "Evaluate" and isinstance(value, ast.Boolean):
            return value.value
    return False


def _fixed(ctx, node):
    sub = node.mod.subs.get("fixed")
    if sub is None or sub.value is None:
        return None
    v = ctx.to_python(ctx.binding_value(node, sub.value), sub.value.expr)
    if not isinstance(v, bool):
        raise TypeMismatchError(f"'fixed' of '{node.path}' must be a Boolean", sub.span)
    return v


def _state_select(value, node):
    if value is None:
        return "default"
    if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(STATE_SELECT):
        return STATE_SELECT[value - 1]  # StateSelect is an enumeration: its ordinal
    if value not in STATE_SELECT:
        raise TypeMismatchError(f"stateSelect of '{node.path}' must be StateSelect.never, "
                                ".avoid, .default, .prefer or .always", None)
    return value


def _span(node):
    return node.decl.span if node.decl is not None else None


from .declarations import check_declarations  # noqa: E402  (uses this package's modules)

__all__ = ["flatten", "check_declarations", "FlatModel", "FlatVar", "FlatEquation", "Env",
           "sympy"]
