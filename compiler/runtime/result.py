"""Simulation results: arrays by variable name, CSV output, and run statistics."""
from __future__ import annotations

import difflib
import functools
import re
from dataclasses import dataclass, field

import numpy as np

from pshev_dsl.diagnostics import UsageError


def matches(name: str, pattern: str) -> bool:
    """Glob matching of variable names: `*` any text, `?` one character, and everything else
    literal, brackets too (`J[4].w` is the element, `J[*].w` every element; case-sensitive)."""
    return name == pattern or _glob(pattern).fullmatch(name) is not None


@functools.lru_cache(maxsize=256)
def _glob(pattern: str):
    return re.compile("".join(".*" if c == "*" else "." if c == "?" else re.escape(c)
                              for c in pattern), re.DOTALL)


class UnknownVariable(UsageError, KeyError):
    """A result was asked for a variable it does not hold."""

    def __str__(self) -> str:
        return self.message


@dataclass
class Stats:
    method: str = ""
    steps: int = 0
    rhs_calls: int = 0
    jac_calls: int = 0
    lu_decompositions: int = 0
    output_points: int = 0
    state_events: int = 0
    time_events: int = 0
    init_iterations: int = 0
    init_residual_calls: int = 0
    wall: dict = field(default_factory=dict)  # phase -> seconds
    notes: list = field(default_factory=list)  # what the runtime noticed (stiffness, ...)
    partial: bool = False  # the run failed: the result holds the rows before the failure
    backend: str = ""  # what runs DOPRI5 natively: "C (cc)" or "numba" ('' for scipy)
    event_loop: str = ""  # hybrid models: "C" (runtime/c/hybrid.c) or why Python runs it
    time_events_c: int = 0  # of time_events: those the C event loop handled
    state_events_c: int = 0  # of state_events: those the C event loop handled

    def lines(self) -> list[str]:
        out = [f"method: {self.method}" + (f" ({self.backend})" if self.backend else ""),
               f"steps: {self.steps}",
               f"rhs calls: {self.rhs_calls}", f"jacobian evaluations: {self.jac_calls}",
               f"LU decompositions: {self.lu_decompositions}",
               f"state events: {self.state_events}"
               + (f" ({self.state_events_c} in C)" if self.event_loop == "C" else ""),
               f"time events: {self.time_events}"
               + (f" ({self.time_events_c} in C)" if self.event_loop == "C" else ""),
               f"output points: {self.output_points}",
               f"initialization: {self.init_iterations} Newton iterations"]
        if self.event_loop:
            out.append(f"event loop: {self.event_loop}")
        out += [f"wall time {phase}: {sec:.4f} s" for phase, sec in self.wall.items()]
        out += [f"note: {n}" for n in self.notes]
        return out


