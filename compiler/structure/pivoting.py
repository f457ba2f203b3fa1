"""Column choice for the dummy derivatives: Gaussian elimination with preference-ordered pivots.

Given a matrix with full row rank (rows: differentiated equations, columns: candidate
derivatives) and per column its preference group (stateSelect rank, fixed), `pick` chooses as
many columns as there are rows so that the square submatrix is nonsingular. Each step takes the
largest entry of the active rows among the free columns of the most preferred rank that has one
above tolerance, unless a column without a fixed start has one at least 1% as large (ties:
lowest row, then lowest column), and eliminates it.

The result is that of plain dense elimination, operation by operation, computed only where it
is read: rows are sparse {column: value} dicts and the largest entries sit in heaps (lazy
deletion); a chosen column is never updated again; the columns of a rank that the search has
not reached yet are brought up to date only when it does (the row operations are recorded and
replayed in order), so prefer-states of a long chain never fill in. When the fill has made the
active part crowded, the rest runs on a dense numpy array.
"""
from __future__ import annotations

import heapq
import math

import numpy as np

PIVOT_TOLERANCE = 1e-9  # relative to the largest entry: below it a pivot counts as zero
FIXED_PREFERENCE = 1e-2  # keep a fixed-start state unless the alternative pivot is this small
CROWDED = 1 / 32  # a step updating this share of the active part: continue dense
NONE = (0.0, math.inf, math.inf)  # no candidate: value 0


class Elimination:
    """The elimination state: sparse rows, heaps, the recorded row operations."""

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
        self.dense: DenseStage | None = None
        self.free_in_rank = {r: self.rank.count(r) for r in self.ranks}

    def run(self):
        chosen, pivots = [], []
        while self.active:
            pick = self.next_pivot()
            if pick is None:
                return None, None
            pivots.append(self.eliminate(*pick))
            chosen.append(pick[1])
        return chosen, pivots

    def next_pivot(self):
        """The pivot (row, col) chosen by preference, or None if the remaining rows are singular."""
        for rank in self.ranks:
            if rank > self.current:
                self.catch_up(rank)
            top, loose = (self.dense or self).candidates(rank)
            if top[0] <= self.tol:
                continue
            if loose[0] > max(self.tol, FIXED_PREFERENCE * top[0]):
                return loose[1], loose[2]
            return top[1], top[2]
        return None

    def candidates(self, rank) -> tuple:
        """((|value|, row, col) of the largest entry in `rank`, the same among unfixed columns)."""
        loose, fixed = self.top((rank, True)), self.top((rank, False))
        best = min(loose, fixed)  # ties: lowest row, then lowest column
        return (-best[0], best[1], best[2]), (-loose[0], loose[1], loose[2])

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

    def catch_up(self, rank) -> None:
        """Apply the row operations made so far, in order, to the columns of `rank`."""
        for r, targets in self.history:
            updates = [(j, v) for j, v in self.rows[r].items() if self.rank[j] == rank]
            if updates:
                self.apply(targets, updates, push=False)
        self.current = rank
        self.rebuild_heaps(rank)
        if self.dense is not None:
            self.dense.add_columns([j for j in sorted(self.free) if self.rank[j] == rank])

    def rebuild_heaps(self, rank) -> None:
        """The heaps of `rank` from the current values (after a replay)."""
        for loose in (True, False):
            self.heaps[rank, loose] = []
        for j in self.free:
            if self.rank[j] == rank:
                heap = self.heaps[rank, self.groups[j][1] == 0]
                heap.extend((-abs(self.rows[i][j]), i, j) for i in self.by_column.get(j, ())
                            if i in self.active)
        for loose in (True, False):
            heapq.heapify(self.heaps[rank, loose])

    def eliminate(self, r: int, c: int) -> float:
        """Take pivot (r, c): remove row r and column c, update the other rows; |pivot|."""
        if self.dense is not None:
            return self.dense.eliminate(r, c)
        self.take(r, c)
        pivot_row, pivot = self.rows[r], self.rows[r][c]
        targets = [(i, self.rows[i][c] / pivot) for i in sorted(self.by_column.pop(c, ()))
                   if i in self.active and self.rows[i].get(c, 0.0) != 0.0]
        self.history.append((r, targets))
        updates = [(j, v) for j, v in pivot_row.items()
                   if j in self.free and self.rank[j] <= self.current]
        self.apply(targets, updates)
        if len(targets) * len(updates) > CROWDED * len(self.active) * self.current_free_count():
            self.dense = DenseStage(self, self.current_free())
        return abs(float(pivot))

    def apply(self, targets, updates, push: bool = True) -> None:
        """row_i -= factor * pivot row, on the `updates` (column, pivot-row value) only."""
        for i, factor in targets:
            row = self.rows[i]
            for j, v in updates:
                value = row.get(j, 0.0) - factor * v
                row[j] = value
                self.by_column.setdefault(j, set()).add(i)
                if push:
                    self.push(i, j, value)

    def take(self, r: int, c: int) -> None:
        self.active.discard(r)
        self.free.discard(c)
        self.free_in_rank[self.rank[c]] -= 1

    def current_free_count(self) -> int:
        return sum(n for rank, n in self.free_in_rank.items() if rank <= self.current)

    def current_free(self) -> list:
        return sorted(j for j in self.free if self.rank[j] <= self.current)


