"""Connection sets: potentials equal, flows summing to zero, unconnected flows zero.

Each `connect(a, b)` written in an instance L pairs the scalar leaves of two connectors. A flow
leaf is an element (symbol, inside) where `inside` says whether its connector belongs to a
component of L (sign +1) or is one of L's own connectors (sign -1), as in Modelica 9.2. Sets
that share an element are merged; a flow variable whose inside element is in no set is zero.
"""
from __future__ import annotations

import numpy as np
import sympy

from pshev_dsl.diagnostics import ConnectError

from .equations import source_text
from .flatmodel import FlatEquation


class _UnionFind:
    def __init__(self):
        self.parent: dict = {}
        self.first_span: dict = {}

    def find(self, x):
        root = x
        while self.parent.setdefault(root, root) != root:
            root = self.parent[root]
        while self.parent[x] != root:
            self.parent[x], x = root, self.parent[x]
        return root

    def union(self, a, b, span):
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[rb] = ra
        self.first_span.setdefault(ra, span)

    def groups(self) -> list:
        out: dict = {}
        for x in self.parent:
            out.setdefault(self.find(x), []).append(x)
        return list(out.values())


def leaves(node, prefix: str = "") -> list:
    """(relative name, Node) of every scalar built-in inside a connector instance."""
    if node.is_array:
        out = []
        for idx in np.ndindex(node.elements.shape):
            tag = "[" + ",".join(str(i + 1) for i in idx) + "]"
            out.extend(leaves(node.elements[idx], prefix + tag))
        return out
    if node.builtin is not None:
        return [(prefix, node)]
    out = []
    for child in node.all_children():
        name = child.path.rsplit(".", 1)[-1]
        out.extend(leaves(child, f"{prefix}.{name}" if prefix else name))
    return out


def connection_equations(connections: list, flow_nodes: list) -> list:
    """Equations of all connection sets plus `f = 0` for unconnected flow variables."""
    potentials, flows = _UnionFind(), _UnionFind()
    texts: dict = {}
    for a, b, level, eq in connections:
        for na, nb in _pairs(a, b, eq):
            _connect_pair(na, nb, level, eq, potentials, flows)
        texts[id(eq)] = source_text(eq.span)
    out = []
    for group in potentials.groups():
        group.sort(key=lambda s: s.name)
        first = group[0]
        for other in group[1:]:
            out.append(FlatEquation(first, other, f"connect: {first} = {other}", "", None))
    connected_inside = set()
    for group in flows.groups():
        terms = [sym if inside else -sym for sym, inside in group]
        connected_inside.update(sym for sym, inside in group if inside)
        names = ", ".join(sorted(str(s) for s, _ in group))
        out.append(FlatEquation(sympy.Add(*terms), sympy.Integer(0),
                                f"connect: flows sum to zero ({names})", "", None))
    for node in flow_nodes:
        if node.symbol not in connected_inside:
            out.append(FlatEquation(node.symbol, sympy.Integer(0),
                                    f"unconnected flow: {node.path} = 0", node.path, None))
    return out


def _pairs(a, b, eq):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        sa = a.shape if isinstance(a, np.ndarray) else ()
        sb = b.shape if isinstance(b, np.ndarray) else ()
        if sa != sb:
            raise ConnectError(f"cannot connect arrays of connectors of sizes {list(sa)} and "
                               f"{list(sb)}", eq.span)
        return list(zip(a.ravel(), b.ravel()))
    return [(a, b)]


def _connect_pair(na, nb, level, eq, potentials, flows) -> None:
    for n, ref in ((na, eq.a), (nb, eq.b)):
        if not n.connector:
            kind = n.scope.kind if n.scope is not None else n.builtin
            raise ConnectError(f"'{ref.dotted}' is not a connector (it is a {kind}); only "
                               "connectors can be connected", ref.span)
    la, lb = dict(leaves(na)), dict(leaves(nb))
    if set(la) != set(lb) or any(la[k].prefixes.flow != lb[k].prefixes.flow for k in la):
        raise ConnectError(_incompatible(na, nb, la, lb, eq), eq.span)
    ia, ib = _inside(na, level), _inside(nb, level)
    for k, va in la.items():
        vb = lb[k]
        if va.prefixes.flow:
            flows.union((va.symbol, ia), (vb.symbol, ib), eq.span)
        else:
            potentials.union(va.symbol, vb.symbol, eq.span)


def _inside(node, level) -> bool:
    """A connector of a component of `level` is inside; one of level's own is outside."""
    n = node
    while n.parent is not None and n.parent is not level:
        n = n.parent
    return not (n.parent is level and n.connector)


def _incompatible(na, nb, la, lb, eq) -> str:
    ta = na.scope.qualname if na.scope else na.builtin
    tb = nb.scope.qualname if nb.scope else nb.builtin
    only_a = sorted(set(la) - set(lb))
    only_b = sorted(set(lb) - set(la))
    parts = []
    if only_a:
        parts.append(f"'{eq.a.dotted}' has {', '.join(only_a)} that '{eq.b.dotted}' lacks")
    if only_b:
        parts.append(f"'{eq.b.dotted}' has {', '.join(only_b)} that '{eq.a.dotted}' lacks")
    flow = [k for k in set(la) & set(lb) if la[k].prefixes.flow != lb[k].prefixes.flow]
    if flow:
        parts.append(f"'{', '.join(sorted(flow))}' is a flow in one and not in the other")
    return f"cannot connect '{eq.a.dotted}' ({ta}) to '{eq.b.dotted}' ({tb}): " + "; ".join(parts)
