"""The working IR of the structural steps: an equation system with its incidence on the unknowns.

Every step of `compiler.structure` takes a `System` and returns a new one (or a result that
refers to one). The unknowns of the continuous problem are the base `variables` (continuous
variables that survived alias elimination) and every derivative symbol in `derivative`; all
other symbols (time, parameters, discrete, inputs, pre-, relation and sample symbols) are known.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Mapping

import sympy

from compiler.dae import DaeEquation


@dataclass(frozen=True)
class System:
    """Equations (residuals == 0) over the unknowns `variables` and their derivative symbols."""

    equations: tuple  # tuple[DaeEquation, ...]
    incidence: tuple  # per equation: frozenset of the unknown symbols it contains
    variables: tuple  # tuple[Symbol, ...] base continuous variables, declaration order
    derivative: Mapping  # Symbol -> its derivative symbol, for every differentiated symbol
    attributes: Mapping  # base variable Symbol -> DaeVar (alias attributes merged)
    parents: tuple = ()  # per equation: index of the equation it is d/dt of, or None
    parameters: frozenset = frozenset()  # symbols of kind 'parameter' or 'constant'
    inputs: frozenset = frozenset()  # symbols of kind 'input' (known, but not differentiable)
    time: sympy.Symbol = sympy.Symbol("time")

    @cached_property
    def antiderivative(self) -> dict:
        """Derivative symbol -> the symbol it is the derivative of."""
        return {d: s for s, d in self.derivative.items()}

    @cached_property
    def unknowns(self) -> tuple:
        """The base variables, then every derivative symbol (chains in order)."""
        out = list(self.variables)
        for v in self.variables:
            s = v
            while s in self.derivative:
                s = self.derivative[s]
                out.append(s)
        return tuple(out)

    @cached_property
    def unknown_set(self) -> frozenset:
        return frozenset(self.unknowns)

    def base(self, sym: sympy.Symbol) -> sympy.Symbol:
        """The base variable of a derivative chain (`x` for `der(der(x))`)."""
        anti = self.antiderivative
        while sym in anti:
            sym = anti[sym]
        return sym

    def highest(self, sym: sympy.Symbol) -> bool:
        """Whether `sym` is the highest derivative of its chain in the system."""
        return sym not in self.derivative


def incidence_of(residual: sympy.Expr, unknowns: frozenset) -> frozenset:
    """The unknown symbols a residual contains."""
    return frozenset(s for s in residual.free_symbols if s in unknowns)


def make_system(equations, variables, derivative, attributes, *, parents=(), parameters=frozenset(),
                inputs=frozenset(), time=sympy.Symbol("time")) -> System:
    """A `System` with its incidence computed (one free-symbol scan per equation)."""
    unknowns = frozenset(variables) | frozenset(derivative.values())
    incidence = tuple(incidence_of(e.residual, unknowns) for e in equations)
    return System(tuple(equations), incidence, tuple(variables), dict(derivative), dict(attributes),
                  tuple(parents) or (None,) * len(equations), frozenset(parameters),
                  frozenset(inputs), time)


def equation_text(eq: DaeEquation) -> str:
    return eq.text or f"0 = {eq.residual}"
