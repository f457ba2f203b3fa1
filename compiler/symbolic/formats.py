"""A derivation as text, LaTeX, JSON (sympify-able expression + symbol map) or .pshev functions.

Model names such as `der(der(der(ring.phi)))` are not identifiers; JSON and .pshev use safe
names (`der3_ring_phi`, `der_MG2_tau`, `I_MG1`) and say which model quantity each stands for.
"""
from __future__ import annotations

import re

import sympy

from compiler.flatten.printer import mo
from compiler.symbolic.names import split_order

PREFIX = "der"


# ------------------------------------------------------------------ names
def safe_name(sym: sympy.Symbol) -> str:
    """An identifier for `sym`: der(der(x.y)) -> der2_x_y; parameters keep their names."""
    base, order = split_order(sym.name)
    ident = re.sub(r"[^A-Za-z0-9_]", "_", base.replace("].", "_").replace("]", ""))
    ident = re.sub(r"_+", "_", ident).strip("_") or "x"
    if order == 1:
        ident = f"{PREFIX}_{ident}"
    elif order > 1:
        ident = f"{PREFIX}{order}_{ident}"
    if ident[0].isdigit():
        ident = "x_" + ident
    return ident


def safe_names(symbols) -> dict:
    """{Symbol: identifier}, unique, and each read back by sympify as a plain Symbol."""
    out, taken = {}, set()
    for s in sorted(symbols, key=lambda s: s.name):
        name = safe_name(s)
        while name in taken or not _sympifies_to_symbol(name):
            name += "_"
        taken.add(name)
        out[s] = name
    return out


def _sympifies_to_symbol(name: str) -> bool:
    try:
        return sympy.sympify(name) == sympy.Symbol(name)
    except (sympy.SympifyError, SyntaxError, TypeError, AttributeError):
        return False


def renamed(expr, names: dict):
    return expr.xreplace({s: sympy.Symbol(n) for s, n in names.items()})


# ------------------------------------------------------------------ display form
def display_form(expr):
    """The common factor pulled out of the collected sum, as the paper writes its laws."""
    return sympy.factor_terms(expr)


def _all_symbols(d) -> set:
    syms = set(d.expression.free_symbols) | set(d.target.free_symbols)
    if d.solved is not None:
        syms |= d.solved.free_symbols | {d.solve_for}
    return syms


# ------------------------------------------------------------------ text
def to_text(d) -> str:
    lines = [f"{d.model}: {d.target_text} =", f"    {display_form(d.expression)}"]
    if d.solved is not None:
        lines += [f"solved for {d.solve_for.name} at {d.target_text} = {d.given}:",
                  f"    {d.solve_for.name} = {display_form(d.solved)}"]
    params = sorted(d.parameter_values.items(), key=lambda kv: kv[0].name)
    if params:
        lines.append("parameters: " + ", ".join(f"{s.name} = {v:g}" for s, v in params))
    lines.append("knowns: " + ", ".join(k.name for k in d.knowns))
    unused = d.unused_knowns()
    if unused:
        lines.append("note: not needed: " + ", ".join(k.name for k in unused))
    deepest = max((t for _, _, t in d.equations_used), default=0)
    lines.append(f"from {len(d.equations_used)} model equations, differentiated up to "
                 f"{deepest} times; {d.seconds:.2f} s")
    return "\n".join(lines)


# ------------------------------------------------------------------ LaTeX
_GREEK = {"phi": r"\varphi", "tau": r"\tau", "w": r"\omega", "theta": r"\theta",
          "omega": r"\omega", "alpha": r"\alpha", "beta": r"\beta", "rho": r"\rho"}


def latex_name(sym: sympy.Symbol) -> str:
    base, order = split_order(sym.name)
    parts = base.split(".")
    head, path = parts[-1], parts[:-1]
    core = _GREEK.get(head, head)
    if "_" in core and not core.startswith("\\"):
        main, sub = core.split("_", 1)
        core = f"{main}_{{\\mathrm{{{','.join([sub] + path)}}}}}"
        path = []
    elif not core.startswith("\\") and len(core) > 1:
        m = re.fullmatch(r"([A-Za-z]+)(\d+)", core)
        core = f"{m.group(1)}_{{{m.group(2)}}}" if m else rf"\mathit{{{core}}}"
    if path:
        core = f"{core}_{{\\mathrm{{{'.'.join(path)}}}}}"
    if order == 0:
        return core
    if order <= 3:
        return "\\" + "d" * order + "ot{" + core + "}"
    return f"{core}^{{({order})}}"


