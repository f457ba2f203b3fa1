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

import heapq
import math
from dataclasses import dataclass

import numpy as np
import sympy

from compiler.dae import DAE
from compiler.structure.causal import DummyChoice
from compiler.structure.derivatives import partials
from compiler.structure.report import names, structure_error
from compiler.structure.startpoint import start_point, to_float
from compiler.structure.system import System

DUMMY_RANK = {"never": 0, "avoid": 2, "default": 3, "prefer": 4, "always": 5}
DERIVATIVE_RANK = 1  # the antiderivative is itself a derivative symbol (der(x) as a state)
PIVOT_TOLERANCE = 1e-9  # relative to the largest entry: below it a pivot counts as zero
FIXED_PREFERENCE = 1e-2  # keep a fixed-start state unless the alternative pivot is this small
NONE = (0.0, math.inf, math.inf)  # an empty heap's top: no entry, value 0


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


class Elimination:
    """Gaussian elimination with preference-ordered full pivoting on a sparse matrix.

    Rows are {column: value} dicts. The pivot is the largest entry of the active rows among
    the free columns of the most preferred stateSelect rank that has one above tolerance (ties:
    lowest row, then lowest column), kept in one heap per (rank, fixed) with lazy deletion.
    The values are those of the dense elimination, operation by operation, but computed only
    where they are read: a chosen column is never updated again, and the columns of a rank
    that the pivot search has not reached yet are brought up to date (by replaying the row
    operations in order) only when it does; a chain of prefer-states never fills them in.
    """

    def __init__(self, rows: list[dict], groups: list[tuple]):
        self.rows = [dict(r) for r in rows]
        self.groups = groups
        self.rank = [g[0] for g in groups]
        self.active = set(range(len(rows)))
        self.free = set(range(len(groups)))
        self.by_column: dict = {}
        self.heaps: dict = {}
        for i, row in enumerate(self.rows):
            for j, v in row.items():
                self.by_column.setdefault(j, set()).add(i)
                self.push(i, j, v)
        largest = max((abs(v) for row in self.rows for v in row.values()), default=0.0)
        self.tol = PIVOT_TOLERANCE * max(1.0, largest)
        self.ranks = sorted(set(self.rank))
        self.current = self.ranks[0] if self.ranks else 0  # columns up to this rank are current
        self.history: list = []  # per step: (pivot row, [(row, factor), ...])

    def push(self, i: int, j: int, value: float) -> None:
        rank, fixed = self.groups[j]
        heapq.heappush(self.heaps.setdefault((rank, fixed == 0), []), (-abs(value), i, j))

    def top(self, key) -> tuple:
        """(-|value|, row, col) of the largest valid entry of a heap, or `NONE`."""
        heap = self.heaps.get(key, [])
        while heap:
            negative, i, j = heap[0]
            if i in self.active and j in self.free and abs(self.rows[i].get(j, 0.0)) == -negative:
                return heap[0]
            heapq.heappop(heap)
        return NONE

    def next_pivot(self):
        """The pivot (row, col) chosen by preference, or None if the remaining rows are singular."""
        for rank in self.ranks:
            if rank > self.current:
                self.catch_up(rank)
            loose = self.top((rank, True))
            best = min(loose, self.top((rank, False)))  # ties: lowest row, then lowest column
            if -best[0] <= self.tol:
                continue
            if -loose[0] > max(self.tol, FIXED_PREFERENCE * -best[0]):
                return loose[1], loose[2]
            return best[1], best[2]
        return None

    def catch_up(self, rank) -> None:
        """Apply the row operations made so far, in order, to the columns of `rank`."""
        for r, targets in self.history:
            updates = [(j, v) for j, v in self.rows[r].items() if self.rank[j] == rank]
            if updates:
                self.apply(targets, updates)
        self.current = rank

    def eliminate(self, r: int, c: int) -> float:
        """Take pivot (r, c): remove row r and column c, update the other rows; |pivot|."""
        self.active.discard(r)
        self.free.discard(c)
        pivot_row, pivot = self.rows[r], self.rows[r][c]
        targets = [(i, self.rows[i][c] / pivot) for i in sorted(self.by_column.pop(c, ()))
                   if i in self.active and self.rows[i].get(c, 0.0) != 0.0]
        self.history.append((r, targets))
        self.apply(targets, [(j, v) for j, v in pivot_row.items()
                             if j in self.free and self.rank[j] <= self.current])
        return abs(float(pivot))

    def apply(self, targets, updates) -> None:
        """row_i -= factor * pivot row, on the `updates` (column, pivot-row value) only."""
        for i, factor in targets:
            row = self.rows[i]
            for j, v in updates:
                value = row.get(j, 0.0) - factor * v
                row[j] = value
                self.by_column.setdefault(j, set()).add(i)
                self.push(i, j, value)

    def run(self):
        chosen, pivots = [], []
        while self.active:
            pick = self.next_pivot()
            if pick is None:
                return None, None
            pivots.append(self.eliminate(*pick))
            chosen.append(pick[1])
        return chosen, pivots


def pick_sparse(rows: list[dict], groups: list[tuple]):
    """Column indices making a nonsingular square submatrix, by preference; None if none does.

    `rows` are {column index: value}; `groups[j]` is (stateSelect rank, fixed) of column j."""
    return Elimination(rows, groups).run()


def pick_columns(a: np.ndarray, groups: list[tuple]):
    """`pick_sparse` for a dense matrix."""
    rows = [{j: float(v) for j, v in enumerate(row) if v != 0.0} for row in np.asarray(a, float)]
    return pick_sparse(rows, groups)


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
        chosen, pivots = pick_sparse(numeric(matrix, self.point), groups)
        if chosen is None:
            chosen, pivots = pick_sparse(numeric(matrix, perturbed(self.point, system.unknowns)),
                                         groups)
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
