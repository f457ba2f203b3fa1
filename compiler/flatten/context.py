"""The flattening context: symbol table, name references, structural evaluation, events.

`Flattener` owns what is shared while one model is instantiated: one sympy symbol per scalar
variable, the nodes behind them, the values of structural parameters, and the relation and
sample symbols that the runtime turns into events.
"""
from __future__ import annotations

import numpy as np
import sympy

from pshev_dsl import ast
from pshev_dsl.diagnostics import (ArraySizeError, LimitError, ModifierError, NameLookupError,
                                   PshevError, StructureError, TypeMismatchError)

from compiler.dae import DELAY, TIME, Delay, Relation, Sample

from .expressions import Evaluator, check_array_size, is_array, to_sympy_number
from .instance import MAX_INSTANCE_DEPTH, Env, Node, check_mod_names, contents, element_indices, type_chain
from .modification import EMPTY, element_of, merge
from .redeclare import redeclared_classes
from .scope import Scope, _lookup_first, enumeration_of, resolve_class

_REAL_FUNCTIONS = frozenset("sin cos tan asin acos atan atan2 sinh cosh tanh exp log sqrt "
                            "Abs".split())
STATE_SELECT = ("never", "avoid", "default", "prefer", "always")


class Flattener:
    def __init__(self, registry):
        self.registry = registry
        self.evaluator = Evaluator(self)
        self.var_nodes: list = []  # scalar built-in nodes in declaration order
        self.node_of: dict = {}  # Symbol -> Node
        self._free: dict = {}  # id(Node) -> (a parameter with fixed = false, the Node)
        self.initialized: set = set()  # parameters bound to those: equations (flatten)
        self.structural: set = set()  # parameter symbols whose value the structure depends on
        self._param_values: dict = {}
        self._param_reads: dict = {}  # parameter Symbol -> the parameters its binding reads
        self._evaluating: set = set()
        self.relations: dict = {}  # relational -> Relation
        self.samples: dict = {}  # (start, interval) -> Sample
        self.clock_ops: dict = {}  # (kind, argument, clock, factor) -> clockops.ClockOp
        self.delays: list = []  # (compiler.dae.Delay, its expression)
        self.functions: list = []  # (name, Python source, outputs), pyfunction.translate
        self.strings: list = []  # (helper Symbol, expression, span) of String(x) at run time
        self.floor_helpers: list = []  # floor#k of discrete_events.py
        self._packages: dict = {}
        self.inlining: list = []  # the function scopes being inlined, outermost first

    # ------------------------------------------------------------------ nodes
    def new_node(self, path: str, parent: Node, comp: ast.Component, lex: Scope, mod) -> Node:
        env = Env(parent, lex)
        t = type_chain(lex, comp.type_name, parent, self)
        builtin, cls, tmod, tprefixes, tdims = t.builtin, t.scope, t.mod, t.prefixes, t.dims
        cls = _with_redeclared_classes(cls, mod, tmod)
        if cls is not None and cls.cls.partial:
            raise NameLookupError(f"cannot instantiate partial class '{cls.qualname}' as "
                                  f"component '{comp.name}'; use a class that extends it",
                                  comp.span)
        if cls is not None and cls.kind in ("package", "function"):
            raise NameLookupError(f"'{comp.type_name.dotted}' is a {cls.kind}, not a type "
                                  f"for component '{comp.name}'", comp.type_name.span)
        if cls is not None:
            _check_not_inside_itself(parent, cls, path, comp)
        prefixes = _inherit_prefixes(parent.prefixes, comp.prefixes, tprefixes)
        own_dims = tuple(self._dim(d, env, mod, comp, k) for k, d in enumerate(comp.dims))
        check_array_size(own_dims + tdims, comp.span, f"'{comp.name}'")
        node = Node(path, parent, cls, builtin, merge(mod, tmod, name=comp.name), prefixes,
                    comp, ctx=self, connector=t.connector, enum=t.enum)
        if own_dims or tdims:
            node.elements = self._elements(node, mod, tmod, own_dims, tdims)
        else:
            self._register(node)
        return node

    def _elements(self, node: Node, mod, tmod, own_dims: tuple, tdims: tuple) -> np.ndarray:
        """Element instances: the declaration's modifier is split over the elements, the
        type's modifier applies to each element (split only over the type's own dims)."""
        dims = own_dims + tdims
        arr = np.empty(dims, dtype=object)
        for idx in element_indices(dims):
            name = f"{node.path}[{','.join(map(str, idx))}]"
            emod = merge(element_of(mod, idx), element_of(tmod, idx[len(own_dims):])
                         if tdims else tmod, name=name)
            el = Node(name, node.parent, node.scope, node.builtin, emod,
                      node.prefixes, node.decl, ctx=self, connector=node.connector,
                      enum=node.enum)
            self._register(el)
            arr[tuple(i - 1 for i in idx)] = el
        return arr

    def _register(self, node: Node) -> None:
        check_mod_names(node)
        if node.builtin is not None:
            sym = sympy.Symbol(node.path)
            node.symbol = sym
            self.node_of[sym] = node
            self.var_nodes.append(node)

    def _dim(self, d, env: Env, mod, comp: ast.Component, k: int = 0) -> int:
        """The size of dimension k of `comp`: given, or (for ':') taken from the binding."""
        if isinstance(d, ast.Colon):
            if mod.value is None:
                raise ArraySizeError(f"the size of '{comp.name}' is ':' but it has no binding "
                                     "to take it from", comp.span)
            v = self.evaluator.ev(mod.value.expr, mod.value.env)
            if not is_array(v) or v.ndim <= k:
                raise ArraySizeError(f"'{comp.name}' has {len(comp.dims)} dimensions but its "
                                     f"binding has {v.ndim if is_array(v) else 0}", comp.span)
            return v.shape[k]
        n = self.structural_int(d, env)
        if n < 0:
            raise ArraySizeError(f"negative array size {n} for '{comp.name}'", comp.span)
        return n

    # ------------------------------------------------------------------ kinds
    def type_of(self, v) -> str | None:
        """'Boolean', 'Integer' or 'Real' when the flat value `v` is plainly of that type (a
        literal, a variable, a logical expression), None when it is not plain."""
        if v in (sympy.true, sympy.false) or isinstance(v, (sympy.logic.boolalg.BooleanFunction,
                                                             sympy.core.relational.Relational)):
            return "Boolean"
        if isinstance(v, sympy.Symbol):
            node = self.node_of.get(v)
            return node.builtin if node is not None else None
        if isinstance(v, sympy.Number):
            return "Integer" if v.is_Integer else "Real"
        return None

    def infer_type(self, v) -> str | None:
        """The type of a flat value as Modelica's rules give it (section 6.7: `/` and a
        Real operand make a Real; Integer operands under + - * and an Integer power stay
        Integer; relations and logic are Boolean); None where pshev does not know it."""
        plain = self.type_of(v)
        if plain is not None:
            return plain
        if v is TIME or isinstance(v, sympy.Symbol):
            return "Real" if v is TIME or v.name.startswith("der(") else None
        if isinstance(v, (sympy.floor, sympy.ceiling)):
            return "Integer"  # integer(x), and floor/ceil as pshev flattens div/mod
        if isinstance(v, (sympy.Add, sympy.Mul)):
            kinds = [self.infer_type(a) for a in v.args]
            if "Real" in kinds:
                return "Real"
            return "Integer" if all(k == "Integer" for k in kinds) else None
        if isinstance(v, sympy.Pow):
            base, exp = (self.infer_type(a) for a in v.args)
            if "Real" in (base, exp) or (exp == "Integer" and v.args[1].is_negative):
                return "Real"
            return None
        if isinstance(v, sympy.Piecewise):
            kinds = {self.infer_type(p.expr) for p in v.args}
            return "Real" if "Real" in kinds else kinds.pop() if len(kinds) == 1 else None
        if isinstance(v, sympy.Function) and type(v).__name__ in _REAL_FUNCTIONS:
            return "Real"
        return None

    def check_fits(self, declared: str | None, v, span, what: str, infer: bool = True) -> None:
        """A TypeMismatchError if the value `v` cannot be given to a `declared` variable:
        a Real where an Integer is declared (1.7, a Real parameter, x/2), a number where a
        Boolean is (1.5, time), a Boolean where a number is. `infer`: derive the type of an
        expression (bindings); else only plain values count (an equation `der(x) = n` is
        not an assignment: its sides only have to be compatible)."""
        given = self.infer_type(v) if infer else self.type_of(v)
        if declared not in ("Real", "Integer", "Boolean") or given is None or \
                given == declared or (declared == "Real" and given == "Integer"):
            return
        if declared == "Integer" and isinstance(v, sympy.Number) and float(v).is_integer():
            return  # 2.0 for an Integer: the same number
        if not infer and declared == "Integer" and given == "Real" and \
                not isinstance(v, sympy.Number):
            return  # an equation n = x: compatible sides
        shown = "" if not isinstance(v, sympy.Number) else \
            f" ({int(v)})" if v.is_Integer else f" ({float(v)!r})"
        raise TypeMismatchError(f"{what} is {_a(declared)} but is given {_a(given)}{shown}",
                                span)

    def variability(self, node: Node) -> str:
        v = node.prefixes.variability
        if v == "parameter" and self.free_parameter(node):
            # an unknown of the initialization, constant afterwards
            return "continuous" if node.builtin == "Real" else "discrete"
        if v in ("parameter", "constant"):
            return v
        if v == "discrete" or node.builtin in ("Integer", "Boolean", "String"):
            return "discrete"
        return "continuous"

    def free_parameter(self, node: Node) -> bool:
        """A parameter declared with `fixed = false` (Modelica 3.6, 8.6): computed by the
        initial equations, constant afterwards. pshev makes a Real one a variable with
        der(p) = 0 and an Integer or Boolean one a discrete variable with p = pre(p)
        (flatten/__init__.py adds the equation), so the initialization solves for it and
        the integration and the events keep it exactly."""
        hit = self._free.get(id(node))
        if hit is None:
            sub = node.mod.subs.get("fixed")
            hit = False
            if sub is not None and sub.value is not None:
                v = self.to_python(self.binding_value(node, sub.value), sub.value.expr)
                hit = v is False
            if hit and node.builtin not in ("Real", "Integer", "Boolean"):
                raise TypeMismatchError(f"parameter '{node.path}' has fixed = false: pshev "
                                        "computes Real, Integer and Boolean parameters at "
                                        f"initialization, not {node.builtin} ones",
                                        sub.span or node.decl.span)
            if hit and node.mod.value is not None:
                raise TypeMismatchError(f"parameter '{node.path}' has fixed = false and a "
                                        "binding: write the binding as an initial equation",
                                        getattr(node.mod.value.expr, "span", None) or sub.span)
            self._free[id(node)] = (hit, node)
            return hit
        return hit[0]

    def is_parameter(self, sym) -> bool:
        node = self.node_of.get(sym)
        return node is not None and self.variability(node) in ("parameter", "constant")

    def is_continuous(self, sym) -> bool:
        node = self.node_of.get(sym)
        return node is not None and self.variability(node) == "continuous"

    # ------------------------------------------------------------------ references
    def reference(self, ref: ast.ComponentRef, env: Env):
        first = ref.parts[0]
        if not ref.global_:
            if env.locals is not None and first.name in env.locals:
                return self._subscript_value(env.locals[first.name], first.subscripts, env, ref)
            lv = env.loop_value(first.name)
            if lv is not None and len(ref.parts) == 1:
                return self._subscript_value(lv, first.subscripts, env, ref)
            if first.name == "time" and len(ref.parts) == 1:
                return TIME
            node = env.node.child(first.name) if env.node is not None else None
            if node is not None:
                return self._value_of(self.walk(node, ref, env), ref)
            if env.node is not None and env.node.is_removed(first.name):
                raise NameLookupError(f"'{first.name}' is a conditional component that is "
                                      "not present (its condition is false)", ref.span)
        return self._class_constant(ref, env)

    def resolve_nodes(self, ref: ast.ComponentRef, env: Env):
        """The node (or array of nodes) a reference denotes, for connect()."""
        first = ref.parts[0]
        node = env.node.child(first.name)
        if node is None:
            if env.node.is_removed(first.name):
                return None
            raise NameLookupError(f"unknown component '{first.name}' in "
                                  f"'{env.node.scope.qualname}'", ref.span)
        try:
            return self.walk(node, ref, env, in_connect=True)
        except _RemovedInConnect:
            return None  # a conditional component inside: the connect is removed with it

    def _child_or_none(self, n: Node, part, ref):
        """For connect(): a removed conditional sub-component drops the connection."""
        if n.builtin is None and n.child(part.name) is None and n.is_removed(part.name):
            raise _RemovedInConnect()
        return self._child_or_error(n, part, ref)

    def walk(self, node: Node, ref: ast.ComponentRef, env: Env, in_connect: bool = False):
        child = self._child_or_none if in_connect else self._child_or_error
        cur = self._index(node, ref.parts[0], env, ref)
        for part in ref.parts[1:]:
            cur = _map_nodes(lambda n: child(n, part, ref), cur)
            cur = _map_nodes(lambda n: self._index(n, part, env, ref), cur, flatten=True)
        return cur

    def _child_or_error(self, n: Node, part, ref):
        if n.builtin is not None:
            raise NameLookupError(f"'{n.path}' is a {n.builtin} and has no component "
                                  f"'{part.name}'", ref.span)
        c = n.child(part.name)
        if c is None:
            if n.is_removed(part.name):
                raise NameLookupError(f"'{n.path}.{part.name}' is a conditional component that "
                                      "is not present", ref.span)
            raise NameLookupError(f"'{n.path}' ({n.scope.qualname}) has no component "
                                  f"'{part.name}'", ref.span, self._near(n, part.name))
        return c

    def _near(self, n: Node, name: str) -> tuple:
        import difflib
        names = [c.name for c, _, _ in contents(n.scope).components]
        near = difflib.get_close_matches(name, names, 3)
        return (f"did you mean: {', '.join(near)}?",) if near else ()

    def _index(self, n: Node, part, env: Env, ref):
        if not part.subscripts:
            return n.elements if n.is_array else n
        if not n.is_array:
            raise ArraySizeError(f"'{n.path}' is not an array and cannot be subscripted",
                                 ref.span)
        return self._subscript_value(n.elements, part.subscripts, env, ref)

    def _subscript_value(self, value, subscripts, env, ref):
        if not subscripts:
            return value
        if not is_array(value):
            raise ArraySizeError(f"'{ref.dotted}' is not an array and cannot be subscripted",
                                 ref.span)
        if len(subscripts) > value.ndim:
            raise ArraySizeError(f"'{ref.dotted}' has {value.ndim} dimension(s) but "
                                 f"{len(subscripts)} subscripts", ref.span)
        index = tuple(self._one_subscript(s, value.shape[k], env, ref)
                      for k, s in enumerate(subscripts))
        return value[index]

    def _one_subscript(self, s, size: int, env: Env, ref):
        if isinstance(s, ast.Colon):
            return slice(None)
        v = self.structural_value(s, env, end=size)
        if isinstance(v, (list, tuple, np.ndarray)):
            idx = [int(x) for x in np.ravel(v)]
            for i in idx:
                _check_bounds(i, size, ref)
            return [i - 1 for i in idx]
        if isinstance(v, bool) or int(v) != v:
            raise ArraySizeError(f"subscript {v} of '{ref.dotted}' is not an integer", ref.span)
        _check_bounds(int(v), size, ref)
        return int(v) - 1

    def _value_of(self, target, ref):
        if isinstance(target, Node):
            if target.builtin is None:
                raise TypeMismatchError(f"'{target.path}' is a {target.scope.kind} "
                                        f"({target.scope.qualname}), not a value", ref.span)
            if target.builtin == "Clock":
                return self.clock_value(target, ref)
            return target.symbol
        return _map_nodes(lambda n: self._value_of(n, ref), target, values=True)

    def _class_constant(self, ref: ast.ComponentRef, env: Env):
        names = [p.name for p in ref.parts]
        enum = enumeration_of(env.lex, ref) if not any(p.subscripts for p in ref.parts) else None
        if enum is not None:  # the type name of an enumeration: all its values, in order
            return np.array([sympy.Integer(k + 1) for k in range(len(enum.cls.enumeration))],
                            dtype=object)
        imported = self._value_import(names[0], env) if not ref.global_ else None
        if imported is not None:  # `import A.B.c;` makes `c` stand for the constant A.B.c
            parts = tuple(ast.RefPart(n, (), ref.span) for n in imported.split("."))
            ref = ast.ComponentRef(parts + ref.parts[1:], True, ref.span)
            names = [p.name for p in ref.parts]
        for k in range(len(names) - 1, 0, -1):
            head = ast.ComponentRef(ref.parts[:k], ref.global_, ref.span)
            try:
                scope = resolve_class(env.lex, head) if env.lex else None
            except NameLookupError:
                continue
            if scope is None:
                continue
            if scope.cls.enumeration is not None:
                return _literal(scope, ref.parts[k:], ref)
            pkg = self._package_node(scope)
            rest = ast.ComponentRef(ref.parts[k:], False, ref.span)
            node = pkg.child(rest.parts[0].name)
            if node is None:
                raise NameLookupError(f"'{scope.qualname}' has no element '{rest.parts[0].name}'",
                                      ref.span)
            return self._constant_value(self._value_of(self.walk(node, rest, env), ref), ref)
        enclosing = self._enclosing_constant(ref, env)
        if enclosing is not None:
            return enclosing
        raise NameLookupError(f"unknown name '{ref.dotted}'", ref.span,
                              self._near(env.node, names[0]) if env.node and env.node.scope else ())

    def _enclosing_constant(self, ref: ast.ComponentRef, env: Env):
        """A constant of an enclosing class named without its class (Modelica 5.3.1: `cp` in
        a function of the package that declares it), or None."""
        if ref.global_ or env.lex is None:
            return None
        name = ref.parts[0].name
        s = env.lex if env.node is None or env.node.scope is not env.lex else env.lex.parent
        while s is not None:
            if any(c.name == name for c, _, _ in contents(s).components):
                node = self._package_node(s).child(name)
                if node is None or node.prefixes.variability != "constant":
                    return None  # only constants are found outside their instance
                return self._constant_value(self._value_of(self.walk(node, ref, env), ref), ref)
            if s.cls.encapsulated:
                return None
            s = s.parent
        return None

    def _value_import(self, name: str, env: Env):
        """The qualified name an import of an enclosing class gives `name`, if it is not a class."""
        s = env.lex
        while s is not None:
            q = s.imported(name)
            if q is not None:
                return q if self.registry.lookup(q) is None else None
            s = s.parent
        return None

    def _package_node(self, scope: Scope) -> Node:
        node = self._packages.get(scope.qualname)
        if node is not None and node.scope.cls is not scope.cls:
            raise NameLookupError(f"'{scope.qualname}' names two different classes here (a "
                                  "redeclared class with modifiers, used for its constants); "
                                  "pshev needs a class of its own for each: declare it as "
                                  "a package and redeclare to that", scope.cls.span)
        if node is None:
            node = Node(scope.qualname, None, scope, None, EMPTY, ast.Prefixes(), None, ctx=self)
            self._packages[scope.qualname] = node
        return node

    def _constant_value(self, v, ref):
        if is_array(v):
            return np.vectorize(lambda s: self._constant_value(s, ref), otypes=[object])(v)
        node = self.node_of.get(v)
        if node is None or self.variability(node) not in ("parameter", "constant"):
            raise NameLookupError(f"'{ref.dotted}' is not a constant or parameter of a package",
                                  ref.span)
        return to_sympy_number(self.param_value(v, ref.span))

    # ------------------------------------------------------------------ structural values
    def structural_value(self, expr, env: Env, end: int | None = None):
        """Evaluate an expression that must be known at flattening time (Python value)."""
        if end is not None:
            expr = _replace_end(expr, end)
        v = self.evaluator.ev(expr, env)
        return self.to_python(v, expr)

    def structural_int(self, expr, env: Env) -> int:
        v = self.structural_value(expr, env)
        if is_array(v) and isinstance(expr, ast.ComponentRef) and \
                enumeration_of(env.lex, expr) is not None:
            return len(v)  # an array dimension given by an enumeration type
        if isinstance(v, bool) or not float(v).is_integer():
            raise TypeMismatchError(f"expected an Integer here, got {v}", getattr(expr, "span", None))
        return int(v)

    def structural_bool(self, expr, env: Env) -> bool:
        v = self.structural_value(expr, env)
        if not isinstance(v, bool):
            raise TypeMismatchError(f"expected a Boolean here, got {v}", getattr(expr, "span", None))
        return v

    def to_python(self, v, expr=None, structural=True):
        """A Python value of a parameter expression; `structural` marks the parameters used."""
        if isinstance(v, str):
            return v
        if is_array(v):
            return np.vectorize(lambda x: self.to_python(x, expr, structural),
                                otypes=[object])(v)
        syms = list(getattr(v, "free_symbols", ()))
        for s in syms:
            if not self.is_parameter(s):
                raise TypeMismatchError(f"'{s}' is not a parameter: this must be known before "
                                        "simulation (a structural value)", getattr(expr, "span", None))
        if isinstance(v, sympy.Symbol):
            value = self.param_value(v)
            out = value if isinstance(value, str) else _python_scalar(to_sympy_number(value), expr)
        else:
            if syms:
                v = v.subs({s: to_sympy_number(self.param_value(s)) for s in syms})
            out = _python_scalar(v, expr)
        if structural:
            self._mark_structural(syms)
        return out

    def _mark_structural(self, syms) -> None:
        """Mark these parameters structural, and the parameters their bindings read (only
        a value the structure depends on marks them: a min/max or a nominal does not)."""
        todo = list(syms)
        while todo:
            s = todo.pop()
            if s not in self.structural:
                self.structural.add(s)
                todo.extend(self._param_reads.get(s, ()))

    def param_value(self, sym, span=None):
        """The numeric value of a parameter or constant from its binding (or start)."""
        if sym in self._param_values:
            return self._param_values[sym]
        node = self.node_of[sym]
        if sym in self._evaluating:
            raise ModifierError(f"the binding of parameter '{sym}' depends on itself",
                                span or _span(node))
        self._evaluating.add(sym)
        try:
            binding = node.mod.value or (node.mod.subs.get("start") or EMPTY).value
            if binding is None:
                raise ModifierError(f"parameter '{node.path}' has no value", span or _span(node))
            bound = self.binding_value(node, binding)
            self._param_reads[sym] = _symbols_of(bound)
            value = self.to_python(bound, binding.expr, structural=False)
        finally:
            self._evaluating.discard(sym)
        self._param_values[sym] = value
        return value

    def binding_value(self, node: Node, binding):
        v = self.evaluator.ev(binding.expr, binding.env)
        if binding.index:
            if not is_array(v) or v.ndim < len(binding.index):
                raise ArraySizeError(f"the modifier of '{node.path}' must be an array (or use "
                                     "'each')", getattr(binding.expr, "span", None))
            try:
                v = v[tuple(i - 1 for i in binding.index)]
            except IndexError:
                raise ArraySizeError(f"the modifier of '{node.path}' has too few elements",
                                     getattr(binding.expr, "span", None)) from None
        return v

    # ------------------------------------------------------------------ events
    def relation_symbol(self, rel, span):
        hit = self.relations.get(rel)
        if hit is None:
            hit = Relation(sympy.Symbol(f"$rel{len(self.relations) + 1}"), rel, span)
            self.relations[rel] = hit
        return hit.symbol

    def sample_symbol(self, start, interval, span):
        for v, what in ((start, "start"), (interval, "interval")):
            if not all(self.is_parameter(x) for x in getattr(v, "free_symbols", ())):
                raise TypeMismatchError(f"the {what} of sample(start, interval) must be a "
                                        f"parameter expression, not '{v}' (Modelica 3.6, "
                                        "section 16.5.1)", span)
        key = (start, interval)
        hit = self.samples.get(key)
        if hit is None:
            hit = Sample(sympy.Symbol(f"$sample{len(self.samples) + 1}"), start, interval, span)
            self.samples[key] = hit
        return hit.symbol

    def clock_value(self, node: Node, ref):
        """A `Clock c = Clock(...)` variable stands for the clock of its binding."""
        from .clockops import ClockValue

        if node.mod.value is None:
            raise StructureError(f"the clock variable '{node.path}' needs a binding, Clock "
                                 f"{node.decl.name if node.decl else node.path} = Clock(...) "
                                 "(clock connectors and clock equations are not supported)",
                                 _decl_span(node) or ref.span)
        value = self.binding_value(node, node.mod.value)
        if not isinstance(value, ClockValue):
            raise TypeMismatchError(f"the binding of the clock variable '{node.path}' is not a "
                                    "clock", getattr(node.mod.value.expr, "span", ref.span))
        return value

    def clock_op(self, kind, arg, clock, factor, span):
        """The marker symbol of a synchronous operator application (clockops.ClockOp)."""
        from .clockops import ClockOp

        key = (kind, arg, clock, factor)
        hit = self.clock_ops.get(key)
        if hit is None:
            hit = ClockOp(sympy.Symbol(f"$clk{len(self.clock_ops) + 1}"), kind, arg, clock,
                          factor, span)
            self.clock_ops[key] = hit
        return hit.symbol

    def delay_value(self, u, T, Tmax, span):
        """The flat value of delay(u, T, Tmax) (see arraybuiltins.delay)."""
        if all(self.is_parameter(s) for s in getattr(u, "free_symbols", ())) or T == 0:
            return u  # constant in time (or no delay): the value itself
        k = len(self.delays)
        sym = sympy.Symbol(f"delay#{k + 1}")
        constant = all(self.is_parameter(s) for s in getattr(T, "free_symbols", ()))
        self.delays.append((Delay(k, sym, T, Tmax, constant, span), u))
        return DELAY(sympy.Integer(k), TIME, T, Tmax)

    def text(self, v, span) -> str:
        """A String value: a literal, or a String parameter's value; else an error."""
        if isinstance(v, str):
            return v
        node = self.node_of.get(v) if isinstance(v, sympy.Symbol) else None
        if node is not None and node.builtin == "String":
            return str(self.param_value(v, span))
        raise TypeMismatchError(f"a String is needed here, not '{v}' (use String(x) for the "
                                "text of a number)", span)

    def string_placeholder(self, v, opts: dict, span) -> str:
        """String(v) of a run-time value: a helper variable `string#k = v` and the
        placeholder `{string#k|opts}` that compiler/runtime/messages.py formats."""
        sym = sympy.Symbol(f"string#{len(self.strings) + 1}")
        kind = self.type_of(v)
        if v in {r.symbol for r in self.relations.values()}:
            kind = "Boolean"
        if kind == "Boolean":
            v = sympy.Piecewise((sympy.Integer(1), v), (sympy.Integer(0), True))
            opts = dict(opts, boolean=True)
        elif kind == "Integer":
            opts = dict(opts, integer=True)
        self.strings.append((sym, v, span))
        fields = ",".join(f"{k}={opts[k]}" for k in sorted(opts))
        return "{" + sym.name + "|" + fields + "}"

    # ------------------------------------------------------------------ functions
    def is_user_function(self, func: ast.ComponentRef, env: Env) -> bool:
        if env.lex is None:
            return False
        try:
            s = _lookup_first(env.lex, func.parts[0].name, func.global_)
        except PshevError:
            return False
        return s is not None and (len(func.parts) > 1 or s.kind == "function")

    def call_function(self, call: ast.Call, env: Env, args: list, kwargs: dict):
        from .functions import call_user_function
        return call_user_function(self, call, env, args, kwargs)


