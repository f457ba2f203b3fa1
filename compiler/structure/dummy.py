"""Dummy-derivative state selection (Mattsson & Soederlind 1993) after Pantelides.

Level by level, from the highest derivatives down: the differentiated equations `h` of the
current level and the candidate derivatives `z` give the Jacobian dh/dz; as many columns as `h`
has rows are chosen so that the square submatrix is nonsingular, and those derivatives become
algebraic ("dummies"). The next level takes the equations `h` came from and the antiderivatives
of the chosen columns. Column preference: derivatives whose antiderivative has
stateSelect=never, then antiderivatives that are derivative symbols themselves, then avoid,
default, prefer, always; within one stateSelect rank, variables without a fixed start first
(unless their best pivot is under 1% of the best); then the largest pivot. The choice is static
when the chosen pivots depend only on parameters; otherwise it is made once with the Jacobian at
the start values (parameter defaults and start values) and stays fixed for the run.
The Jacobian is sparse (partials of each equation w.r.t. its incident candidates only) and the
columns are chosen by the elimination in pivoting.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy

from compiler.dae import DAE
from compiler.structure.causal import DummyChoice
from compiler.structure.derivatives import partials
from compiler.structure.pivoting import pick
from compiler.structure.report import names, structure_error
from compiler.structure.startpoint import start_point, to_float
from compiler.structure.system import System

DUMMY_RANK = {"never": 0, "avoid": 2, "default": 3, "prefer": 4, "always": 5}
DERIVATIVE_RANK = 1  # the antiderivative is itself a derivative symbol (der(x) as a state)


@dataclass(frozen=True)
class StateSelection:
    states: tuple  # Symbols integrated by the solver
    derivatives: tuple  # their derivative symbols, same order
    dummies: tuple  # derivative symbols made algebraic
    choices: tuple  # DummyChoice per coupled group of differentiated equations


def priority(system: System, column) -> tuple:
    """(stateSelect rank, fixed) of the antiderivative of `column`; lower becomes dummy first."""
    var = system.attributes.get(system.antiderivative[column])
    if var is None:
        return (DERIVATIVE_RANK, 0)
    return (DUMMY_RANK.get(var.state_select, 3), int(bool(var.fixed)))


def components(rows, incidence, columns: set) -> list[tuple[list, list]]:
    """Split rows into groups that share candidate columns: [(rows, columns), ...]."""
    parent = {r: r for r in rows}

    def find(r):
        while parent[r] != r:
            parent[r] = parent[parent[r]]
            r = parent[r]
        return r

    owner: dict = {}
    for r in rows:
        for c in incidence[r] & columns:
            if c in owner:
                parent[find(r)] = find(owner[c])
            else:
                owner[c] = r
    groups: dict = {}
    for r in rows:
        groups.setdefault(find(r), ([], set()))[0].append(r)
    for c, r in owner.items():
        groups[find(r)][1].add(c)
    return [(rs, sorted(cs, key=lambda s: s.name)) for rs, cs in groups.values()]


def jacobian(system: System, rows, columns) -> list[dict]:
    """Symbolic d residual / d column, sparse: per row {column index: nonzero expr}, computed
    only for the columns in the row's incidence."""
    index = {c: j for j, c in enumerate(columns)}
    out = []
    for r in rows:
        incident = [c for c in system.incidence[r] if c in index]
        derivatives = partials(system.equations[r].residual, incident)
        out.append({index[c]: derivatives[c] for c in incident if derivatives[c] != 0})
    return out


def entry_value(expr, point) -> float:
    """An entry at the point; what cannot be evaluated, or is not finite, counts as 0."""
    value = to_float(expr.xreplace(point), {})
    return value if value is not None and math.isfinite(value) else 0.0


def numeric(matrix: list[dict], point) -> list[dict]:
    return [{j: entry_value(e, point) for j, e in row.items()} for row in matrix]


def pick_columns(a: np.ndarray, groups: list[tuple]):
    """`pivoting.pick` for a dense matrix: (chosen column indices, |pivots|) or (None, None)."""
    rows = [{j: float(v) for j, v in enumerate(row) if v != 0.0} for row in np.asarray(a, float)]
    return pick(rows, groups)


def perturbed(point: dict, symbols) -> dict:
    """A generic point near the start (for start values that make every pivot vanish)."""
    rng = np.random.default_rng(1993)
    out = dict(point)
    for s in symbols:
        out[s] = sympy.Float(float(point.get(s, 0.0)) + rng.uniform(0.3, 0.9))
    return out


class Selector:
    def __init__(self, system: System, dae: DAE):
        self.system = system
        self.dae = dae
        self._point = None

    @property
    def point(self) -> dict:
        if self._point is None:
            derivs = [d for d in self.system.derivative.values()]
            self._point = start_point(self.dae, self.system.attributes, derivs)
        return self._point

    def choose(self, rows, columns) -> DummyChoice:
        system = self.system
        matrix = jacobian(system, rows, columns)
        groups = [priority(system, c) for c in columns]
        chosen, pivots = pick(numeric(matrix, self.point), groups)
        if chosen is None:
            chosen, pivots = pick(numeric(matrix, perturbed(self.point, system.unknowns)), groups)
        if chosen is None:
            raise self.singular(rows, columns)
        taken = set(chosen)
        static = all(e.free_symbols <= system.parameters
                     for row in matrix for j, e in row.items() if j in taken)
        return DummyChoice(tuple(system.equations[r] for r in rows), tuple(columns),
                           tuple(columns[j] for j in chosen), static, tuple(pivots))

    def singular(self, rows, columns):
        eqs = [self.system.equations[r] for r in rows]
        return structure_error(
            "index reduction failed: the differentiated equations are singular with respect to "
            f"the derivatives {names(columns)}", eqs, columns, self.system.attributes)

    def level(self, rows, candidates) -> list[DummyChoice]:
        cand = set(candidates)
        out = []
        for rs, cs in components(rows, self.system.incidence, cand):
            if len(cs) < len(rs):
                raise self.singular(rs, cs)
            out.append(self.choose(rs, cs))
        return out


def select_states(system: System, dae: DAE) -> StateSelection:
    """Choose dummy derivatives on an index-reduced system; the states are what is left."""
    selector = Selector(system, dae)
    differentiated = {p for p in system.parents if p is not None}
    g = [i for i in range(len(system.equations)) if i not in differentiated]
    z = [u for u in system.unknowns if system.highest(u)]
    choices = []
    while True:
        h = [i for i in g if system.parents[i] is not None]
        if not h:
            break
        level = selector.level(h, [v for v in z if v in system.antiderivative])
        choices.extend(level)
        g = [system.parents[i] for i in h]
        z = [system.antiderivative[v] for c in level for v in c.dummies]
    dummies = tuple(d for c in choices for d in c.dummies)
    states, derivatives = final_states(system, set(dummies))
    return StateSelection(states, derivatives, dummies, tuple(choices))


def final_states(system: System, dummies: set) -> tuple[tuple, tuple]:
    """Every symbol whose derivative is still an unknown and that is not a dummy itself."""
    states, derivatives = [], []
    for s in system.unknowns:
        d = system.derivative.get(s)
        if d is not None and d not in dummies and s not in dummies:
            states.append(s)
            derivatives.append(d)
    return tuple(states), tuple(derivatives)
