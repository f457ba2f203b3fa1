"""FMI 2.0 export: a CompiledModel as an FMU for Model Exchange or Co-Simulation
(modelDescription.xml, the C sources and a linux64 binary).

The FMU carries the same C model functions as the C back end (codegen/emit_c.py: rhs and
crossings from the native text, outputs from the generated Python module), with the values
they read fixed at export: the parameters (given with --param or their defaults) and the
initial state that pshev's own initialization computes for them. Inside the FMU:
* the states' start values may be set before initialization (fmi2SetReal; in a hybrid model
  they are `initial="calculated"`: the discrete start values fixed at export depend on them); parameters are
  `calculatedParameter`s (they are read, not set: the initial equations are solved at
  export, in Python, and a changed parameter would need them solved again);
* the relations (`x > 0`, `time < T`) are the event indicators (lhs - rhs); at an event the
  FMU freezes each one at its new value (an event iteration), time relations taking their
  value from just after the event, as the pshev runtime does; their times are the FMU's
  time events (nextEventTime);
* every variable of the result is a variable of the FMU (aliases share a value reference);
* Co-Simulation carries the C back end's DOPRI5 loop (runtime/c/dopri5.c): fmi2DoStep
  integrates at the experiment's tolerance (or fmi2SetupExperiment's), steps at most one
  communication step, locates state events on the dense output and ends at time events.
Hybrid models (discrete variables, when-clauses, sample(), pre()) carry the C event loop
(runtime/c/hybrid.c) on their generated event code (codegen/emit_c_events.py), with the
discrete state after pshev's own initialization and its event at the start fixed at export
(see fmi2.c's HYBRID part).
Refused with a reason: models without a native form (algebraic systems solved by LU or
Newton, assert()), hybrid models whose events the C loop cannot take (delay(), event code
without a C form, assert() or terminate() in a when-branch), and continuous models whose
bind-time values depend on a relation (other than the relation's own value).
"""
from __future__ import annotations

import hashlib
import re
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from pshev_dsl.diagnostics import UsageError

_TEMPLATE = Path(__file__).resolve().parent / "fmi2.c"
_LOOP = Path(__file__).resolve().parents[1] / "runtime" / "c" / "dopri5.c"
_EVENTS = Path(__file__).resolve().parents[1] / "runtime" / "c" / "hybrid.c"
FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fvisibility=hidden")


def export_fmu(model, out: str, kind: str = "me", params=None) -> Path:
    """Write the FMU of an api.Model to `out`; returns its path."""
    if kind not in ("me", "cs"):
        raise UsageError(f"FMU kind '{kind}' is not one of me (Model Exchange), cs "
                         "(Co-Simulation)")
    if params:  # structural parameters compile a variant (as for a simulation)
        model, options = model._variant(None, {"params": dict(params)})
        params = options.get("params")
    compiled = model.compiled()
    parts = _parts(compiled, params)
    ident = re.sub(r"\W", "_", compiled.name) or "model"
    c_text = _c_text(compiled, parts, kind)
    guid = "{" + str(uuid.UUID(hashlib.md5(c_text.encode()).hexdigest())) + "}"
    c_text = c_text.replace("@GUID@", guid)
    xml = _model_description(model, compiled, parts, ident, guid, kind)
    binary = _build(c_text, ident)
    path = Path(out)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.writestr(f"sources/{ident}.c", c_text)
        z.writestr(f"binaries/linux64/{ident}.so", binary)
    return path


