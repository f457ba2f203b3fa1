"""Maximum bipartite matching (networkx Hopcroft-Karp), the balance check and its diagnostics.

Rows are equations, columns unknowns. The balance check matches equations to variable
*families* (a variable together with its derivatives: the derivative of a state is matched in
place of the state), so it holds before index reduction. Imbalance and structural singularity
are reported Dulmage-Mendelsohn style: the unmatched rows or columns of a maximum matching and
what they reach along alternating paths.
"""
from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Iterable, Sequence

import networkx as nx
from networkx.algorithms.bipartite import hopcroft_karp_matching

from compiler.structure.report import names, structure_error
from compiler.structure.system import System, equation_text

SHOWN = 4  # equations quoted in a message; the notes list all


@contextmanager
def recursion_limit(depth: int):
    """networkx's Hopcroft-Karp recurses along augmenting paths, which can be long in chains."""
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, depth))
    try:
        yield
    finally:
        sys.setrecursionlimit(old)


def maximum_matching(rows: Sequence[Iterable], columns: Sequence) -> dict:
    """A maximum matching: row index -> column (only matched rows appear).

    The edges go in in row order and, per row, in column order, so that the matching does not
    depend on the iteration order of the rows' sets (string hashing differs per process)."""
    m = len(rows)
    column_index = {c: m + j for j, c in enumerate(columns)}
    graph = nx.Graph()
    graph.add_nodes_from(range(m + len(columns)))
    graph.add_edges_from((i, j) for i, row in enumerate(rows)
                         for j in sorted(column_index[c] for c in row if c in column_index))
    with recursion_limit(2 * (m + len(columns)) + 1000):
        matched = hopcroft_karp_matching(graph, top_nodes=range(m))
    return {i: columns[matched[i] - m] for i in range(m) if i in matched}


def column_rows(rows: Sequence[Iterable]) -> dict:
    out: dict = {}
    for i, row in enumerate(rows):
        for c in row:
            out.setdefault(c, []).append(i)
    return out


def reach_from_rows(start, rows, match: dict) -> tuple[list, list]:
    """Rows and columns reachable from unmatched `start` rows (row -> any column -> its row)."""
    row_of = {c: i for i, c in match.items()}
    seen_rows, seen_cols, stack = list(start), [], list(start)
    visited_rows, visited_cols = set(start), set()
    while stack:
        for c in sorted(rows[stack.pop()], key=str):
            if c in visited_cols:
                continue
            visited_cols.add(c)
            seen_cols.append(c)
            i = row_of.get(c)
            if i is not None and i not in visited_rows:
                visited_rows.add(i)
                seen_rows.append(i)
                stack.append(i)
    return seen_rows, seen_cols


def reach_from_columns(start, rows, match: dict) -> tuple[list, list]:
    """Rows and columns reachable from unmatched `start` columns (column -> any row -> its column)."""
    by_column = column_rows(rows)
    seen_cols, seen_rows, stack = list(start), [], list(start)
    visited_cols, visited_rows = set(start), set()
    while stack:
        for i in by_column.get(stack.pop(), ()):
            if i in visited_rows:
                continue
            visited_rows.add(i)
            seen_rows.append(i)
            c = match.get(i)
            if c is not None and c not in visited_cols:
                visited_cols.add(c)
                seen_cols.append(c)
                stack.append(c)
    return sorted(seen_rows), seen_cols


def shift_free_column(u, rows, match: dict, better) -> object:
    """Along an alternating path from unmatched column u, make a `better` column the unmatched
    one instead (same matching size); return the column now unmatched."""
    by_column = column_rows(rows)
    parent, queue = {u: None}, [u]
    while queue:
        col = queue.pop(0)
        for i in by_column.get(col, ()):
            c = match.get(i)
            if c is None or c in parent:
                continue
            parent[c] = (i, col)
            if better(c):
                return flip_columns(c, parent, match)
            queue.append(c)
    return u


def flip_columns(end, parent: dict, match: dict):
    node = end
    while parent[node] is not None:
        i, previous = parent[node]
        match[i] = previous
        node = previous
    return end


