"""CompiledModel: generated source plus the metadata the runtime needs (IR 5 of the pipeline).

A CompiledModel is frozen and picklable and holds no sympy objects, so loading one from the
cache imports neither sympy, lark nor networkx. The generated module (see
`compiler/codegen/emit.py` for its layout) defines::

    parameters(given) -> list[float]   # given[i] is None (use the binding) or a value;
                                       # bindings are evaluated in dependency order
    bind(knowns) -> dict of closures   # knowns = parameters + discrete_starts
    bind_parameters(knowns) -> bind    # the same in two levels: parameters fixed once
        "starts"()            -> list  state start values (guesses for initialization)
        "rhs"(t, x)           -> ndarray  state derivatives (x: float64 ndarray)
        "outputs"(t, x)       -> list  distinct values; output_names[i] is at output_columns[i]
                                       (aliases of one variable share a value)
        "outputs_many"(t, X)  -> list  the same over arrays of points (t: (m,), X: (m, n));
                                       None when the model has system solves
        "jac"(t, x)           -> list  d(derivatives)/d(states) at (jac_rows, jac_cols)
        "init_direct"(t)      -> list  values of the states fixed directly (init_direct)
        "init_residuals"(t, x)-> list  residuals of every initial equation
        "crossings"(t, x)     -> list  g_k = lhs - rhs of each relation (holds iff g_k op_k 0)
        "time_events"()       -> list  event time of each time relation (None: state relation)
Everything that depends only on the knowns is computed once in `bind`, so the hot functions
do no work that a parameter change would not invalidate. At events (hybrid half) the runtime
rebinds with the new discrete values: they live in the knowns vector after the parameters.
"""
from __future__ import annotations

import linecache
import marshal
import re
import sys
from dataclasses import dataclass, field
from typing import Optional

from pshev_dsl.diagnostics import SimulationError

_NAMESPACES: dict = {}  # key -> executed module namespace (per process)


@dataclass(frozen=True)
class CompiledModel:
    key: str  # content hash of the CausalModel (cache key)
    name: str
    source: str  # the generated Python module
    mode: str  # 'scalar' | 'vector': how rhs was generated
    state_names: tuple
    derivative_names: tuple
    state_nominals: tuple  # floats, for absolute tolerances
    output_names: tuple  # every recorded variable (states, derivatives, computed, aliases)
    parameter_names: tuple  # dependency order
    parameter_defaults: tuple  # float | None (no value)
    parameter_bindings: tuple  # the binding as text ('' when a plain number)
    constant_names: tuple  # parameters declared `constant` (cannot be overridden)
    parameter_limits: tuple = ()  # per parameter: (type, min | None, max | None, 'file:line:col' | '')
    discrete_names: tuple = ()  # knowns after the parameters: discrete/pre/relation symbols
    discrete_starts: tuple = ()
    has_events: bool = False  # relations, samples, when-clauses or discrete equations
    event_features: tuple = ()  # hybrid features the runtime cannot execute yet
    event_layout: object = None  # compiler.codegen.events.EventLayout: discrete/when/sample code
    relation_names: tuple = ()  # relation symbols (their values sit in the knowns vector)
    relation_ops: tuple = ()  # '<' '<=' '>' '>=': relation k holds when crossings()[k] op 0
    relation_slots: tuple = ()  # index of each relation value in the knowns vector
    relation_is_time: tuple = ()  # True: a time event at time_events()[k], hit exactly
    relation_texts: tuple = ()  # per relation: 'h <= 0 (file:line:col)', for messages
    equation_texts: tuple = ()  # (variable, equation text, (file, line, col) | None)
    initial_slot: int = -1  # index of initial() in the knowns vector, or -1
    output_columns: tuple = ()  # per output name: its index in what outputs() returns
    state_spans: tuple = ()  # (file, line, col) | None: where each state is declared
    init_texts: tuple = ()  # one per initial equation
    init_spans: tuple = ()  # (file, line, col) | None per initial equation
    init_dependencies: tuple = ()  # per initial equation: state indices it depends on
    init_direct: tuple = ()  # ((equation index, state index), ...) fixed directly
    init_discrete: tuple = ()  # per initial equation: discrete variables it reads (names)
    discrete_free: tuple = ()  # discrete variables declared with fixed = false (names)
    state_init: tuple = ()  # per state: (has an explicit start, stateSelect)
    init_optional: tuple = ()  # ((equation index, stateSelect), ...): the trailing initial
    #                            equations `v = start` that may complete an under-determined
    #                            problem (differentiated variables that are not states)
    jac_rows: tuple = ()
    jac_cols: tuple = ()
    jac_constant: bool = False  # entries depend only on the knowns
    has_jacobian: bool = True
    systems: tuple = ()  # (kind, label, equations, span) per algebraic system
    experiment: tuple = (0.0, 1.0, None, 1e-6)  # start, stop, interval | None, tolerance
    code: bytes = field(default=b"", repr=False)  # marshalled code object of `source`
    python_tag: str = ""  # sys.implementation.cache_tag the code was marshalled with
    version: str = ""  # code generator version
    native_source: str = ""  # numba rhs/crossings (compiler/codegen/emit_native.py), or ''
    native_problem: str = ""  # why there is no native source ('' when there is)
    evaluated_names: tuple = ()  # parameters evaluated when compiled (flatten/zeros.py)
    structural_names: tuple = ()  # parameters the structure depends on: fixed when compiled
    final_names: tuple = ()  # final parameters: their bindings are not replaceable by a value
    final_places: tuple = ()  # where each of final_names is made final ("file:line:col")
    delays: tuple = ()  # (helper variable name, constant delay time?) per delay()
    has_homotopy: bool = False  # homotopy() in the generated code (initialization.py)

    @property
    def n_output_values(self) -> int:
        """Length of the list outputs() returns (distinct values)."""
        return max(self.output_columns) + 1 if self.output_columns else len(self.output_names)

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def filename(self) -> str:
        return f"<pshev {self.name} {self.key[:12]}>"

    def namespace(self) -> dict:
        """The executed generated module (executed once per process)."""
        ns = _NAMESPACES.get(self.key)
        if ns is None:
            if self.code and self.python_tag == sys.implementation.cache_tag:
                code = marshal.loads(self.code)
            else:
                code = compile(self.source, self.filename, "exec")
            linecache.cache[self.filename] = (len(self.source), None,
                                              self.source.splitlines(True), self.filename)
            ns = {"__name__": f"pshev_generated_{self.key[:12]}"}
            exec(code, ns)
            _NAMESPACES[self.key] = ns
        return ns

    def parameters(self, given: Optional[list] = None) -> list:
        """Parameter values in `parameter_names` order; `given[i]` overrides (None: binding)."""
        if given is None:
            given = [None] * len(self.parameter_names)
        try:
            values = self.namespace()["parameters"](given)
        except (ArithmeticError, ValueError) as e:
            raise _value_error(self, e) from None
        for name, v in zip(self.parameter_names, values):
            if isinstance(v, int) and not -_REAL_MAX <= v <= _REAL_MAX:
                raise SimulationError(f"parameter '{name}' is too large for a Real "
                                      f"(at most about 1.8e308)")
        _check_limits(self, values)
        return values

    def bind(self, knowns: list) -> dict:
        """The model's functions for these knowns (parameters + discrete values)."""
        return self.namespace()["bind"](knowns)

    def binder(self, knowns: list):
        """`bind` with the parameters of `knowns` fixed: binder(knowns) -> the functions;
        what depends on parameters only is computed once (a rebind at an event is cheap)."""
        try:
            return self.namespace()["bind_parameters"](knowns)
        except (ArithmeticError, ValueError) as e:
            raise _value_error(self, e) from None
        # a failure of the returned bind (at a rebind, from discrete values) is the runtime's
        # to report: it names the equation, its source line and the time (runtime/failures.py)


