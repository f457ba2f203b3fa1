"""Simulation results: arrays by variable name, CSV output, and run statistics."""
from __future__ import annotations

import difflib
import fnmatch
from dataclasses import dataclass, field

import numpy as np

from pshev_dsl.diagnostics import UsageError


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

    def lines(self) -> list[str]:
        out = [f"method: {self.method}", f"steps: {self.steps}",
               f"rhs calls: {self.rhs_calls}", f"jacobian evaluations: {self.jac_calls}",
               f"LU decompositions: {self.lu_decompositions}",
               f"state events: {self.state_events}", f"time events: {self.time_events}",
               f"output points: {self.output_points}",
               f"initialization: {self.init_iterations} Newton iterations"]
        out += [f"wall time {phase}: {sec:.4f} s" for phase, sec in self.wall.items()]
        out += [f"note: {n}" for n in self.notes]
        return out


class Result:
    """Trajectories at the output points: `res.time`, `res["inertia1.w"]`, `res.names`."""

    def __init__(self, time, names, values, stats: Stats | None = None, parameters=None,
                 columns=None):
        """values: one column per distinct trajectory; names[i] is column columns[i]
        (default: column i), so aliases of one variable share their column."""
        self.time = np.asarray(time, dtype=float)
        self.names = tuple(names)
        columns = tuple(range(len(self.names))) if columns is None else tuple(columns)
        width = max(columns) + 1 if columns else 0
        self.values = np.asarray(values, dtype=float).reshape(len(self.time), width)
        self.stats = stats or Stats()
        self.parameters = dict(parameters or {})
        self._index = dict(zip(self.names, columns))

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
        """Names matching any of the glob patterns (fnmatch, case-sensitive), in result order."""
        if not patterns:
            return self.names
        chosen = set()
        for pat in patterns:
            hits = [n for n in self.names if fnmatch.fnmatchcase(n, pat)]
            if not hits and pat != "time":
                raise UsageError(f"no variable matches '{pat}'")
            chosen.update(hits)
        return tuple(n for n in self.names if n in chosen)

    def to_csv(self, path, patterns=None) -> None:
        """Write "time" and the selected variables, one row per output point, to a path or
        an open text file."""
        names = self.select(patterns)
        cols = [self._index[n] for n in names]
        data = np.column_stack([self.time, self.values[:, cols]]) if cols else self.time[:, None]
        header = ",".join('"' + n.replace('"', '""') + '"' for n in ("time", *names))
        if hasattr(path, "write"):  # an open text file (the CLI's stdout)
            _write_rows(path, header, data)
            return
        with open(path, "w", encoding="utf-8", newline="") as f:
            _write_rows(f, header, data)


def _write_rows(f, header: str, data) -> None:
    f.write(header + "\n")
    for row in data.tolist():
        f.write(",".join(map(repr, row)) + "\n")
