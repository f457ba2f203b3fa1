"""BLT sorting: strongly connected components (Tarjan, networkx) of the matched dependency graph.

Equation j depends on equation i when j contains the unknown that i is matched to. The
components, in topological order, are the blocks: each is solved for its matched unknowns
after all blocks before it (ties broken by the lowest equation index, for stable output).
"""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx


@dataclass(frozen=True)
class SortedBlock:
    equations: tuple  # equation indices, ascending
    unknowns: tuple  # the unknowns matched to them, same order


def dependency_graph(incidence, match: dict) -> nx.DiGraph:
    row_of = {v: i for i, v in match.items()}
    graph = nx.DiGraph()
    graph.add_nodes_from(range(len(incidence)))
    graph.add_edges_from((row_of[v], j) for j, inc in enumerate(incidence) for v in inc
                         if v in row_of and row_of[v] != j)
    return graph


def sort_blocks(incidence, match: dict) -> tuple:
    """Blocks in evaluation order for a square system with perfect matching `match`."""
    graph = dependency_graph(incidence, match)
    condensed = nx.condensation(graph)
    members = nx.get_node_attributes(condensed, "members")
    order = nx.lexicographical_topological_sort(condensed, key=lambda c: min(members[c]))
    out = []
    for c in order:
        eqs = tuple(sorted(members[c]))
        out.append(SortedBlock(eqs, tuple(match[i] for i in eqs)))
    return tuple(out)