def _parts(compiled, params) -> dict:
    """The values the FMU fixes at export: knowns, initial state, closure values."""
    from compiler.codegen.emit_c import knowns_order
    from compiler.runtime.events import Events
    from compiler.runtime.parameters import knowns as knowns_of
    from compiler.runtime.simulation import initial_state

    if not compiled.native_source:
        raise UsageError(f"model '{compiled.name}' has no native form "
                         f"({compiled.native_problem}): it cannot be exported as C")
    if not compiled.n_states:
        raise UsageError(f"model '{compiled.name}' has no states: nothing to export")
    if compiled.event_layout is not None:
        return _hybrid_parts(compiled, knowns_of(compiled, params))
    knowns = knowns_of(compiled, params)
    events = Events(compiled, knowns)
    t0 = compiled.experiment[0]
    x0, _ = initial_state(compiled, events, t0)
    order = knowns_order(compiled.native_source)
    rhs_names = sorted(order, key=order.get)
    fns = events.fns
    out_names, out_values = _closure(fns["outputs"])
    k_rhs = [float(v) for v in fns["native_knowns"]()]
    rel_names = [f"p{s}" for s in compiled.relation_slots]
    _check_relations(compiled, events, rhs_names, out_names, rel_names)
    times = sorted({float(T) for T in fns["time_events"]() if T is not None})
    return dict(x0=[float(v) for v in x0], k_rhs=k_rhs, k_out=out_values,
                out_names=out_names, knowns=events.knowns,
                rel_rhs=[rhs_names.index(n) if n in rhs_names else -1 for n in rel_names],
                rel_out=[out_names.index(n) if n in out_names else -1 for n in rel_names],
                times=times)


def _hybrid_parts(compiled, knowns) -> dict:
    """What the FMU of a hybrid model fixes at export: the state after pshev's own
    initialization and its event at the start (Hybrid.initial), and the arrays of the C
    event loop (cevents.Shared: layout, bind closure, discrete values, clocks)."""
    from compiler.runtime import cbackend
    from compiler.runtime.cevents import Shared
    from compiler.runtime.hybrid import Hybrid
    from compiler.runtime.support import lenient

    name = compiled.name
    why = cbackend.model_problem(compiled) or (
        "its event features need pshev's Python runtime" if compiled.event_features else "")
    if not why:
        try:
            loop = cbackend.model_functions(compiled).events
        except cbackend.BuildError as e:
            raise UsageError(f"model '{name}': the C back end cannot build it ({e})") from None
        if loop.problem:
            why = f"its event code has no C form ({loop.problem})"
    if not why and "m.append(" in compiled.source:  # the event code's actions
        why = ("a when-branch calls assert() or terminate(), which pshev's Python event loop "
               "handles")
    if why:
        raise UsageError(f"model '{name}' cannot be exported with its events: {why}")
    t0 = compiled.experiment[0]
    with lenient():  # the relations are not settled before initialization
        ev = Hybrid(compiled, knowns)
        x0, _ = ev.initial(compiled, t0)
    ev.now = t0
    ev.rebind()
    if ev.terminated is not None:
        raise UsageError(f"model '{name}' terminates at its start time: nothing to export")
    try:
        shared = Shared(loop, ev)
    except ValueError as e:
        raise UsageError(f"model '{name}' cannot be exported with its events: {e}") from None
    shared.to_c()
    a, layout = shared.a, compiled.event_layout
    return dict(hybrid=True, x0=[float(v) for v in x0], knowns=list(ev.knowns),
                layout=shared.L.tolist(), closure=shared.P.tolist(), d0=a["d"].tolist(),
                cond_pre=a["cond_pre"].tolist(), cond=a["cond"].tolist(),
                clock_start=a["clock_start"].tolist(),
                clock_interval=a["clock_interval"].tolist(), clock_k=a["clock_k"].tolist(),
                n_b=len(a["B"]), n_k=len(a["K"]), n_bound=len(a["bound_values"]),
                discrete_names=tuple(layout.discrete_names),
                discrete_slots=tuple(layout.discrete_slots))


def _closure(fn) -> tuple[tuple, list]:
    """(names, float values) of a bound function's closure."""
    names = fn.__code__.co_freevars
    values = [c.cell_contents for c in (fn.__closure__ or ())]
    for n, v in zip(names, values):
        if not isinstance(v, (int, float, bool, np.floating, np.integer)):
            raise UsageError(f"the outputs read '{n}', which is not a number: the FMU "
                             "export cannot carry it")
    return tuple(names), [float(v) for v in values]


