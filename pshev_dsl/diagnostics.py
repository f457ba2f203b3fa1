"""Diagnostics: source spans, the one exception family, and `file:line:col: error:` rendering.

Every user mistake anywhere in the pipeline is raised as a `PshevError` (or a subclass) with a
`Span`; the CLI renders it with `render()` and exits with status 2. Source texts are registered
here by the parser so that a message can quote the offending line with a caret.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

_SOURCES: dict[str, str] = {}


@dataclass(frozen=True)
class Span:
    """A position in a source file; lines and columns count from 1."""

    file: str
    line: int
    col: int
    end_line: int = 0
    end_col: int = 0

    def __str__(self) -> str:
        return f"{display_path(self.file)}:{self.line}:{self.col}"


def display_path(file: str) -> str:
    """A file name as a person wants to read it: relative to the working folder if inside it."""
    if not os.path.isabs(file):
        return file
    try:
        rel = os.path.relpath(file)
    except ValueError:
        return file
    return file if rel.startswith("..") else rel


def register_source(path: str, text: str) -> None:
    """Remember a file's text so that messages can quote its lines."""
    _SOURCES[path] = text


def source_line(span: Span) -> str | None:
    """The text of the span's line, with bytes that are not UTF-8 and control characters
    shown as '?' (a message must print even for a binary file), or None if unknown."""
    text = _SOURCES.get(span.file)
    if text is None:
        try:
            with open(span.file, encoding="utf-8", errors="replace", newline="") as f:
                text = f.read()
        except (OSError, ValueError):
            return None
        _SOURCES[span.file] = text
    lines = text.split("\n")  # as the lexer counts lines (not splitlines: \f, \v, \x85)
    if 1 <= span.line <= len(lines):
        return _printable(lines[span.line - 1].rstrip("\r"))
    return None


def _printable(line: str) -> str:
    return "".join(c if c == "\t" or c.isprintable() else "?" for c in line)


class PshevError(Exception):
    """A mistake in the user's model or request; never a bug of ours."""

    kind = "error"

    def __init__(self, message: str, span: Span | None = None, notes: tuple[str, ...] = ()):
        super().__init__(message)
        self.message = message
        self.span = span
        self.notes = tuple(notes)

    def render(self) -> str:
        head = f"{self.span}: " if self.span else "pshev: "
        out = [f"{head}{self.kind}: {self.message}"]
        if self.span is not None:
            line = source_line(self.span)
            if line is not None:
                out.append("  " + line.replace("\t", " "))
                width = 1
                if self.span.end_line == self.span.line and self.span.end_col > self.span.col:
                    width = self.span.end_col - self.span.col
                out.append("  " + " " * (self.span.col - 1) + "^" + "~" * (width - 1))
        out.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(out)


class ParseError(PshevError):
    """Syntax errors."""


class NameLookupError(PshevError):
    """Unknown classes, components, functions or imports."""


class ModifierError(PshevError):
    """Modifiers naming nothing, or of the wrong kind."""


class ConnectError(PshevError):
    """Connecting incompatible connectors, or non-connectors."""


class ArraySizeError(PshevError):
    """Array dimensions that do not agree."""


class TypeMismatchError(PshevError):
    """Expressions of the wrong kind (e.g. a Real where a Boolean is needed)."""


class LimitError(PshevError):
    """Numbers a Real cannot hold, and sizes past what pshev can build (arrays, ranges)."""


class StructureError(PshevError):
    """Over- or under-determined or structurally singular equation systems."""


class InitializationError(PshevError):
    """Inconsistent or ill-posed initial value problems."""


class SimulationError(PshevError):
    """Failures at run time: non-convergence, assertion failures, chattering."""


class UsageError(PshevError):
    """Bad command-line or API requests."""
