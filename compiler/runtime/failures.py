"""What failed where: an arithmetic error of the generated code as a SimulationError that
names the equation, its source line and the time.

The generated module comments each computed value with the variable it is (`v1 = 1.0/p0  #
y`); the innermost frame of the exception in that module gives the line, the line the
variable, and `CompiledModel.equation_texts` the equation it was solved from.
"""
from __future__ import annotations

from pshev_dsl.diagnostics import SimulationError, Span


def _variable(compiled, exc) -> str | None:
    """The variable whose line of generated code raised `exc` (None if not ours)."""
    tb, line = exc.__traceback__, None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == compiled.filename:
            line = tb.tb_lineno
        tb = tb.tb_next
    if line is None:
        return None
    lines = compiled.source.splitlines()
    text = lines[line - 1] if 0 < line <= len(lines) else ""
    code, sep, comment = text.partition("  # ")
    if sep:
        return comment.strip() or None
    return _reader_of(lines, code.partition("=")[0].strip())


def _reader_of(lines, target: str) -> str | None:
    """A value hoisted out of the equations (`_h3 = ...`, no comment): the variable of the
    first commented line that reads it."""
    import re

    if not re.fullmatch(r"_h\d+", target):
        return None
    use = re.compile(rf"\b{target}\b")
    for text in lines:
        code, sep, comment = text.partition("  # ")
        if sep and use.search(code.partition("=")[2]):
            return comment.strip() or None
    return None


def _equation(compiled, name):
    for var, text, span in getattr(compiled, "equation_texts", ()):
        if var == name:
            return text, span
    return None, None


def model_failure(compiled, exc, prefix: str) -> SimulationError:
    """The SimulationError `prefix: exc`, naming the equation whose generated code raised
    `exc` (with its source position) when it is one of the model's."""
    text = f"{prefix}: {str(exc) or type(exc).__name__}"
    name = _variable(compiled, exc)
    if name is None:
        return SimulationError(text)
    equation, span = _equation(compiled, name)
    what = f"the equation {equation}" if equation else f"the value of {name}"
    why = ""
    if getattr(exc, "pshev_zoo", False):  # support.division_by_zero: a zero branch
        why = (f"; the equation is solved for {name}, whose coefficient is 0 in this branch "
               "of an if-expression: pshev keeps one causalization for every mode, and "
               "this mode needs another (a mode-dependent causalization is not supported; "
               "docs/language.md)")
    return SimulationError(f"{text} in {what} (computing {name}){why}",
                           Span(*span) if span else None)