def _check_relations(compiled, events, rhs_names, out_names, rel_names) -> None:
    """Flipping a relation may change only its own entries of the fixed values."""
    from compiler.runtime.events import Events

    base_rhs = events.fns["native_knowns"]()
    base_out = _closure(events.fns["outputs"])[1]
    for r, slot in enumerate(compiled.relation_slots):
        k = list(events.knowns)
        k[slot] = 1.0 - (k[slot] != 0.0)
        flipped = Events(compiled, k).fns
        own = rel_names[r]
        for names, a, b in ((rhs_names, base_rhs, flipped["native_knowns"]()),
                            (out_names, base_out, _closure(flipped["outputs"])[1])):
            moved = [n for n, u, v in zip(names, a, b) if u != v and n != own]
            if moved:
                raise UsageError(f"in model '{compiled.name}' values computed once per event "
                                 f"({', '.join(moved[:3])}) depend on the relation "
                                 f"{compiled.relation_names[r]}: the FMU export does not "
                                 "carry that yet")


def _array(name, values, ctype="double") -> str:
    body = ", ".join(repr(float(v)) if ctype == "double" else str(int(v)) for v in values)
    return f"static const {ctype} {name}[] = {{{body or '0'}}};"


def _c_text(compiled, parts, kind) -> str:
    """One translation unit: the model functions, (continuous) the outputs or (hybrid) the
    event code, the DOPRI5 loop, (hybrid) the event loop, the fixed values, the FMI part."""
    from compiler.codegen.emit_c import c_source, closure_function, Unsupported
    from compiler.codegen.emit_c_events import EventC
    from compiler.runtime.cbackend import bind_freevars, loop_source

    hybrid = parts.get("hybrid", False)
    try:
        model = c_source(compiled.native_source)
        if hybrid:
            extra = EventC(compiled.source).source(bind_freevars(compiled))
        else:
            extra = closure_function(compiled.source, "outputs", parts["out_names"],
                                     "pshev_outputs")
    except Unsupported as e:
        raise UsageError(f"model '{compiled.name}' has no C form ({e})") from None
    column = _state_columns(compiled, parts)
    ops = {"<": 0, "<=": 1, ">": 2, ">=": 3}
    n_disc = len(parts.get("discrete_names", ()))
    defs = [
        f"#define HYBRID {int(hybrid)}",
        f"#define NX {compiled.n_states}", f"#define NREL {len(compiled.relation_slots)}",
        f"#define NK_RHS {len(parts.get('k_rhs', ()))}",
        f"#define NK_OUT {len(parts.get('k_out', ()))}",
        f"#define N_OUT {compiled.n_output_values + n_disc}", f"#define N_DISC {n_disc}",
        f"#define N_PAR {len(compiled.parameter_names)}",
        f"#define N_TIME_EVENTS {len(parts.get('times', ()))}", '#define GUID "@GUID@"',
        f"#define FMU_KIND {'fmi2ModelExchange' if kind == 'me' else 'fmi2CoSimulation'}",
        f"#define DEFAULT_TOLERANCE {compiled.experiment[3]!r}",
        f"#define T0 {float(compiled.experiment[0])!r}",
        _array("X0", parts["x0"]), _array("K_RHS", parts.get("k_rhs", ())),
        _array("K_OUT", parts.get("k_out", ())), _array("NOMINALS", compiled.state_nominals),
        _array("PARAMETERS", parts["knowns"][:len(compiled.parameter_names)]),
        _array("TIME_EVENTS", parts.get("times", ())),
        _array("REL_RHS", parts.get("rel_rhs", ()), "int"),
        _array("REL_OUT", parts.get("rel_out", ()), "int"),
        _array("REL_OP", [ops[o] for o in compiled.relation_ops], "int"),
        _array("REL_IS_TIME", compiled.relation_is_time, "int"),
        _array("STATE_VR", [column[s] for s in compiled.state_names], "int"),
    ]
    if hybrid:
        defs += _hybrid_defs(parts)
    events = _EVENTS.read_text() + "\n" if hybrid else ""
    # hybrid.c's enum names (NREL, ...) come before the defines that reuse them
    return (model + "\n" + extra + "\n" + loop_source(_LOOP).decode() + "\n" + events
            + "\n".join(defs) + "\n\n" + _TEMPLATE.read_text())


