"""The instance tree: components created from classes with their merged modifications.

`Node` is one instance: a model/connector/record instance (with `scope`), a scalar of a
built-in type (with `builtin`), or an array of either (with `elements`). Children are created
on demand, so a structural parameter can be evaluated while the tree is still being built.
`contents()` collects a class's components, equations and algorithms through `extends`.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from pshev_dsl import ast
from pshev_dsl.diagnostics import LimitError, ModifierError, NameLookupError, TypeMismatchError

from .modification import EMPTY, Binding, Mod, element_of, from_ast, merge
from .redeclare import (base_variant, check_class_redeclarations, check_constrained,
                        constraint_mod, redeclared_component)
from .scope import BUILTIN_TYPES, Scope, resolve_class

BUILTIN_ATTRIBUTES = {
    "Real": {"start", "fixed", "nominal", "min", "max", "unit", "quantity", "displayUnit",
             "stateSelect", "unbounded"},
    "Integer": {"start", "fixed", "min", "max", "quantity"},
    "Boolean": {"start", "fixed", "quantity"},
    "String": {"start", "quantity"},
    "Clock": set(),  # a clock variable: its binding is its value (clockops)
    "ExternalObject": set(),  # its binding is its constructor call (flatten/external.py)
}


@dataclass(frozen=True)
class Env:
    """Where an expression is evaluated: component names in `node`, class names in `lex`."""

    node: "Node"
    lex: Scope
    loop: tuple = ()  # ((name, value), ...)
    locals: Optional[dict] = None  # function and algorithm locals: name -> value

    def with_loop(self, name: str, value) -> "Env":
        return replace(self, loop=((name, value),) + self.loop)

    def loop_value(self, name: str):
        for n, v in self.loop:
            if n == name:
                return v
        return None


@dataclass(frozen=True)
class Contents:
    """A class's elements through extends. Each component comes with the extends
    modifications that apply to it, outermost first: ((ast.Modification-like Mod builder), ...)."""

    components: tuple  # ((ast.Component, lex Scope, ((ast.ElementModification, lex), ...)), ...)
    equations: tuple  # ((eq, lex), ...)
    initial_equations: tuple
    algorithms: tuple  # ((ast.Algorithm, lex), ...)


_CONTENTS: dict = {}


MAX_EXTENDS_DEPTH = 100  # a class, its base, the base's base, ...: deeper is a LimitError
MAX_INSTANCE_DEPTH = 100  # components inside components


def contents(scope: Scope, depth: int = 0) -> Contents:
    """Components, equations and algorithms of a class, inherited ones included."""
    key = id(scope)
    hit = _CONTENTS.get(key)
    if hit is not None and hit[0] is scope:
        return hit[1]
    comps, eqs, ieqs, algs = [], [], [], []
    for el in scope.cls.elements:
        if isinstance(el, ast.Extends) and el.name.dotted not in BUILTIN_TYPES:
            _inherit(scope, el, (comps, eqs, ieqs, algs), depth + 1)
        elif isinstance(el, ast.Component) and el.prefixes.redeclare:
            _redeclare_inherited(scope, el, comps)
        elif isinstance(el, ast.Component):
            comps.append((el, scope, ()))
    check_class_redeclarations(scope)
    eqs.extend((e, scope) for e in scope.cls.equations)
    ieqs.extend((e, scope) for e in scope.cls.initial_equations)
    algs.extend((a, scope) for a in scope.cls.algorithms)
    _check_unique_components(scope, comps)
    result = Contents(tuple(comps), tuple(eqs), tuple(ieqs), tuple(algs))
    _CONTENTS[key] = (scope, result)
    return result


def _check_unique_components(scope: Scope, comps) -> None:
    """A name declared in a class and inherited too (or inherited twice) is an error."""
    first: dict = {}
    for comp, lex, _ in comps:
        if comp.name in first:
            where = first[comp.name]
            origin = f"in '{where[1].qualname}'" + (f" (line {where[0].span.line})"
                                                    if where[0].span else "")
            raise NameLookupError(f"'{comp.name}' is declared twice in '{scope.qualname}': here "
                                  f"and {origin}", comp.span or scope.cls.span)
        first[comp.name] = (comp, lex)


def _redeclare_inherited(scope: Scope, el: ast.Component, comps: list) -> None:
    """`redeclare T name(...)` as an element: it redeclares the inherited element `name`, as
    `extends Base(redeclare T name(...))` would."""
    for k, (comp, lex, mods) in enumerate(comps):
        if comp.name == el.name:
            arg = ast.Redeclaration(el, final=el.prefixes.final, span=el.span)
            comps[k] = (comp, lex, ((arg, scope),) + mods)
            return
    raise ModifierError(f"'redeclare {el.name}': '{scope.qualname}' inherits no element "
                        f"'{el.name}' to redeclare", el.span)


def _inherit(scope: Scope, ext: ast.Extends, into: tuple, depth: int) -> None:
    comps, eqs, ieqs, algs = into
    if depth > MAX_EXTENDS_DEPTH:
        raise LimitError(f"classes extend each other more than {MAX_EXTENDS_DEPTH} deep; "
                         f"pshev supports at most {MAX_EXTENDS_DEPTH} levels", ext.span)
    base = resolve_class(scope, ext.name)
    if base.kind == "package" and scope.kind != "package":
        raise NameLookupError(f"cannot extend package '{base.qualname}' in a {scope.kind}", ext.span)
    base = base_variant(scope, base, ext)
    inner = contents(base, depth)
    args = [a for a in (ext.modification.arguments if ext.modification else ())
            if isinstance(a, ast.ElementModification) or a.component is not None]
    names = {c.name for c, _, _ in inner.components}
    for a in args:
        if _head(a) not in names:
            raise ModifierError(f"'{base.qualname}' has no element '{_head(a)}' "
                                f"to {'redeclare' if _is_redeclaration(a) else 'modify'}",
                                a.span)
    for comp, lex, mods in inner.components:
        mine = tuple((a, scope) for a in args if _head(a) == comp.name)
        comps.append((comp, lex, mine + mods))
    eqs.extend(inner.equations)
    ieqs.extend(inner.initial_equations)
    algs.extend(inner.algorithms)


@dataclass(eq=False)
class Node:
    path: str
    parent: Optional["Node"]
    scope: Optional[Scope] = None  # class of a structured instance
    builtin: Optional[str] = None  # Real | Integer | Boolean | String
    mod: Mod = EMPTY
    prefixes: ast.Prefixes = ast.Prefixes()
    decl: Optional[ast.Component] = None
    elements: Optional[np.ndarray] = None  # array of Nodes for a component array
    ctx: object = None
    symbol: object = None  # the sympy Symbol of a scalar built-in instance
    connector: bool = False  # an instance of a connector class (structured or short)
    enum: Optional[str] = None  # the enumeration type of an enumeration-valued instance
    _children: dict = field(default_factory=dict)
    _removed: set = field(default_factory=set)
    _outer: set = field(default_factory=set)  # names of `outer` elements (the inner's nodes)

    @property
    def is_array(self) -> bool:
        return self.elements is not None

    def child(self, name: str) -> Optional["Node"]:
        """The component `name` of this instance (created on first use), None if absent."""
        if name in self._children:
            return self._children[name]
        if name in self._removed or self.scope is None:
            return None
        for comp, lex, ext_mods in contents(self.scope).components:
            if comp.name == name:
                return self._make_child(comp, lex, ext_mods)
        return None

    def is_removed(self, name: str) -> bool:
        self.child(name)
        return name in self._removed

    def all_children(self) -> list:
        out = []
        if self.scope is None:
            return out
        for comp, _, _ in contents(self.scope).components:
            c = self.child(comp.name)
            if c is not None and comp.name not in self._outer:  # an outer one lives elsewhere
                out.append(c)
        return out

    def _make_child(self, comp: ast.Component, lex: Scope, ext_mods: tuple) -> Optional["Node"]:
        if comp.prefixes.outer:
            return self._outer_child(comp, lex, ext_mods)
        env = Env(self, lex)
        if comp.condition is not None and not self.ctx.structural_bool(comp.condition, env):
            self._removed.add(comp.name)
            return None
        mod = self.mod.subs.get(comp.name, EMPTY)
        if self.mod.value is not None and mod.value is None:
            mod = replace(mod, value=_field_of(self.mod.value, comp.name, self.path))
        for arg, ext_lex in ext_mods:
            m = from_ast(ast.Modification((arg,)), Env(self, ext_lex))
            mod = merge(mod, m.subs[_head(arg)], name=comp.name)
        cc_mod = constraint_mod(comp, env)
        if mod.redeclare is not None:  # the original declaration's modifiers give way
            comp, lex = redeclared_component(comp, lex, mod.redeclare)
        else:
            check_constrained(comp, lex)
            mod = merge(mod, from_ast(comp.modification, env, comp.prefixes.final),
                        name=comp.name)
        mod = merge(mod, cc_mod, name=comp.name)
        path = f"{self.path}.{comp.name}" if self.path else comp.name
        node = self.ctx.new_node(path, self, comp, lex, mod)
        self._children[comp.name] = node
        return node


    def _outer_child(self, comp: ast.Component, lex: Scope, ext_mods: tuple) -> "Node":
        """An `outer` element is the nearest enclosing instance's `inner` element of its name
        (Modelica 5.4): its node, shared, never instantiated again here."""
        if comp.prefixes.inner:
            raise ModifierError(f"'inner outer {comp.name}' is not supported by pshev (declare "
                                "it inner in one model and outer in the others)", comp.span)
        if comp.modification is not None or comp.name in self.mod.subs or ext_mods:
            raise ModifierError(f"the outer element '{comp.name}' cannot be modified; modify "
                                "its inner declaration", comp.span)
        found = inner_of(self, comp, lex)
        self._children[comp.name] = found
        self._outer.add(comp.name)
        return found


def inner_of(node: Node, comp: ast.Component, lex: Scope) -> Node:
    """The inner element that the outer declaration `comp` in instance `node` refers to."""
    anc = node.parent
    while anc is not None:
        found = anc.child(comp.name) if anc.scope is not None else None
        if found is not None and _declared_inner(found):
            _check_inner_type(found, comp, lex, node)
            return found
        anc = anc.parent
    where = node.path or node.scope.qualname
    raise NameLookupError(f"no enclosing instance of '{where}' declares 'inner "
                          f"{comp.type_name.dotted} {comp.name}' for this outer element",
                          comp.span)


def _declared_inner(n: Node) -> bool:
    return n.decl is not None and n.decl.prefixes.inner


def _check_inner_type(found: Node, comp: ast.Component, lex: Scope, node: Node) -> None:
    t = type_chain(lex, comp.type_name, node, node.ctx)
    inner_scope = found.scope if not found.is_array else found.elements.ravel()[0].scope
    inner_builtin = found.builtin if not found.is_array else found.elements.ravel()[0].builtin
    same = t.builtin == inner_builtin if t.builtin is not None else \
        inner_scope is not None and (inner_scope is t.scope or _extends(inner_scope, t.scope))
    if not same:
        shown = inner_scope.qualname if inner_scope is not None else inner_builtin
        raise TypeMismatchError(f"the inner '{found.path}' is of type {shown}, not "
                                f"{comp.type_name.dotted} as the outer '{comp.name}' declares "
                                "(pshev requires the inner's class to be the outer's or to "
                                "extend it)", comp.span)


def _extends(scope: Scope, base: Scope) -> bool:
    return any(b is base or _extends(b, base) for b in scope.bases())


def _head(arg) -> str:
    return arg.name.split(".")[0]


def _is_redeclaration(arg) -> bool:
    return isinstance(arg, ast.Redeclaration)


def _field_of(binding: Binding, name: str, path: str) -> Binding:
    """A record-valued binding `r = other` gives each field `r.f` the binding `other.f`."""
    expr = binding.expr
    if not isinstance(expr, ast.ComponentRef) or binding.index:
        raise ModifierError(f"the binding of '{path}' must name another record instance "
                            "(a record constructor or an array of records is not supported "
                            "here); modify its fields instead", getattr(expr, "span", None))
    field_ref = ast.ComponentRef(expr.parts + (ast.RefPart(name, (), expr.span),), expr.global_,
                                 expr.span)
    return replace(binding, expr=field_ref)


def element_indices(dims: tuple):
    """All 1-based index tuples of an array with these dimensions, row-major."""
    return itertools.product(*(range(1, d + 1) for d in dims))


@dataclass(frozen=True)
class TypeInfo:
    builtin: Optional[str]  # the built-in type at the end of a short-type chain, or None
    scope: Optional[Scope]  # the class of a structured type
    mod: Mod  # modifications accumulated along the chain
    prefixes: ast.Prefixes
    dims: tuple
    connector: bool  # some class in the chain is a connector
    enum: Optional[str] = None  # the enumeration type at the end of the chain, if any


@dataclass(frozen=True)
class _Chain:
    """The classes a type name goes through, independent of any instance (cached)."""

    builtin: Optional[str]
    scope: Optional[Scope]
    steps: tuple  # ((class Scope, ast.Modification or None), ...) outermost first
    prefixes: ast.Prefixes
    dims: tuple  # ((dimension expr, class Scope), ...)
    connector: bool
    enum: Optional[str] = None  # an enumeration type's qualified name


_CHAINS: dict = {}


def type_chain(scope: Scope, ref: ast.ComponentRef, env_node: Node, ctx) -> TypeInfo:
    """Follow short type definitions (`type T = Real(...)`) down to a built-in type."""
    key = (id(scope), ref.dotted, ref.global_)
    hit = _CHAINS.get(key)
    if hit is None or hit[0] is not scope:
        hit = _CHAINS[key] = (scope, _chain(scope, ref))
    chain = hit[1]
    mod = EMPTY
    for cls, modification in chain.steps:
        if modification is not None:
            mod = merge(mod, from_ast(modification, Env(env_node, cls)))
    dims = tuple(ctx.structural_int(d, Env(env_node, cls)) for d, cls in chain.dims)
    return TypeInfo(chain.builtin, chain.scope, mod, chain.prefixes, dims, chain.connector,
                    chain.enum)


def _chain(scope: Scope, ref: ast.ComponentRef) -> _Chain:
    if ref.dotted in BUILTIN_TYPES:
        return _Chain(ref.dotted, None, (), ast.Prefixes(), (), False)
    cls = resolve_class(scope, ref)
    steps, prefixes, dims, connector = [], ast.Prefixes(), [], False
    while True:
        if cls.cls.enumeration is not None:  # values are the ordinals 1..n (an Integer)
            return _Chain("Integer", None, tuple(steps), prefixes, tuple(dims), connector,
                          cls.qualname)
        connector = connector or cls.kind == "connector"
        exts = [e for e in cls.cls.elements if isinstance(e, ast.Extends)]
        comps = [e for e in cls.cls.elements if isinstance(e, ast.Component)]
        if cls.cls.short_prefixes is not None:
            prefixes = _join_prefixes(prefixes, cls.cls.short_prefixes)
        dims.extend((d, cls) for d in cls.cls.short_dims)
        if len(exts) != 1 or comps or cls.cls.equations:
            return _Chain(None, cls, tuple(steps), prefixes, tuple(dims), connector)
        if exts[0].name.dotted in BUILTIN_TYPES:
            steps.append((cls, exts[0].modification))
            return _Chain(exts[0].name.dotted, None, tuple(steps), prefixes, tuple(dims),
                          connector)
        base = resolve_class(cls, exts[0].name)
        if cls.cls.short_prefixes is None and cls.kind != "type":
            return _Chain(None, cls, tuple(steps), prefixes, tuple(dims), connector)
        steps.append((cls, exts[0].modification))
        cls = base


def _join_prefixes(a: ast.Prefixes, b: ast.Prefixes) -> ast.Prefixes:
    return ast.Prefixes(variability=a.variability or b.variability,
                        causality=a.causality or b.causality,
                        flow=a.flow or b.flow, stream=a.stream or b.stream,
                        final=a.final or b.final)


def check_mod_names(node: Node) -> None:
    """Every sub-modification must name an attribute or a component of the instance."""
    if node.builtin is not None:
        allowed = BUILTIN_ATTRIBUTES[node.builtin]
        for k, sub in node.mod.subs.items():
            if k not in allowed:
                raise ModifierError(f"'{k}' is not an attribute of {node.builtin} "
                                    f"(in the modification of '{node.path}')", sub.span)
        return
    if node.scope is None:
        return
    names = {c.name for c, _, _ in contents(node.scope).components}
    for k, sub in node.mod.subs.items():
        if sub.redeclare is not None and sub.redeclare.is_class:
            continue  # checked where the class is redeclared (redeclare.redeclared_classes)
        if k not in names:
            raise ModifierError(f"'{node.scope.qualname}' has no component '{k}' (in the "
                                f"modification of '{node.path}')", sub.span)


def element_mod(mod: Mod, index: tuple) -> Mod:
    return element_of(mod, index)
