"""The flat model IR: every scalar variable and equation of an instantiated model (IR 2).

Contract
--------
* Names are flat instance paths with evaluated subscripts: ``inertia[2].flange_a.phi``.
* Expressions are sympy expressions over the variables' symbols (``FlatVar.symbol``, a plain
  Symbol of the flat name), ``time``, derivative symbols ``der(x)``, ``pre(x)`` symbols, relation
  symbols and sample symbols. Structural parameters (array sizes, for ranges, conditions of
  if-equations and of conditional components) are already evaluated; all other parameters stay
  symbols, so the compiled code can take other values.
* Relations outside ``noEvent``/``smooth`` are replaced by Boolean relation symbols listed in
  `relations` (compiler.dae.Relation); relations inside stay inline.
* A declaration equation ``Real y = expr`` of a non-parameter is an ordinary equation here;
  parameters keep theirs in `FlatVar.binding`.
* `when_clauses` hold compiler.dae.WhenClause values (conditions and actions already sympy).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import sympy

from pshev_dsl.diagnostics import Span


@dataclass(frozen=True)
class FlatVar:
    """One scalar variable. variability: 'continuous' | 'discrete' | 'parameter' | 'constant'."""

    name: str
    symbol: sympy.Symbol
    type: str = "Real"  # Real | Integer | Boolean | String
    variability: str = "continuous"
    causality: str = ""  # '' | 'input' | 'output'
    flow: bool = False
    start: object = None  # sympy expression or None
    fixed: Optional[bool] = None
    nominal: object = None
    min: object = None
    max: object = None
    unit: str = ""
    state_select: str = "default"
    binding: object = None  # parameters and constants: sympy expression
    structural: bool = False  # evaluated at flattening; cannot be changed without recompiling
    final: str = ""  # declared `final` or given a `final` modifier: where ("file:line:col"),
    #                  its value is then not settable; "" otherwise
    top_input: bool = False  # an input of the top-level model without an equation
    description: str = ""
    span: Optional[Span] = field(default=None, compare=False)


@dataclass(frozen=True)
class FlatEquation:
    """``lhs = rhs``; `text` is how the user wrote it, `origin` the declaring instance."""

    lhs: sympy.Expr
    rhs: sympy.Expr
    text: str = ""
    origin: str = ""
    span: Optional[Span] = field(default=None, compare=False)


@dataclass(frozen=True)
class FlatModel:
    name: str
    variables: tuple  # tuple[FlatVar, ...]
    equations: tuple  # tuple[FlatEquation, ...]
    initial_equations: tuple = ()
    when_clauses: tuple = ()  # tuple[compiler.dae.WhenClause, ...]
    relations: tuple = ()  # tuple[compiler.dae.Relation, ...]
    samples: tuple = ()  # tuple[compiler.dae.Sample, ...]
    assertions: tuple = ()  # tuple[(condition, message, span), ...] checked after each step
    experiment: object = None  # pshev_dsl.ast.Experiment
    span: Optional[Span] = field(default=None, compare=False)
    delays: tuple = ()  # tuple[compiler.dae.Delay, ...]; their helper variables are variables
    functions: tuple = ()  # (name, Python source, outputs): functions evaluated at run time
    clock_ops: tuple = ()  # tuple[clockops.ClockOp, ...]: only before lower_clocks (clocks.py)
    evaluated: tuple = ()  # names of parameters evaluated when compiled (zeros.py)

    def var(self, name: str) -> FlatVar:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)
