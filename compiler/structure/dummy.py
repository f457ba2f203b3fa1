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
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy

from compiler.dae import DAE
from compiler.structure.causal import DummyChoice
from compiler.structure.report import names, structure_error
from compiler.structure.startpoint import start_point, to_float
from compiler.structure.system import System

DUMMY_RANK = {"never": 0, "avoid": 2, "default": 3, "prefer": 4, "always": 5}
DERIVATIVE_RANK = 1  # the antiderivative is itself a derivative symbol (der(x) as a state)
PIVOT_TOLERANCE = 1e-9  # relative to the largest entry: below it a pivot counts as zero
FIXED_PREFERENCE = 1e-2  # keep a fixed-start state unless the alternative pivot is this small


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


def jacobian(system: System, rows, columns) -> list[list]:
    """Symbolic d residual / d column (sparse: only for columns in the row's incidence)."""
    out = []
    for r in rows:
        residual, inc = system.equations[r].residual, system.incidence[r]
        out.append([sympy.diff(residual, c) if c in inc else sympy.Integer(0) for c in columns])
    return out


def numeric(matrix, point) -> np.ndarray:
    values = [[to_float(e.xreplace(point), {}) if e != 0 else 0.0 for e in row] for row in matrix]
    array = np.array([[v if v is not None else np.nan for v in row] for row in values], float)
    return np.nan_to_num(array, nan=0.0, posinf=0.0, neginf=0.0)


def best(a: np.ndarray, rows, cols):
    """(|pivot|, row, col) of the largest entry in the submatrix, or (0, None, None)."""
    if not rows or not cols:
        return 0.0, None, None
    sub = np.abs(a[np.ix_(rows, cols)])
    i, j = np.unravel_index(int(np.argmax(sub)), sub.shape)
    return float(sub[i, j]), rows[i], cols[j]


def next_pivot(a, rows, free, groups, tol):
    """The pivot (row, col) chosen by preference, or None if the remaining rows are singular."""
    for rank in sorted({g[0] for g in groups}):
        in_rank = [c for c in free if groups[c][0] == rank]
        top, r, c = best(a, rows, in_rank)
        if top <= tol:
            continue
        loose, rl, cl = best(a, rows, [c for c in in_rank if groups[c][1] == 0])
        if loose > max(tol, FIXED_PREFERENCE * top):
            return rl, cl
        return r, c
    return None


def pick_columns(a: np.ndarray, groups: list[tuple]):
    """Column indices making a nonsingular square submatrix, by preference; None if none does."""
    a = a.copy()
    rows, free = list(range(a.shape[0])), list(range(a.shape[1]))
    tol = PIVOT_TOLERANCE * max(1.0, float(np.abs(a).max(initial=0.0)))
    chosen, pivots = [], []
    while rows:
        pick = next_pivot(a, rows, free, groups, tol)
        if pick is None:
            return None, None
        r, c = pick
        rows.remove(r)
        free.remove(c)
        if rows:
            a[rows, :] -= np.outer(a[rows, c] / a[r, c], a[r, :])
        chosen.append(c)
        pivots.append(abs(float(a[r, c])))
    return chosen, pivots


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
        chosen, pivots = pick_columns(numeric(matrix, self.point), groups)
        if chosen is None:
            chosen, pivots = pick_columns(numeric(matrix, perturbed(self.point, system.unknowns)),
                                          groups)
        if chosen is None:
            raise self.singular(rows, columns)
        static = all(matrix[i][j].free_symbols <= system.parameters
                     for i in range(len(rows)) for j in chosen)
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
