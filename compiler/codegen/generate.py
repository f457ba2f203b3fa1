"""Code generation: a CausalModel becomes a CompiledModel (lower, differentiate, emit).

Choices (documented for the reader of the generated code):
* rhs: scalar float code (mode 'scalar') or grouped numpy code (mode 'vector', for large
  models made of repeated components); a cost model picks the cheaper one (emit_vector.py).
* Jacobian: exact, symbolic, sparse; algebraic systems are differentiated implicitly
  (jacobian.py). If sympy cannot differentiate some expression (an unevaluated Derivative),
  the model has no Jacobian and stiff solvers fall back to finite differences.
* CSE: sympy's tree CSE per segment of plain steps (full `sympy.cse` with its sum/product
  optimisation measured 5x slower for a 400-inertia chain, for no gain on such models).
"""
from __future__ import annotations

import sympy

from compiler.codegen import emit_native, events
from compiler.codegen.cache import VERSION
from compiler.codegen.differentiate import differentiate
from compiler.codegen.compiled import CompiledModel, marshal_code
from compiler.codegen.emit import HEADER, Emitter
from compiler.codegen.jacobian import Propagator, jacobian_items
from compiler.codegen.lower import (
    TIME_NAME, Lowering, NewtonSolve, LinearSolve, Step, defines, hoist_steps, names_in,
    needed, share_subexpressions, uses,
)
from compiler.dae import HOMOTOPY
from compiler.codegen.printer import SCALAR_PRELUDE, CodegenError, Printer, Unsupported



def generate(causal, key: str, mode: str | None = None) -> CompiledModel:
    return Generator(causal, key, mode).run()


def _num(value):
    """A float for a plain number (sympy or Python), else None."""
    if value is None:
        return None
    if isinstance(value, (bool, int, float)):
        return float(value)
    try:
        if value.is_Number:
            return float(value)
    except AttributeError:
        pass
    return None