def _with_redeclared_classes(cls, mod, tmod):
    """The instance's class with the classes that its modifiers redeclare."""
    if cls is None:
        return None
    reps = {k: sub.redeclare for m in (tmod, mod) for k, sub in m.subs.items()
            if sub.redeclare is not None and sub.redeclare.is_class}
    return redeclared_classes(cls, reps) if reps else cls


def _decl_span(node):
    return node.decl.span if node.decl is not None else None


class _RemovedInConnect(Exception):
    """A connect() reaches into a conditional component that is not present."""


def _inherit_prefixes(parent: ast.Prefixes, own: ast.Prefixes, typ: ast.Prefixes) -> ast.Prefixes:
    variability = own.variability or typ.variability
    if parent.variability in ("parameter", "constant") and not variability:
        variability = parent.variability
    return ast.Prefixes(variability=variability,
                        causality=own.causality or typ.causality or parent.causality,
                        flow=own.flow or typ.flow, stream=own.stream or typ.stream,
                        final=own.final, replaceable=own.replaceable)


def _map_nodes(f, cur, flatten=False, values=False):
    if isinstance(cur, np.ndarray):
        out = np.empty(cur.shape, dtype=object)
        parts = [f(n) for n in cur.ravel()]
        if flatten and any(isinstance(p, np.ndarray) for p in parts):
            return np.stack(parts).reshape(cur.shape + parts[0].shape)
        out.ravel()[:] = parts if not values else parts
        return out
    return f(cur)


