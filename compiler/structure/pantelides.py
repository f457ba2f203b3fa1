"""Pantelides (1988) index reduction: differentiate structurally singular subsets of equations.

Equations are matched to the highest derivatives only. An equation that cannot be matched
(the search colours the equations and variables it reached) has all coloured equations
differentiated with respect to time and all coloured variables replaced by their derivatives,
until every highest-order equation is matched. Differentiation is symbolic:
d/dt r(v..., t) = sum(dr/dv * der(v)) + dr/dt, where parameters, discrete, pre-, relation and
sample symbols have derivative zero; the derivative of `der(x)` is `der(der(x))`. Only the
partials of the symbols that vary are taken (derivatives.partials, term by term).
"""
from __future__ import annotations

import dataclasses

import sympy

from compiler import derivative_calls as dcalls

from compiler.dae import DaeEquation, der_symbol
from compiler.structure.derivatives import partials
from compiler.structure.matching import maximum_matching
from compiler.structure.report import structure_error
from compiler.structure.system import System, incidence_of


class IndexReduction:
    """Mutable state of the algorithm: equations, incidence, derivatives and the assignment."""

    def __init__(self, system: System):
        self.system = system
        self.equations = list(system.equations)
        self.incidence = list(system.incidence)
        self.parents = list(system.parents)
        self.differentiated: dict = {}  # equation index -> index of its derivative
        self.derivative = dict(system.derivative)
        self.unknowns = set(system.unknown_set)
        self.assign: dict = {}  # highest unknown -> equation index
        self.lost: list = []  # new equations whose derivative assignment cancelled

    def highest(self, sym) -> bool:
        return sym not in self.derivative

    def run(self) -> System:
        highest = [u for u in self.system.unknowns if self.highest(u)]
        rows = [[s for s in inc if self.highest(s)] for inc in self.incidence]
        match = maximum_matching(rows, highest)
        self.assign = {v: i for i, v in match.items()}
        pending = [i for i in range(len(self.equations)) if i not in match]
        while pending:
            self.reduce(pending.pop(0))
            pending.extend(self.lost)
            self.lost.clear()
        return self.result()

    def reduce(self, eq: int) -> None:
        """Differentiate until equation `eq` (or its latest derivative) is matched."""
        limit = 2 * len(self.system.equations) + 2
        for _ in range(limit):
            ok, eqs, variables = self.augment(eq)
            if ok:
                return
            self.differentiate(eqs, variables)
            eq = self.differentiated[eq]
        raise structure_error("index reduction does not terminate: the equations are "
                              "structurally singular", [self.equations[eq]])

    def augment(self, root: int):
        """Augmenting path search from `root` over highest derivatives (iterative DFS)."""
        eqs, variables = [root], []
        coloured_vars = set()
        path_vars: list = []
        stack = [(root, iter(self.candidates(root)))]
        if self.take_free(root, path_vars, stack):
            return True, eqs, variables
        while stack:
            eq, options = stack[-1]
            v = next((v for v in options if v not in coloured_vars), None)
            if v is None:
                stack.pop()
                if path_vars:
                    path_vars.pop()
                continue
            coloured_vars.add(v)
            variables.append(v)
            nxt = self.assign[v]
            eqs.append(nxt)
            path_vars.append(v)
            stack.append((nxt, iter(self.candidates(nxt))))
            if self.take_free(nxt, path_vars, stack):
                return True, eqs, variables
        return False, eqs, variables

    def candidates(self, eq: int) -> list:
        return sorted((s for s in self.incidence[eq] if self.highest(s)), key=lambda s: s.name)

    def take_free(self, eq: int, path_vars: list, stack: list) -> bool:
        """If `eq` has an unassigned highest unknown, flip the path root..eq and succeed."""
        free = next((s for s in self.candidates(eq) if s not in self.assign), None)
        if free is None:
            return False
        self.assign[free] = eq
        for (e, _), v in zip(stack[:-1], path_vars):
            self.assign[v] = e
        return True

    def differentiate(self, eqs, variables) -> None:
        for v in variables:
            self.new_derivative(v)
        for e in eqs:
            self.differentiated[e] = len(self.equations)
            new = self.time_derivative(self.equations[e])
            self.equations.append(new)
            self.incidence.append(incidence_of(new.residual, self.unknowns))
            self.parents.append(e)
        for v in variables:
            e = self.differentiated[self.assign.pop(v)]
            if self.derivative[v] in self.incidence[e]:
                self.assign[self.derivative[v]] = e
            else:
                self.lost.append(e)

    def new_derivative(self, sym):
        if sym not in self.derivative:
            self.derivative[sym] = der_symbol(sym)
            self.unknowns.add(self.derivative[sym])
        return self.derivative[sym]

    def time_derivative(self, eq: DaeEquation) -> DaeEquation:
        r = eq.residual
        text = f"der({eq.text or r})"
        calls = sorted(r.atoms(dcalls.DerivativeCall), key=sympy.default_sort_key) \
            if dcalls.ENTRIES else ()
        if not calls:
            return dataclasses.replace(eq, residual=self.total(r, eq), text=text)
        # a call of a function with a derivative annotation: its derivative function's call
        # (the inputs it names in noDerivative/zeroDerivative are not differentiated)
        holders = {c: sympy.Dummy(f"call{i}") for i, c in enumerate(calls)}
        plain = r.xreplace(holders)
        terms = [self.total(plain, eq)]
        for c, h in holders.items():
            terms.append(partials(plain, [h])[h] *
                         dcalls.time_derivative(c, lambda e: self.total(e, eq)))
        return dataclasses.replace(eq, residual=sympy.Add(*terms), text=text)

    def total(self, r, eq: DaeEquation):
        """The time derivative of an expression of `eq`: its partials times the derivatives."""
        symbols = sorted(r.free_symbols, key=lambda s: s.name)
        for s in symbols:
            if s in self.system.inputs and s != self.system.time and s not in self.unknowns:
                raise structure_error(
                    f"index reduction needs the time derivative of the input `{s.name}`, "
                    "which is not available", [eq])
        varying = [s for s in symbols if s == self.system.time or s in self.unknowns]
        derivatives = partials(r, varying)
        return sympy.Add(*[derivatives[s] if s == self.system.time
                           else derivatives[s] * self.new_derivative(s) for s in varying])

    def result(self) -> System:
        s = self.system
        if dcalls.ENTRIES and any(e.residual.has(dcalls.DerivativeCall)
                                  for e in self.equations):
            self.equations = [dataclasses.replace(e, residual=dcalls.inline(e.residual))
                              for e in self.equations]
            self.incidence = [incidence_of(e.residual, self.unknowns) for e in self.equations]
        return System(tuple(self.equations), tuple(self.incidence), s.variables,
                      dict(self.derivative), s.attributes, tuple(self.parents), s.parameters,
                      s.inputs, s.time)


def reduce_index(system: System) -> System:
    """The system with the equations Pantelides' algorithm differentiates added (parents set)."""
    return IndexReduction(system).run()