def to_latex(d) -> str:
    names = {s: latex_name(s) for s in _all_symbols(d)}
    lhs = sympy.latex(d.target, symbol_names=names)
    out = [f"{lhs} = {sympy.latex(display_form(d.expression), symbol_names=names)}"]
    if d.solved is not None:
        given = sympy.latex(d.given, symbol_names=names)
        out.append(f"{names[d.solve_for]} = "
                   f"{sympy.latex(display_form(d.solved), symbol_names=names)}"
                   f" \\quad ({lhs} = {given})")
    return "\n".join(out)


# ------------------------------------------------------------------ JSON
def to_json(d) -> dict:
    names = safe_names(_all_symbols(d))
    symbols = {}
    for s, n in names.items():
        role = d.symbols.get(s, ("target", s.name))[0]
        base, order = split_order(s.name)
        entry = {"name": s.name, "role": role}
        if role in ("known", "target"):
            entry.update(variable=base, order=order)
        if s in d.parameter_values:
            entry["value"] = d.parameter_values[s]
        symbols[n] = entry
    out = {
        "model": d.model,
        "target": {"text": d.target_text, "expression": str(renamed(d.target, names))},
        "knowns": [names[k] for k in d.knowns],
        "expression": str(renamed(d.expression, names)),
        "symbols": symbols,
        "level": d.level,
        "seconds": round(d.seconds, 4),
        "equations_used": [{"equation": t, "component": o, "times_differentiated": n}
                           for t, o, n in d.equations_used],
    }
    if d.solved is not None:
        out["solved"] = {"for": names[d.solve_for], "given": str(renamed(d.given, names)),
                         "expression": str(renamed(d.solved, names))}
    return out


# ------------------------------------------------------------------ .pshev functions
def default_function_name(d) -> str:
    short = d.model.rsplit(".", 1)[-1]
    return f"{short}_{safe_name(d.result_symbol if d.solve_for is not None else _lhs(d))}"


def _lhs(d):
    return d.target if isinstance(d.target, sympy.Symbol) else sympy.Symbol("result")


def to_pshev(d, name: str | None = None, indent: str = "") -> str:
    """A Modelica function computing the derived law; parameters are inputs with defaults."""
    name = name or default_function_name(d)
    result = d.result
    names = safe_names(_all_symbols(d))
    out_sym = d.solve_for if d.solve_for is not None else _lhs(d)
    out_name = names.get(out_sym, safe_name(out_sym))
    inputs = _function_inputs(d, result)
    what = (f"{d.solve_for.name} at {d.target_text} = {d.given}" if d.solve_for is not None
            else d.target_text)
    lines = [f'{indent}function {name} "{what} in {d.model} (derived by pshev derive)"']
    for s in inputs:
        role = d.symbols.get(s, ("given", s.name))[0]
        default = ""
        if role == "parameter" and s in d.parameter_values:
            default = f" = {d.parameter_values[s]!r}"
        lines.append(f'{indent}  input Real {names[s]}{default} "{role} {s.name}";')
    lines.append(f'{indent}  output Real {out_name} "{out_sym.name}";')
    lines.append(f"{indent}algorithm")
    lines.append(f"{indent}  {out_name} := {mo(renamed(display_form(result), names))};")
    lines.append(f"{indent}end {name};")
    return "\n".join(lines)


def _function_inputs(d, result) -> list:
    used = result.free_symbols
    order = {"given": 0, "known": 1, "discrete": 2, "time": 3, "parameter": 4}

    def key(s):
        role = d.symbols.get(s, ("given", s.name))[0]
        if s in d.knowns:
            return (order["known"], d.knowns.index(s), s.name)
        return (order.get(role, 0), 0, s.name)

    return sorted((s for s in used if s != d.solve_for), key=key)


def pshev_package(package: str, within: str | None, functions, description: str) -> str:
    """A package file with several derived functions: functions = [(name, Derivation)]."""
    lines = []
    if within:
        lines.append(f"within {within};")
    lines.append(f'package {package} "{description}"')
    lines.append("  // Generated by `pshev derive --stage-laws`; do not edit by hand.")
    for name, d in functions:
        lines.append("")
        lines.append(to_pshev(d, name, indent="  "))
    lines.append(f"end {package};")
    return "\n".join(lines) + "\n"
