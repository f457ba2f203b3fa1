"""The causal IR: the DAE sorted into blocks that compute every unknown (IR 4 of the pipeline).

Contract
--------
Given time, the state vector, parameters, discrete variables (and pre-/relation/sample
symbols, all "known" to the continuous part), evaluating `blocks` in order computes every
other continuous unknown: the state derivatives, dummy derivatives and algebraic variables.
Then `aliases` give the variables removed by alias elimination.

* `states[i]` is a symbol of the DAE (a variable, or a derivative symbol such as ``der(x)``
  when a second derivative is needed); `derivatives[i]` is the symbol holding its time
  derivative, which some block computes.
* `Assign(target, expr)`: target := expr, expr over knowns and earlier targets.
* `LinearSystem`: solve ``A z = b`` for `unknowns` z; entries of A and b are expressions over
  knowns and earlier targets (the code generator chooses symbolic or numeric solution).
* `NonlinearSystem`: Newton on `residuals` (== 0) in the iteration variables `unknowns`,
  where `inner` assignments (torn variables) are evaluated, in order, before the residuals.
  `start` gives the iteration start for each unknown (number or expression of parameters).
* `initial_equations` must hold at the start time in addition to the blocks: the user's
  `initial equation`s and ``v - start == 0`` for each variable with ``fixed = true``. The
  unknowns of the initial problem are the states (and, later, discrete pre-values).
* `state_starts[i]` is the start value (number or parameter expression) used as the guess,
  or as the value where the initial problem fixes the state directly.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Optional

import sympy

from compiler.dae import DAE, TIME


@dataclass(frozen=True)
class Assign:
    target: sympy.Symbol
    expr: sympy.Expr
    equation: object = None  # the DaeEquation it was solved from (for messages)


@dataclass(frozen=True)
class LinearSystem:
    unknowns: tuple  # tuple[Symbol, ...]
    matrix: tuple  # tuple[tuple[Expr, ...], ...] row-major, len(unknowns) square
    rhs: tuple  # tuple[Expr, ...]
    equations: tuple = ()  # DaeEquations of the block (for messages)


@dataclass(frozen=True)
class NonlinearSystem:
    unknowns: tuple  # iteration (tearing) variables
    residuals: tuple  # Exprs == 0, over knowns, earlier targets, inner targets and unknowns
    inner: tuple = ()  # tuple[Assign, ...] torn variables, computed from the unknowns
    start: tuple = ()  # iteration start per unknown
    equations: tuple = ()  # DaeEquations of the block (for messages)
    name: str = ""  # e.g. 'block 3 (pendulum.x, pendulum.y)'


@dataclass(frozen=True)
class DummyChoice:
    """One dummy-derivative selection (Mattsson-Soederlind) among coupled differentiated equations.

    `static` is True when the chosen pivots depend only on parameters; otherwise the choice was
    made with the Jacobian at the start values and stays fixed for the whole run (no dynamic
    state selection). `pivots` are the magnitudes of the pivots at the point of choice.
    """

    equations: tuple  # DaeEquations whose Jacobian was pivoted
    candidates: tuple  # Symbols that could become dummy derivatives
    dummies: tuple  # Symbols chosen
    static: bool = True
    pivots: tuple = ()


@dataclass(frozen=True)
class CausalModel:
    name: str
    dae: DAE  # the DAE it came from (variables, parameters, hybrid parts)
    states: tuple  # tuple[Symbol, ...]
    derivatives: tuple  # tuple[Symbol, ...] same order as states
    blocks: tuple  # tuple[Assign | LinearSystem | NonlinearSystem, ...]
    aliases: tuple = ()  # tuple[(Symbol, Expr), ...] eliminated variable := expr
    initial_equations: tuple = ()  # tuple[DaeEquation, ...]
    state_starts: tuple = ()  # tuple[number | Expr, ...] same order as states
    state_init: tuple = ()  # per state: (has an explicit start, stateSelect) (initial.py)
    start_equations: tuple = ()  # `v = start` of differentiated non-states (initial.py):
    #                              optional, to complete an under-determined initial problem
    start_selects: tuple = ()  # stateSelect of each start equation's variable
    differentiated_equations: tuple = ()  # DaeEquations added by index reduction (for flatten -v)
    dummy_derivatives: tuple = ()  # symbols turned algebraic by the dummy-derivative method
    time: sympy.Symbol = TIME
    dummy_choices: tuple = ()  # tuple[DummyChoice, ...] how the dummy derivatives were chosen

    def computed(self) -> tuple:
        """Every symbol that the blocks compute, in evaluation order."""
        out = []
        for b in self.blocks:
            if isinstance(b, Assign):
                out.append(b.target)
            elif isinstance(b, LinearSystem):
                out.extend(b.unknowns)
            else:
                out.extend(a.target for a in b.inner)
                out.extend(b.unknowns)
        return tuple(out)