def _hybrid_defs(parts) -> list:
    """The C constants of the event loop's fixed arrays (hybrid.c's Run over them)."""
    from compiler.runtime.hybrid import CROSSING_EPS

    return [
        f"#define ND {len(parts['d0'])}", f"#define H_NB {parts['n_b']}",
        f"#define H_NK {parts['n_k']}", f"#define NCOND_ALL {len(parts['cond'])}",
        f"#define NBOUND_ALL {parts['n_bound']}",
        f"#define NCLOCK_ALL {len(parts['clock_k'])}",
        f"#define CROSSING_EPS {CROSSING_EPS!r}",
        _array("LAYOUT", parts["layout"], "int64_t"), _array("PCLOSURE", parts["closure"]),
        _array("D0", parts["d0"]), _array("COND_PRE0", parts["cond_pre"]),
        _array("COND0", parts["cond"]), _array("CLOCK_START", parts["clock_start"]),
        _array("CLOCK_INTERVAL", parts["clock_interval"]),
        _array("CLOCK_K0", parts["clock_k"], "int64_t"),
        _array("DISC_SLOT", parts["discrete_slots"], "int"),
    ]


def _recorded(compiled, parts) -> tuple:
    """The names of pshev's result: the outputs, then (hybrid) the discrete variables."""
    return tuple(compiled.output_names) + tuple(parts.get("discrete_names", ()))


def _state_columns(compiled, parts) -> dict:
    """Column (value reference) of each recorded name."""
    from compiler.runtime.simulation import output_columns

    names = _recorded(compiled, parts)
    return dict(zip(names, output_columns(compiled, names)))


def _build(c_text: str, ident: str) -> bytes:
    from compiler.runtime.cbackend import compiler

    found = compiler()
    if found is None:
        raise UsageError("no C compiler was found (set CC, install cc, gcc or clang, or "
                         "pip install ziglang): the FMU's binary cannot be built")
    with tempfile.TemporaryDirectory(prefix="pshev-fmu-") as tmp:
        src, lib = Path(tmp) / f"{ident}.c", Path(tmp) / f"{ident}.so"
        src.write_text(c_text)
        done = subprocess.run([*found[0], *FLAGS, "-o", str(lib), str(src), "-lm"],
                              capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr or done.stdout).strip().splitlines()[:3]
            raise UsageError("the C compiler failed on the FMU's code (please report it): "
                             + " | ".join(first))
        return lib.read_bytes()


def _unit(description: str) -> tuple[str, str]:
    """('description', 'unit') from 'description [unit]'."""
    m = re.match(r"^(.*?)\s*\[([^\]]*)\]\s*$", description or "")
    return (m.group(1), m.group(2)) if m else (description or "", "")


def _model_description(model, compiled, parts, ident, guid, kind) -> str:
    texts = model.descriptions()
    rows, index, units = _variable_rows(compiled, parts, texts)
    rows += _parameter_rows(compiled, parts, texts, units)
    variables = "\n".join(f"    <ScalarVariable {a}>\n      <Real{i}/>\n    </ScalarVariable>"
                          for a, i in rows)
    ders = [index[d] for d in compiled.derivative_names]
    first = len(_recorded(compiled, parts)) + 1  # the parameters' rows follow the variables
    initial = set(ders) | set(range(first, first + len(compiled.parameter_names)))
    if parts.get("hybrid"):  # the states are calculated (not settable): initial unknowns too
        initial |= {index[x] for x in compiled.state_names if x in index}
    initial = sorted(initial)
    unit_defs = "\n".join(f"    <Unit name={quoteattr(u)}/>" for u in sorted(units))
    if unit_defs:
        unit_defs = f"  <UnitDefinitions>\n{unit_defs}\n  </UnitDefinitions>\n"
    return _XML.format(
        name=quoteattr(compiled.name), guid=guid, n_events=len(compiled.relation_slots),
        ident=ident, element="ModelExchange" if kind == "me" else "CoSimulation",
        cs_flags="" if kind == "me" else ' canHandleVariableCommunicationStepSize="true"',
        unit_defs=unit_defs, experiment=_experiment(compiled), variables=variables,
        derivatives=_unknowns(ders), initial=_unknowns(initial))