def _literal(enum: Scope, rest: tuple, ref):
    """The value (ordinal) of the literal `E.rest` of the enumeration `enum`."""
    names = [lit.name for lit in enum.cls.enumeration]
    if len(rest) != 1 or rest[0].subscripts or rest[0].name not in names:
        shown = ".".join(p.name for p in rest)
        raise NameLookupError(f"enumeration '{enum.qualname}' has no literal '{shown}' (its "
                              f"literals: {', '.join(names) or 'none'})", ref.span)
    return sympy.Integer(names.index(rest[0].name) + 1)


def _check_bounds(i: int, size: int, ref) -> None:
    if not 1 <= i <= size:
        raise ArraySizeError(f"subscript {i} of '{ref.dotted}' is out of bounds 1..{size}",
                             ref.span)


def _python_scalar(v, expr):
    if v is sympy.true or v is True:
        return True
    if v is sympy.false or v is False:
        return False
    if isinstance(v, sympy.Integer):
        return int(v)
    if isinstance(v, sympy.Basic) and v.is_number:
        f = float(v)
        return int(f) if isinstance(v, sympy.Rational) and f.is_integer() else f
    if isinstance(v, (int, float, bool)):
        return v
    raise TypeMismatchError(f"cannot evaluate '{v}' at flattening time",
                            getattr(expr, "span", None))