class Generator:
    def __init__(self, causal, key, mode):
        self.causal = causal
        self.dae = causal.dae
        self.key = key
        self.mode_request = mode
        self.vars = {v.name: v for v in self.dae.variables}

    # knowns ------------------------------------------------------------------------------
    def parameter_names(self) -> tuple:
        return tuple(s.name for s in self.dae.parameter_order)

    def discrete_knowns(self, params) -> tuple:
        c = self.causal
        used: set = set()
        for b in c.blocks:
            for e in _block_exprs(b):
                used |= names_in(e)
        for _, e in c.aliases:
            used |= names_in(e)
        for e in (*c.initial_equations, *getattr(c, "start_equations", ())):
            used |= names_in(e.residual)  # init_residuals reads them: a change at
            #                               initialization (when initial()) re-solves
        defined = {s.name for s in c.states} | {s.name for s in c.computed()}
        defined |= {s.name for s, _ in c.aliases} | set(params) | {TIME_NAME}
        extra = used - defined
        order = {v.name: i for i, v in enumerate(self.dae.variables)}
        return tuple(sorted(extra, key=lambda n: (order.get(n, len(order)), n)))

    def discrete_start(self, name):
        base = name[4:-1] if name.startswith("pre(") else name
        v = self.vars.get(base)
        start = _num(v.start) if v is not None else None
        return 0.0 if start is None else start

    # the run -----------------------------------------------------------------------------
    def run(self) -> CompiledModel:
        params = self.parameter_names()
        discrete = self.discrete_knowns(params)
        self.hybrid = events.is_hybrid(self.dae)
        bound, discrete = discrete, events.hybrid_names(self.dae, discrete)
        knowns = params + discrete
        low = Lowering(self.causal, knowns, varying=discrete)
        prog = low.run()
        prog.steps = share_subexpressions(prog.steps, low.syms, low.fresh)
        for item in prog.steps:
            if isinstance(item, NewtonSolve):
                item.args = tuple(sorted(uses(item) - prog.constants))
        self.prog, self.low = prog, low
        rhs_items = self.rhs_items = needed(prog.steps, prog.derivatives)
        jac_items, entries, has_jac = self.jacobian(rhs_items)
        outputs = self.output_names()
        init = self.initial(outputs)
        self.rels = self.relations(knowns)
        self.event_code = events.EventCode(self, knowns, len(params), bound)
        em = Emitter(prog, low.syms, low.fresh)
        mode, rhs_body = self.rhs_body(em, rhs_items)
        source = self.source(em, params, rhs_body, jac_items, entries, has_jac, outputs, init)
        code, tag = marshal_code(source, f"<pshev {self.causal.name} {self.key[:12]}>")
        return self.compiled(source, mode, params, discrete, outputs, init, entries, has_jac,
                             code, tag)

    def jacobian(self, rhs_items):
        prog, low = self.prog, self.low
        try:
            prop = Propagator(low.syms, low.fresh)
            newton = {i.system: f"F{i.system}" for i in rhs_items if isinstance(i, NewtonSolve)}
            items, entries = jacobian_items(prog, rhs_items, prop, newton)
            items = hoist_steps(prog, items, low.syms, low.fresh)
            items = share_subexpressions(items, low.syms, low.fresh)
            _check_printable(items, entries)
            return items, entries, True
        except CodegenError:
            return [], [], False

    def output_names(self) -> tuple:
        prog = self.prog
        computed = list(prog.states) + list(prog.derivatives)
        for item in [*prog.bind_steps, *prog.steps]:
            computed.extend(n for n in defines(item) if n[0] not in "@$")
        present = set(computed)
        out, seen = [], set()

        def add(n):  # share#k (flatten/sharing.py) are the compiler's, not the user's
            if n in present and n not in seen and not n.startswith("share#"):
                seen.add(n)
                out.append(n)

        for v in self.dae.variables:
            if v.kind == "continuous":
                add(v.name)
                add(f"der({v.name})")
        for n in computed:
            add(n)
        return tuple(out)

    # initial equations -------------------------------------------------------------------
    def initial(self, outputs):
        """Residuals, direct fixes and state dependencies of the initial equations."""
        prog, syms = self.prog, self.low.syms
        optional = tuple(getattr(self.causal, "start_equations", ()))
        eqs = tuple(self.causal.initial_equations) + optional
        residuals = [syms(e.residual) for e in eqs]
        deps = self.state_dependencies()
        ddeps = self.dependencies(self.discrete_seeds(), [*prog.bind_steps, *prog.steps])
        state_index = {s: i for i, s in enumerate(prog.states)}
        dependencies, direct, direct_values, discrete = [], [], [], []
        for k, r in enumerate(residuals):
            names = names_in(r)
            dep, ddep = set(), set()
            for n in names:
                dep |= deps.get(n, set())
                ddep |= ddeps.get(n, set())
            dependencies.append(tuple(sorted(dep)))
            discrete.append(tuple(sorted(ddep)))
            value = None if ddep else self.direct_value(r, names, state_index)
            if value is not None:  # not when it reads a discrete value: initialization may
                #                    set that (an initial equation, when initial()), so the
                #                    equation is solved with the others, not at the starts
                direct.append((k, state_index[value[0]]))
                direct_values.append(value[1])
        texts = tuple(getattr(e, "text", "") or f"{e.residual} = 0" for e in eqs)
        spans = tuple((e.span.file, e.span.line, e.span.col) if getattr(e, "span", None)
                      else None for e in eqs)
        return dict(residuals=residuals, dependencies=tuple(dependencies), direct=tuple(direct),
                    direct_values=direct_values, texts=texts, spans=spans,
                    discrete=tuple(discrete),
                    optional=tuple(zip(range(len(eqs) - len(optional), len(eqs)),
                                       getattr(self.causal, "start_selects", ()))))

    def direct_value(self, r, names, state_index):
        """(state, value expr) if `r` is linear in exactly one state and nothing else varies."""
        hot = names - self.prog.constants - {TIME_NAME}
        if len(hot) != 1:
            return None
        (s,) = hot
        if s not in state_index:
            return None
        coeff = differentiate(r, s)
        if coeff == 0 or names_in(coeff) - self.prog.constants:
            return None
        sym = next(x for x in r.free_symbols if x.name == s)
        rest = r.subs(sym, 0)  # r = coeff*s + rest: s = -rest/coeff, free of s
        return s, (-rest if coeff == 1 else -rest / coeff)

    def state_dependencies(self) -> dict:
        deps = {s: {i} for i, s in enumerate(self.prog.states)}
        return self.dependencies(deps, self.prog.steps)

    def discrete_seeds(self) -> dict:
        """Discrete variable (and its pre value, equal to it at initialization) -> itself."""
        out = {}
        for v in self.dae.variables:
            if v.kind == "discrete":
                out[v.name] = out[f"pre({v.name})"] = {v.name}
        return out

    @staticmethod
    def dependencies(seeds, items) -> dict:
        """Name -> the seeds it depends on through `items`; `seeds` is a mapping name ->
        set of labels, or a set of names (each its own label)."""
        deps = dict(seeds) if isinstance(seeds, dict) else {n: {n} for n in seeds}
        for item in items:
            d = set()
            for n in uses(item):
                d |= deps.get(n, set())
            if isinstance(item, NewtonSolve):
                for s in item.inner:
                    d |= set().union(*(deps.get(n, set()) for n in names_in(s.expr)))
            for t in defines(item):
                deps[t] = d
        return deps

    # relations (zero crossings) ---------------------------------------------------------
    def equation_texts(self) -> tuple:
        """(variable, equation text, (file, line, col) | None) of each assigned variable, for
        the messages of failures at run time (compiler/runtime/failures.py)."""
        out = []
        for b in self.causal.blocks:
            for a in (b,) + tuple(getattr(b, "inner", ())):
                eq = getattr(a, "equation", None)
                if eq is None or not hasattr(a, "target"):
                    continue
                span = getattr(eq, "span", None)
                out.append((a.target.name, getattr(eq, "text", "") or str(eq.residual),
                            (span.file, span.line, span.col) if span else None))
        return tuple(out)

    def relation_texts(self) -> tuple:
        """'lhs op rhs (file:line:col)' of each relation of self.rels, for messages."""
        where = {r.symbol.name: r for r in self.dae.relations}
        out = []
        for name, *_ in self.rels:
            r = where[name]
            out.append(f"{r.expr}" + (f" ({r.span})" if r.span else ""))
        return tuple(out)

    def relations(self, knowns) -> list:
        """(name, op, g, slot, event time | None) for each relation the blocks use.

        g = lhs - rhs, so the relation holds when `g op 0`. A relation linear in time and
        otherwise over knowns only is a time event at T (hit exactly, never searched for).
        """
        index = {n: i for i, n in enumerate(knowns)}
        out = []
        for r in self.dae.relations:
            name = r.symbol.name
            if name not in index:
                continue
            g = self.low.syms(r.expr.lhs - r.expr.rhs)
            out.append((name, r.expr.rel_op, g, index[name], self.event_time(g)))
        return out

    def event_time(self, g):
        if names_in(g) - self.prog.constants != {TIME_NAME}:
            return None
        slope = differentiate(g, TIME_NAME)
        if slope == 0 or names_in(slope) - self.prog.constants:
            return None
        t = next(x for x in g.free_symbols if x.name == TIME_NAME)
        when = sympy.expand(t - g / slope)
        return None if TIME_NAME in names_in(when) else when

    def event_features(self, discrete) -> tuple:
        """Hybrid features this runtime does not execute yet (refused at simulate time)."""
        dae = self.dae
        out = []
        if dae.when_clauses:
            out.append("when-clauses")
        if dae.samples:
            out.append("sample()")
        if dae.discrete_equations:
            out.append("discrete equations")
        if any(n.startswith("pre(") for n in discrete):
            out.append("pre()")
        return tuple(out)

    def relation_functions(self, em, ind) -> list[str]:
        names = set()
        for _, _, g, _, _ in self.rels:
            names |= names_in(g)
        lines = [f"{ind}def crossings(t, x):"]
        if self.rels:
            lines += self.unpack_states(em, ind + "    ")
            lines += em.items(needed(self.prog.steps, names), ind + "    ")
        lines.append(f"{ind}    return [{', '.join(em.pr(g) for _, _, g, _, _ in self.rels)}]")
        times = ", ".join("None" if T is None else em.pr(T) for *_, T in self.rels)
        return lines + [f"{ind}def time_events():", f"{ind}    return [{times}]"]

    # source ------------------------------------------------------------------------------
    def rhs_body(self, em, rhs_items):
        from compiler.codegen import emit_vector

        return emit_vector.choose(self, em, rhs_items, self.mode_request)

    def source(self, em, params, rhs_body, jac_items, entries, has_jac, outputs, init):
        prog, pr = self.prog, em.pr
        systems = tuple((s.kind, s.label, s.equations, s.span) for s in prog.systems)
        lines = [HEADER.format(version=VERSION, name=self.causal.name, prelude=SCALAR_PRELUDE,
                               systems=systems, params=params)]
        if self.dae.functions:  # functions evaluated at run time (flatten/pyfunction.py)
            from compiler.runtime.support import FUNCTION_PRELUDE

            lines.append(FUNCTION_PRELUDE)
            lines += [source for _, source, _ in self.dae.functions]
        lines += self.parameters_function(params)
        bind_at = len(lines)
        lines.append("def bind(p):")
        ind = "    "
        n = len(params)
        codes = [em.code_of(k) for k in prog.knowns]
        fixed, varying = self.split_bind_steps(prog.bind_steps, prog.knowns[n:])
        outer = em.items(fixed, ind, "None")  # parameters only: computed once per run
        if codes[n:]:
            lines.append(f"{ind}{', '.join(codes[n:])}, = p[{n}:]")
        lines += em.items(varying, ind, "None")
        for item in prog.steps:  # after the varying steps: a constant entry may be one of them
            if isinstance(item, LinearSolve):
                lines += em.linear_setup(item, ind)
        for item in prog.steps:
            if isinstance(item, NewtonSolve):
                setup = em.newton_setup(item, ind)
                if self.warm_stores and all(getattr(s, "is_number", False)
                                            for s in item.start):
                    outer.append(setup.pop(0))  # the store survives rebinds (homotopy)
                lines += setup
        starts = ", ".join(pr(self.low.syms(s)) for s in self.state_starts())
        lines += [f"{ind}def starts():", f"{ind}    return [{starts}]"]
        lines += rhs_body
        lines += self.outputs_function(em, outputs, ind)
        lines += self.outputs_many_function(em, outputs, ind)
        lines += self.jac_function(em, jac_items, entries, has_jac, ind)
        lines += self.init_functions(em, outputs, init, ind)
        lines += self.relation_functions(em, ind)
        event_lines, event_names = self.event_code.functions(em, ind)
        lines += event_lines
        bound = set(codes) | {em.code_of(t) for item in prog.bind_steps for t in defines(item)}
        lines += self.native_functions(em, frozenset(bound), ind)
        event_names = tuple(event_names) + (("native_knowns",) if self.native_source else ())
        lines.append(f"{ind}return {{'starts': starts, 'rhs': rhs, 'outputs': outputs, "
                     + "".join(f"'{n}': {n}, " for n in event_names) +
                     f"'jac': jac, 'init_direct': init_direct, "
                     f"'init_residuals': init_residuals, 'crossings': crossings, "
                     f"'outputs_many': outputs_many, 'init_residuals_many': init_residuals_many, "
                     f"'time_events': time_events}}")
        lines[bind_at:] = self.two_level_bind(lines[bind_at:], codes[:n], outer)
        return "\n".join(lines) + "\n"

    @property
    def warm_stores(self) -> bool:
        """Newton systems keep their last solution across rebinds (events) when the model
        has homotopy(): the solution the initialization found along the homotopy path is
        the start the integration needs (from the start values the actual problem fails)."""
        return any(eq.residual.has(HOMOTOPY) for eq in self.dae.equations)

    def split_bind_steps(self, steps, hybrid) -> tuple[list, list]:
        """(steps that read parameters only, steps that read hybrid knowns, directly or
        through an earlier step)."""
        varying_names, fixed, varying = set(hybrid), [], []
        for item in steps:
            if uses(item) & varying_names:
                varying.append(item)
                varying_names |= set(defines(item))
            else:
                fixed.append(item)
        return fixed, varying

    def two_level_bind(self, bind_lines, param_codes, outer) -> list[str]:
        """`bind_parameters(p)` unpacks the parameters and computes what depends on them
        only, once per run; the `bind(p)` it returns unpacks the hybrid knowns (a rebind at
        an event does only that part). `bind(p)` at module level does both."""
        lines = ["def bind_parameters(p):"]
        if param_codes:
            lines.append(f"    {', '.join(param_codes)}, = p[:{len(param_codes)}]")
        lines += outer
        lines += ["    " + line if line else line for line in bind_lines]
        lines += ["    return bind", "", "", "def bind(p):",
                  "    return bind_parameters(p)(p)"]
        return lines

    def native_functions(self, em, bound: frozenset, ind) -> list[str]:
        """The numba rhs/crossings (self.native_source) and the bind closure that fills their
        knowns array (`bound`: the names bind defines, knowns and hoisted values); nothing,
        with the reason in self.native_problem, when there is no native form."""
        self.native_source, self.native_problem = "", ""
        try:
            self.native_source, free = emit_native.functions(self, em, bound)
        except (Unsupported, CodegenError) as e:
            self.native_problem = str(e) or type(e).__name__
            return []
        return [f"{ind}def native_knowns():", f"{ind}    return [{', '.join(free)}]"]

    def unpack_states(self, em, ind) -> list[str]:
        n = len(self.prog.states)
        if n == 0:
            return []
        return [f"{ind}{', '.join(em.code_of(s) for s in self.prog.states)}, = x.tolist()"]

    def parameters_function(self, params) -> list[str]:
        lines = ["def parameters(g):"]
        earlier: dict = {}
        pr = Printer(earlier)
        for i, name in enumerate(params):
            v = self.vars.get(name)
            value = v.binding if v is not None and v.binding is not None else \
                (v.start if v is not None else None)
            code = f"p{i}"
            if value is None:
                default = f"_missing(PARAMETER_NAMES, {i})"
                lines.append(f"    {code} = g[{i}]")
                lines.append(f"    if {code} is None: raise {default}")
            else:
                try:
                    text = pr(self.low.syms(value))
                except CodegenError as e:
                    raise CodegenError(f"the binding of parameter '{name}' uses something that "
                                       f"is not an earlier parameter ({e.message})") from None
                lines.append(f"    {code} = ({text}) if g[{i}] is None else g[{i}]")
            earlier[name] = code
        lines.append(f"    return [{', '.join(f'p{i}' for i in range(len(params)))}]")
        return lines

    def state_starts(self):
        starts = tuple(self.causal.state_starts)
        if len(starts) == len(self.causal.states):
            return [0 if s is None else s for s in starts]
        out = []
        for s in self.causal.states:
            v = self.vars.get(s.name)
            out.append(v.start if v is not None and v.start is not None else 0)
        return out

    def outputs_function(self, em, outputs, ind) -> list[str]:
        lines = [f"{ind}def outputs(t, x):"] + self.unpack_states(em, ind + "    ")
        lines += em.items(self.prog.steps, ind + "    ")
        codes = [em.code_of(n) for n in outputs]
        self.output_codes = list(dict.fromkeys(codes))  # aliases share one value
        column = {c: i for i, c in enumerate(self.output_codes)}
        self.output_columns = tuple(column[c] for c in codes)
        lines.append(f"{ind}    return [{', '.join(self.output_codes)}]")
        return lines

    def outputs_many_function(self, em, outputs, ind) -> list[str]:
        """outputs_many(t, X): all output points of a segment at once, numpy over time.

        Only for programs of plain steps with numpy counterparts (no system solves); else
        None and the runtime evaluates point by point.
        """
        if any(not isinstance(i, Step) for i in self.prog.steps):
            return [f"{ind}outputs_many = None"]
        vec = Emitter(self.prog, self.low.syms, self.low.fresh)
        vec.names, vec.pr = em.names, Printer(em.names, vector=True)
        lines = [f"{ind}def outputs_many(t, X):"]
        if self.prog.states:
            lines.append(f"{ind}    {', '.join(em.code_of(s) for s in self.prog.states)}, = X.T")
        try:
            lines += vec.items(self.prog.steps, ind + "    ")
        except (CodegenError, Unsupported):
            return [f"{ind}outputs_many = None"]
        return lines + [f"{ind}    return [{', '.join(self.output_codes)}]"]

    def jac_function(self, em, items, entries, has_jac, ind) -> list[str]:
        lines = [f"{ind}def jac(t, x):"]
        if not has_jac:
            return lines + [f"{ind}    raise NotImplementedError('no symbolic Jacobian')"]
        if any(names_in(e) - self.prog.constants for _, _, e in entries):
            lines += self.unpack_states(em, ind + "    ")
            lines += em.items(needed(self.rhs_items, self._jac_roots(items, entries)), ind + "    ")
            lines += em.items(items, ind + "    ")
        values = ", ".join(em.pr(e) for _, _, e in entries)
        return lines + [f"{ind}    return [{values}]"]

    def _jac_roots(self, items, entries):
        """Forward values the derivative code reads (systems: their solution and matrices)."""
        roots = set()
        for item in items:
            if isinstance(item, Step):
                roots |= names_in(item.expr)
        for item in self.rhs_items:
            if isinstance(item, (NewtonSolve, LinearSolve)):
                roots |= set(defines(item))
        for _, _, e in entries:
            roots |= names_in(e)
        return roots

    def init_functions(self, em, outputs, init, ind) -> list[str]:
        direct = ", ".join(em.pr(v) for v in init["direct_values"])
        lines = [f"{ind}def init_direct(t):", f"{ind}    return [{direct}]"]
        slot = {n: f"o[{self.output_columns[i]}]" for i, n in enumerate(outputs)}
        base = em.names

        def lookup(name):
            return slot[name] if name in slot else base.map[name]

        pr = Printer(lookup)
        res = ", ".join(pr(r) for r in init["residuals"])
        lines += [f"{ind}def init_residuals(t, x):", f"{ind}    o = outputs(t, x)",
                  f"{ind}    return [{res}]"]
        try:  # the same over many state vectors at once (finite-difference Jacobians)
            many = ", ".join(Printer(lookup, vector=True)(r) for r in init["residuals"])
        except (CodegenError, Unsupported):
            many = None
        if many is None:
            return lines + [f"{ind}init_residuals_many = None"]
        return lines + [f"{ind}def init_residuals_many(t, X):",
                        f"{ind}    if outputs_many is None: return None",
                        f"{ind}    o = outputs_many(t, X)", f"{ind}    return [{many}]"]

    def compiled(self, source, mode, params, discrete, outputs, init, entries, has_jac, code,
                 tag) -> CompiledModel:
        dae, prog = self.dae, self.prog
        defaults, bindings = self.parameter_defaults(params)
        nominal = []
        for s in prog.states:
            v = self.vars.get(s)
            nominal.append(float(v.nominal) if v is not None and v.nominal else 1.0)
        exp = dae.experiment
        return CompiledModel(
            key=self.key, name=self.causal.name, source=source, mode=mode,
            state_names=prog.states, derivative_names=prog.derivatives,
            state_nominals=tuple(nominal), state_spans=self.state_spans(),
            output_names=outputs, output_columns=self.output_columns, parameter_names=params,
            parameter_defaults=defaults, parameter_bindings=bindings,
            parameter_limits=self.parameter_limits(params),
            constant_names=tuple(n for n in params if self.vars.get(n) is not None
                                 and self.vars[n].kind == "constant"),
            discrete_names=discrete,
            discrete_starts=tuple(self.discrete_start(n) for n in discrete),
            has_events=bool(self.rels or dae.samples or dae.when_clauses
                            or dae.discrete_equations),
            event_features=() if self.hybrid else self.event_features(discrete),
            event_layout=self.event_code.layout() if self.hybrid else None,
            relation_names=tuple(r[0] for r in self.rels),
            relation_ops=tuple(r[1] for r in self.rels),
            relation_slots=tuple(r[3] for r in self.rels),
            relation_is_time=tuple(r[4] is not None for r in self.rels),
            relation_texts=self.relation_texts(),
            equation_texts=self.equation_texts(),
            initial_slot=(len(params) + discrete.index("initial()")
                          if "initial()" in discrete else -1),
            init_texts=init["texts"], init_spans=init["spans"],
            init_dependencies=init["dependencies"], init_direct=init["direct"],
            init_discrete=init["discrete"], state_init=tuple(self.causal.state_init),
            discrete_free=tuple(n for n in discrete if n in self.vars and self.vars[n].free),
            init_optional=init["optional"],
            jac_rows=tuple(i for i, _, _ in entries), jac_cols=tuple(j for _, j, _ in entries),
            jac_constant=has_jac and not any(names_in(e) - prog.constants for _, _, e in entries),
            has_jacobian=has_jac,
            systems=tuple((s.kind, s.label, s.equations, s.span) for s in prog.systems),
            experiment=(float(exp.start_time), float(exp.stop_time),
                        None if exp.interval is None else float(exp.interval),
                        float(exp.tolerance)),
            code=code, python_tag=tag, version=VERSION,
            native_source=self.native_source, native_problem=self.native_problem,
            evaluated_names=tuple(self.dae.evaluated),
            structural_names=tuple(self.dae.structural),
            final_names=tuple(n for n, _ in self.dae.final if n in set(params)),
            final_places=tuple(w for n, w in self.dae.final if n in set(params)),
            delays=tuple((d.symbol.name, d.constant) for d in dae.delays),
            has_homotopy="_homotopy(" in source)

    def state_spans(self) -> tuple:
        out = []
        for s in self.prog.states:
            base = s
            while base.startswith("der(") and base not in self.vars:
                base = base[4:-1]
            span = getattr(self.vars.get(base), "span", None)
            out.append((span.file, span.line, span.col) if span is not None else None)
        return tuple(out)

    def parameter_limits(self, params) -> tuple:
        """(type, min, max, where) of each parameter: bounds as numbers after flattening, or
        None."""
        out = []
        for n in params:
            v = self.vars.get(n)
            span = getattr(v, "span", None)
            where = f"{span.file}:{span.line}:{span.col}" if span is not None else ""
            lo, hi = (_num(getattr(v, a, None)) for a in ("min", "max"))
            out.append((getattr(v, "type", "Real"), lo, hi, where))
        return tuple(out)

    def parameter_defaults(self, params):
        values: dict = {}
        defaults, bindings = [], []
        for name in params:
            v = self.vars.get(name)
            b = v.binding if v is not None and v.binding is not None else \
                (v.start if v is not None else None)
            bindings.append("" if b is None or _num(b) is not None else str(b))
            val = _num(b)
            if val is None and b is not None:
                try:
                    val = float(sympy.sympify(b).xreplace(
                        {s: values[s.name] for s in b.free_symbols if s.name in values}))
                except (TypeError, ValueError, AttributeError):
                    val = None
            defaults.append(val)
            if val is not None:
                values[name] = val
        return tuple(defaults), tuple(bindings)


def _block_exprs(b):
    kind = type(b).__name__
    if kind == "Assign":
        return [b.expr]
    if kind == "LinearSystem":
        return [*b.rhs, *(a for row in b.matrix for a in row)]
    return [*b.residuals, *(a.expr for a in b.inner)]


def _check_printable(items, entries):
    """Raise CodegenError early if a derivative cannot be printed (e.g. Derivative(...))."""
    pr = Printer(lambda name: name)
    for item in items:
        if isinstance(item, Step):
            pr(item.expr)
    for _, _, e in entries:
        pr(e)