class DenseStage:
    """The rest of an `Elimination` on a dense array: its active rows, the free columns of the
    ranks reached so far (each rank's columns in ascending order), in the same order of
    operations. Row operations are still recorded for the ranks not reached yet."""

    def __init__(self, elimination: Elimination, columns: list):
        self.e = elimination
        self.row_ids = sorted(elimination.active)
        self.position = {i: k for k, i in enumerate(self.row_ids)}
        self.live = np.ones(len(self.row_ids), bool)
        self.col_ids: list = []
        self.a = np.zeros((len(self.row_ids), 0))
        self.add_columns(columns)

    def add_columns(self, columns: list) -> None:
        rows = self.e.rows
        block = np.array([[rows[i].get(j, 0.0) for j in columns] for i in self.row_ids], float)
        self.a = np.hstack([self.a, block.reshape(len(self.row_ids), len(columns))])
        self.col_ids.extend(columns)

    def candidates(self, rank) -> tuple:
        in_rank = [k for k, j in enumerate(self.col_ids)
                   if j in self.e.free and self.e.rank[j] == rank]
        loose = [k for k in in_rank if self.e.groups[self.col_ids[k]][1] == 0]
        return self.best(in_rank), self.best(loose)

    def best(self, cols) -> tuple:
        """(|value|, row, col) of the largest entry (first in row-major order), or `NONE`."""
        rows = np.flatnonzero(self.live)
        if not len(rows) or not cols:
            return NONE
        sub = np.abs(self.a[np.ix_(rows, cols)])
        i, k = np.unravel_index(int(np.argmax(sub)), sub.shape)
        return float(sub[i, k]), self.row_ids[rows[i]], self.col_ids[cols[k]]

    def eliminate(self, r: int, c: int) -> float:
        e, a = self.e, self.a
        pr, pc = self.position[r], self.col_ids.index(c)
        e.take(r, c)
        self.live[pr] = False
        rows = np.flatnonzero(self.live)
        factors = a[rows, pc] / a[pr, pc]
        a[rows, :] -= np.outer(factors, a[pr, :])
        e.history.append((r, [(self.row_ids[k], float(f)) for k, f in zip(rows, factors)
                              if f != 0.0]))
        return abs(float(a[pr, pc]))


def pick(rows: list[dict], groups: list[tuple]):
    """(chosen column indices, |pivots|), or (None, None) if the rows are singular.

    `rows` are {column index: value}; `groups[j]` is (stateSelect rank, fixed) of column j."""
    return Elimination(rows, groups).run()