def _replace_end(expr, size: int):
    if isinstance(expr, ast.End):
        return ast.Number(size, expr.span)
    if isinstance(expr, ast.BinaryOp):
        return ast.BinaryOp(expr.op, _replace_end(expr.left, size), _replace_end(expr.right, size),
                            expr.span)
    if isinstance(expr, ast.UnaryOp):
        return ast.UnaryOp(expr.op, _replace_end(expr.operand, size), expr.span)
    if isinstance(expr, ast.Range):
        return ast.Range(*(None if x is None else _replace_end(x, size)
                           for x in (expr.start, expr.step, expr.stop)), expr.span)
    return expr


def _span(node: Node):
    return node.decl.span if node.decl is not None else None


def _check_not_inside_itself(parent: Node, cls, path: str, comp: ast.Component) -> None:
    """A component whose class is that of an instance containing it would nest forever."""
    chain, node = [], parent
    while node is not None:
        chain.append(node)
        if len(chain) > MAX_INSTANCE_DEPTH:
            shown = path if len(path) < 60 else f"{path[:25]}...{path[-25:]}"
            raise LimitError(f"components nested more than {MAX_INSTANCE_DEPTH} deep ('{shown}'); "
                             f"pshev supports at most {MAX_INSTANCE_DEPTH} levels", comp.span)
        if node.scope is cls:
            inner = [f"{n.path} ({n.scope.qualname})" for n in reversed(chain[:-1])]
            first = f"{node.path} ({cls.qualname})" if node.path else cls.qualname
            names = " -> ".join([first, *inner, f"{path} ({cls.qualname})"])
            raise NameLookupError(f"class '{cls.qualname}' contains itself through its "
                                  f"components: {names}", comp.span)
        node = node.parent


def _a(type_name: str) -> str:
    return f"an {type_name}" if type_name[0] in "AEIOU" else f"a {type_name}"


def _symbols_of(v) -> set:
    """The free symbols of a value (a sympy expression, or an object array of them)."""
    if is_array(v):
        return set().union(*(_symbols_of(x) for x in v.flat)) if v.size else set()
    return set(getattr(v, "free_symbols", ()))