_REAL_MAX = sys.float_info.max


def _check_limits(compiled, values) -> None:
    """A parameter value outside its declared min/max, or an Integer or Boolean parameter
    given a fraction, is an error that names the declaration (OpenModelica asserts the
    bounds too; pshev refuses before the run)."""
    for name, v, (kind, lo, hi, where) in zip(compiled.parameter_names, values,
                                              compiled.parameter_limits):
        at = f" (declared at {where})" if where else ""
        if (kind == "Integer" and float(v) != round(float(v))
                or kind == "Boolean" and float(v) not in (0.0, 1.0)):
            raise SimulationError(f"parameter '{name}' is {'an' if kind == 'Integer' else 'a'} "
                                  f"{kind} and cannot be {float(v):g}{at}")
        bound = ("min", lo) if lo is not None and v < lo else (
            ("max", hi) if hi is not None and v > hi else None)
        if bound is not None:
            raise SimulationError(f"parameter '{name}' = {float(v):g} is outside its range: "
                                  f"{bound[0]} = {bound[1]:g}{at}")


_WHAT = {ZeroDivisionError: "divides by zero", OverflowError: "gives a number too large for "
         "a Real"}


def _value_error(compiled: CompiledModel, e: Exception) -> Exception:
    """A division by zero (or overflow, or math domain error) in the generated code that
    computes from the knowns (parameters, inputs, discrete values), as a SimulationError
    naming what was being computed and the values it used; other exceptions are returned
    unchanged."""
    frame, lineno = _generated_frame(compiled, e)
    what = _WHAT.get(type(e)) or ("is outside the domain of a function (such as sqrt or log "
                                  "of a negative number)" if "math domain" in str(e) else None)
    if frame is None or what is None:
        return e
    line = compiled.source.splitlines()[lineno - 1]
    names = compiled.parameter_names + compiled.discrete_names  # the knowns vector
    used = [f"{names[int(i)]} = {frame.f_locals[f'p{i}']!r}"
            for i in dict.fromkeys(re.findall(r"\bp(\d+)\b", line.split("=", 1)[-1]))
            if f"p{i}" in frame.f_locals and int(i) < len(names)]
    head = _what_was_computed(compiled, line)
    values = f" with {', '.join(used)}" if used else ""
    return SimulationError(f"{head} {what}{values}")


def _what_was_computed(compiled: CompiledModel, line: str) -> str:
    """A generated line `p3 = ...` (a parameter's binding) or `v0 = ...  # y` in words."""
    names = compiled.parameter_names + compiled.discrete_names
    own = re.match(r"\s*p(\d+) = ", line)
    if own:
        i = int(own.group(1))
        return f"the binding of parameter '{names[i]}' ({compiled.parameter_bindings[i]})"
    expr = re.sub(r"\bp(\d+)\b", lambda m: names[int(m.group(1))]
                  if int(m.group(1)) < len(names) else m.group(0),
                  line.split("=", 1)[-1].partition("#")[0].strip())
    target = f"'{line.rpartition('#')[2].strip()}' = " if "#" in line else ""
    return f"computing {target}{expr}"


def _generated_frame(compiled: CompiledModel, e: Exception):
    """The innermost frame of the generated module in `e`'s traceback, and its line."""
    found, tb = (None, 0), e.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == compiled.filename:
            found = (tb.tb_frame, tb.tb_lineno)
        tb = tb.tb_next
    return found


def marshal_code(source: str, filename: str) -> tuple[bytes, str]:
    return marshal.dumps(compile(source, filename, "exec")), sys.implementation.cache_tag