class Result:
    """Trajectories at the output points: `res.time`, `res["inertia1.w"]`, `res.names`."""

    def __init__(self, time, names, values, stats: Stats | None = None, parameters=None,
                 columns=None, units=None, descriptions=None):
        """values: one column per distinct trajectory; names[i] is column columns[i]
        (default: column i), so aliases of one variable share their column. `units` and
        `descriptions` map names to the declarations' unit and text (api.Model.simulate
        fills them; result files carry them)."""
        self.time = np.asarray(time, dtype=float)
        self.names = tuple(names)
        columns = tuple(range(len(self.names))) if columns is None else tuple(columns)
        width = max(columns) + 1 if columns else 0
        self.values = np.asarray(values, dtype=float).reshape(len(self.time), width)
        self.stats = stats or Stats()
        self.parameters = dict(parameters or {})
        self._index = dict(zip(self.names, columns))
        self.units = dict(units or {})
        self.descriptions = dict(descriptions or {})

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        i = self._index.get(name)
        if i is None:
            if name in self.parameters:
                return np.full(len(self.time), self.parameters[name])
            close = difflib.get_close_matches(name, self.names, n=3)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            raise UnknownVariable(f"the result has no variable '{name}'{hint}")
        return self.values[:, i]

    def __contains__(self, name) -> bool:
        return name == "time" or name in self._index

    def __len__(self) -> int:
        return len(self.time)

    def select(self, patterns=None) -> tuple:
        """Names matching any of the patterns (`matches`), in result order."""
        if not patterns:
            return self.names
        chosen = set()
        for pat in patterns:
            hits = [n for n in self.names if matches(n, pat)]
            if not hits and pat != "time":
                raise UsageError(f"no variable matches '{pat}'")
            chosen.update(hits)
        return tuple(n for n in self.names if n in chosen)

    def save(self, path, patterns=None, descriptions=None) -> None:
        """Write the result to `path`: `.csv` (to_csv, and the units of its variables in the
        sidecar `X.units.csv`, compiler/runtime/resultfiles.py) or `.mat` (the
        Dymola/OpenModelica layout, compiler/runtime/matfile.py; `descriptions` maps names to
        their text, 'text [unit]' as Dymola writes it; default: the result's own)."""
        suffix = str(path).lower().rsplit(".", 1)[-1] if "." in str(path) else ""
        if suffix == "mat":
            from compiler.runtime import matfile
            texts = self.described() if descriptions is None else descriptions
            matfile.write(self, path, patterns, texts)
        elif suffix == "csv":
            from compiler.runtime import resultfiles
            self.to_csv(path, patterns)
            resultfiles.write_units(path, self.select(patterns), self.units)
        else:
            raise UsageError(f"cannot write '{path}': the name must end in .csv or .mat")

    def described(self) -> dict:
        """{name: 'text [unit]'}: the descriptions with the units in brackets (Dymola's
        convention in the .mat `description` matrix)."""
        out = {}
        for n in set(self.descriptions) | set(self.units):
            text, unit = self.descriptions.get(n, ""), self.units.get(n, "")
            if unit and not text.endswith(f"[{unit}]"):
                text = f"{text} [{unit}]" if text else f"[{unit}]"
            out[n] = text
        return out

    def plot(self, *patterns, out=None, title=None):
        """A matplotlib Figure of the variables matching the glob patterns against time: one
        axis per unit, the axes sharing time (compiler/runtime/plot.py); saved to `out`
        (PNG, SVG, PDF by its suffix) if given."""
        from compiler.runtime import plot
        fig = plot.figure(self, patterns, title=title)
        if out is not None:
            plot.save(fig, out)
        return fig

    def __repr__(self) -> str:
        span = f"t = {self.time[0]:g} .. {self.time[-1]:g}" if len(self.time) else "no points"
        partial = ", partial" if self.stats.partial else ""
        return (f"<Result: {len(self.time)} points, {span}, {len(self.names)} variables, "
                f"{len(self.parameters)} parameters, method {self.stats.method or '?'}"
                f"{partial}>")

    def _repr_html_(self) -> str:
        """A table (each variable's unit, first, last, smallest and largest value) and, for a
        result of up to PLOT_VARIABLES variables, their figure as an inline PNG (notebooks)."""
        from compiler.runtime.tables import html_table
        rows = [(n, self.units.get(n, ""), *_summary(self[n])) for n in self.names[:HTML_ROWS]]
        more = len(self.names) - len(rows)
        table = html_table(repr(self), ("variable", "unit", "first", "last", "min", "max"),
                           rows, more)
        if not (0 < len(self.names) <= PLOT_VARIABLES and len(self.time)):
            return table
        from compiler.runtime import plot
        return table + plot.inline_png(plot.figure(self, ()))

    def to_csv(self, path, patterns=None) -> None:
        """Write "time" and the selected variables, one row per output point, to a path or
        an open text file."""
        names = self.select(patterns)
        cols = [self._index[n] for n in names]
        header = ",".join('"' + n.replace('"', '""') + '"' for n in ("time", *names))
        if hasattr(path, "write"):  # an open text file (the CLI's stdout)
            _write_rows(path, header, self.time, self.values, cols, text=True)
            return
        with open(path, "wb") as f:
            _write_rows(f, header, self.time, self.values, cols, text=False)


HTML_ROWS = 200  # variables shown by _repr_html_
PLOT_VARIABLES = 12  # a result with more variables shows only its table in a notebook


def _summary(v) -> tuple:
    if not len(v):
        return ("", "", "", "")
    return tuple(f"{x:.6g}" for x in (v[0], v[-1], np.min(v), np.max(v)))


CSV_CHUNK = 1 << 16  # values formatted at a time: bounds the memory of writing a large result


def _write_rows(f, header: str, time, values, cols: list, text: bool) -> None:
    """The header, then one line per output point: each number as its shortest round-trip
    digits (orjson's, else Python's repr: the same values, `0.000099` or `9.9e-05`),
    in chunks of rows."""
    width = 1 + len(cols)
    step = max(1, CSV_CHUNK // width)
    f.write(header + "\n" if text else (header + "\n").encode("utf-8"))
    for i in range(0, len(time), step):
        rows = slice(i, i + step)
        block = (np.column_stack([time[rows], values[rows][:, cols]]) if cols
                 else time[rows, None])
        out = _rows_text(block)
        f.write(out.decode("ascii") if text else out)


def _rows_text(block) -> bytes:
    """Lines "x,y,...\n" of a 2-D float array."""
    if _orjson is not None and np.isfinite(block).all():  # orjson writes NaN/inf as null
        body = _orjson.dumps(np.ascontiguousarray(block, dtype=np.float64),
                             option=_orjson.OPT_SERIALIZE_NUMPY)
        return body[2:-2].replace(b"],[", b"\n") + b"\n"
    return "".join(",".join(map(repr, row)) + "\n" for row in block.tolist()).encode("ascii")


try:  # a fast shortest round-trip float formatter (Ryu, in Rust): 10x Python's repr
    import orjson as _orjson
except ImportError:  # pragma: no cover -- a dependency; without it repr writes the same values
    _orjson = None
