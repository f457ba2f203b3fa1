"""Structural analysis: from a `DAE` to a `CausalModel`, in named steps run in order.

alias elimination (alias.py) -> balance check and matching (matching.py) -> Pantelides index
reduction (pantelides.py) -> dummy-derivative state selection (dummy.py) -> BLT sorting
(blt.py) -> solving and tearing of the blocks (tearing.py); initial equations (initial.py).
Helpers: cheap partial derivatives (derivatives.py), the dummy-derivative column choice
(pivoting.py). Every step is meant to cost about linearly in the size of the model
(tests/test_structure_scaling.py).
"""
from __future__ import annotations

import gc
from contextlib import contextmanager

from compiler import derivative_calls as dcalls
from compiler.dae import DAE
from compiler.structure.alias import eliminate_aliases
from compiler.structure.blt import sort_blocks
from compiler.structure.causal import CausalModel
from compiler.structure.dummy import StateSelection, select_states
from compiler.structure.initial import initial_equations, start_equations, start_of, state_init
from compiler.structure.matching import check_balance, perfect_matching
from compiler.structure.pantelides import reduce_index
from compiler.structure.system import System
from compiler.structure.tearing import solve_block

__all__ = ["causalize", "causal_blocks"]


@contextmanager
def collector_paused():
    """Python's cyclic garbage collector off for the duration: the steps build many small,
    acyclic sympy objects, and each full collection walks every live object, which makes
    large models superlinear (about a fifth of the time at 400 inertias). Restored after."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def causalize(dae: DAE) -> CausalModel:
    """Sort the DAE into blocks that compute every unknown from time, states and knowns."""
    with collector_paused():
        return causal_model(dae)


def causal_model(dae: DAE) -> CausalModel:
    aliases = eliminate_aliases(dae)
    check_balance(aliases.system, (len(dae.equations), len(dae.of_kind("continuous"))))
    reduced = reduce_index(aliases.system)
    if dcalls.ENTRIES:  # this process kept calls of functions with a derivative annotation:
        # after index reduction they become their bodies (compiler/derivative_calls.py)
        dae, aliases = dcalls.inline_dae(dae), dcalls.inline_aliases(aliases)
    selection = select_states(reduced, dae)
    starts, selects = start_equations(reduced, selection.states)
    return CausalModel(
        name=dae.name, dae=dae, states=selection.states, derivatives=selection.derivatives,
        blocks=causal_blocks(reduced, selection), aliases=aliases.aliases,
        initial_equations=initial_equations(dae, aliases, aliases.system),
        state_starts=tuple(start_of(reduced, s) for s in selection.states),
        state_init=state_init(reduced, selection.states),
        start_equations=starts, start_selects=selects,
        differentiated_equations=reduced.equations[len(aliases.system.equations):],
        dummy_derivatives=selection.dummies, time=dae.time, dummy_choices=selection.choices)


def causal_blocks(system: System, selection: StateSelection) -> tuple:
    """Match, BLT-sort and solve the index-reduced system with the states known."""
    states = set(selection.states)
    unknowns = [u for u in system.unknowns if u not in states]
    rows = [inc - states for inc in system.incidence]
    match = perfect_matching(system.equations, rows, unknowns, system.attributes)
    starts = {u: start_of(system, u) for u in unknowns}
    blocks = []
    for n, b in enumerate(sort_blocks(rows, match), start=1):
        blocks.extend(solve_block([system.equations[i] for i in b.equations], b.unknowns,
                                  [rows[i] for i in b.equations], starts, n, system.parameters))
    return tuple(blocks)
