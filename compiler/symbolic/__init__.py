"""Symbolic derivations on the DAE: closed forms such as the stage jerk laws (`pshev derive`).

    from pshev_dsl import api
    from compiler.symbolic import derive
    d = derive(api.load("PSHEV.Stages.EVLocked").dae(), "der(vehicle.a)",
               ["der(MG2.tau)", "der(T_f)", "der(der(der(ring.phi)))"])
    d.expression            # sympy, over the knowns and the model's parameters

Modules, in the order a derivation runs: names (request parsing, derivative orders),
calculus (time derivatives), reduce (phase 1 substitution), linear (phase 2 elimination),
derive (the driver and the Derivation result), formats (text, LaTeX, JSON, .pshev).
"""
from compiler.symbolic.derive import Derivation, DerivationError, derive, solve_for

__all__ = ["derive", "solve_for", "Derivation", "DerivationError"]