def _variable_rows(compiled, parts, texts):
    """(ScalarVariable (attributes, Real attributes) of each result variable, name -> its
    1-based index, the units used). A state's first name carries its start value (settable
    before initialization); in a hybrid model the states are calculated, since the discrete
    start values fixed at export depend on them. Each derivative names its state's index."""
    cols = _state_columns(compiled, parts)
    states = set(compiled.state_names)
    der_of = dict(zip(compiled.derivative_names, compiled.state_names))
    x0 = dict(zip(compiled.state_names, parts["x0"]))
    recorded = _recorded(compiled, parts)
    discrete = set(parts.get("discrete_names", ()))
    index = {n: i + 1 for i, n in enumerate(recorded)}
    started, units, rows = set(), set(), []
    for name in recorded:
        vr = cols[name]
        attrs, inner = _described(name, vr, texts, units)
        if name in discrete:  # changes at events only
            attrs += ' causality="local" variability="discrete" initial="calculated"'
        elif name in states and vr not in started and not parts.get("hybrid"):
            started.add(vr)
            attrs += ' causality="local" variability="continuous" initial="exact"'
            inner += f' start="{x0[name]!r}"'
        else:
            attrs += ' causality="local" variability="continuous" initial="calculated"'
        if name in der_of:
            inner += f' derivative="{index[der_of[name]]}"'
        rows.append((attrs, inner))
    return rows, index, units


def _parameter_rows(compiled, parts, texts, units) -> list:
    n_out = compiled.n_output_values + len(parts.get("discrete_names", ()))
    rows = []
    for i, p in enumerate(compiled.parameter_names):
        attrs, inner = _described(p, n_out + i, texts, units)
        rows.append((attrs + ' causality="calculatedParameter" variability="fixed" '
                     'initial="calculated"', inner))
    return rows


def _described(name, vr, texts, units) -> tuple[str, str]:
    """The name, value reference and description attributes; the unit (added to units)."""
    desc, unit = _unit(texts.get(name, ""))
    attrs = f'name={quoteattr(name)} valueReference="{vr}"'
    if desc:
        attrs += f" description={quoteattr(desc)}"
    if not unit:
        return attrs, ""
    units.add(unit)
    return attrs, f" unit={quoteattr(unit)}"


def _experiment(compiled) -> str:
    start, stop, interval, tol = compiled.experiment
    step = f' stepSize="{interval!r}"' if interval else ""
    return f'startTime="{start!r}" stopTime="{stop!r}" tolerance="{tol!r}"{step}'


def _unknowns(indices) -> str:
    return "\n".join(f'      <Unknown index="{i}"/>' for i in indices)


_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName={name} guid="{guid}"
  generationTool="pshev" variableNamingConvention="flat"
  numberOfEventIndicators="{n_events}">
  <{element} modelIdentifier="{ident}"{cs_flags}>
    <SourceFiles>
      <File name="{ident}.c"/>
    </SourceFiles>
  </{element}>
{unit_defs}  <DefaultExperiment {experiment}/>
  <ModelVariables>
{variables}
  </ModelVariables>
  <ModelStructure>
    <Derivatives>
{derivatives}
    </Derivatives>
    <InitialUnknowns>
{initial}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""