def shift_free_row(r, rows, match: dict) -> int:
    """Along an alternating path from unmatched row r, leave the latest equation unmatched."""
    row_of = {c: i for i, c in match.items()}
    parent, queue, last = {r: None}, [r], r
    while queue:
        i = queue.pop(0)
        for c in rows[i]:
            j = row_of.get(c)
            if j is None or j in parent:
                continue
            parent[j] = (c, i)
            last = max(last, j)
            queue.append(j)
    node = last
    match.pop(last, None)
    while parent[node] is not None:
        c, previous = parent[node]
        match[previous] = c
        node = previous
    return last


def quote(equations, indices) -> str:
    shown = [f"`{equation_text(equations[i])}`" for i in indices[:SHOWN]]
    more = len(indices) - SHOWN
    return ", ".join(shown) + (f" and {more} more" if more > 0 else "")


def check_balance(system: System, counts: tuple[int, int] | None = None) -> None:
    """Raise StructureError unless equations and variable families match one to one.

    `counts` (equations, unknowns) are the figures quoted to the user (the flat model's, before
    alias elimination removed equal numbers of both); by default the system's own.
    """
    rows = [{system.base(s) for s in inc} for inc in system.incidence]
    columns = system.variables
    match = maximum_matching(rows, columns)
    n_eq, n_var = counts or (len(rows), len(columns))
    if len(rows) < len(columns):
        raise under_determined(system, rows, match, n_eq, n_var)
    if len(rows) > len(columns):
        raise over_determined(system, rows, match, n_eq, n_var)
    if len(match) < len(rows):
        raise singular(system, rows, match)


def unmatched_columns(columns, match: dict) -> list:
    used = set(match.values())
    return [c for c in columns if c not in used]


def under_determined(system: System, rows, match, n_eq: int, n_var: int):
    algebraic = lambda c: c not in system.derivative  # noqa: E731 - name those before states
    free = [c if algebraic(c) else shift_free_column(c, rows, match, algebraic)
            for c in unmatched_columns(system.variables, match)]
    eqs, cols = reach_from_columns(free, rows, match)
    return structure_error(
        f"the model is under-determined: {n_eq} equations for {n_var} unknowns; "
        f"nothing determines {names(free)}",
        [system.equations[i] for i in eqs], cols, system.attributes)


def over_determined(system: System, rows, match, n_eq: int, n_var: int):
    extra = sorted(shift_free_row(i, rows, match)
                   for i in [i for i in range(len(rows)) if i not in match])
    eqs, cols = reach_from_rows(extra, rows, match)
    return structure_error(
        f"the model is over-determined: {n_eq} equations for {n_var} unknowns; "
        f"redundant (or contradictory): {quote(system.equations, extra)}",
        [system.equations[i] for i in eqs], cols, system.attributes)


def singular(system: System, rows, match, columns=None):
    return singular_error(system.equations, rows, match,
                          system.variables if columns is None else columns, system.attributes)


def singular_error(equations, rows, match, columns, attributes):
    """Balanced but without a perfect matching: name the over- and under-determined subsets."""
    extra = [i for i in range(len(rows)) if i not in match]
    eqs, cols = reach_from_rows(extra[:1], rows, match)
    free = unmatched_columns(columns, match)
    unknowns = f"{len(cols)} unknown{'' if len(cols) == 1 else 's'}"
    these = "the equation" if len(eqs) == 1 else f"the {len(eqs)} equations"
    involve = "involves" if len(eqs) == 1 else "involve"
    only = f"only {unknowns} ({names(cols)})" if cols else "no unknown"
    message = (f"the model is structurally singular: {these} {quote(equations, eqs)} "
               f"{involve} {only}, while nothing determines {names(free)}")
    return structure_error(message, [equations[i] for i in eqs], cols + free, attributes)


def perfect_matching(equations, rows: Sequence[Iterable], columns: Sequence, attributes) -> dict:
    """Row index -> column for a square system; StructureError if it is singular."""
    match = maximum_matching(rows, columns)
    if len(match) < len(rows) or len(rows) != len(columns):
        raise singular_error(equations, rows, match, columns, attributes)
    return match
