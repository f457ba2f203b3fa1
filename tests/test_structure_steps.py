"""The structural steps one at a time: alias shapes, matching and its diagnostics, Pantelides,
dummy-derivative column choice, BLT order and tearing, each on a small hand-made input."""
from __future__ import annotations

import numpy as np
import sympy
from sympy import Symbol as S

from compiler.structure.alias import SignedUnionFind, alias_shape, eliminate_aliases
from compiler.structure.blt import sort_blocks
from compiler.structure.dummy import pick_columns, select_states
from compiler.structure.matching import (maximum_matching, reach_from_rows, shift_free_column,
                                         shift_free_row)
from compiler.structure.pantelides import reduce_index
from compiler.structure.tearing import Tearing, explicit_solution, linear_split
from test_structure_models import der, hand_dae, var

x, y, z, w, p = (S(n) for n in "xyzwp")


def test_alias_shapes():
    cands, params = {x, y}, {p}
    assert alias_shape(x - y, cands, params) == ("pair", x, y, 1)
    assert alias_shape(x + y, cands, params) == ("pair", x, y, -1) or \
        alias_shape(x + y, cands, params) == ("pair", y, x, -1)
    assert alias_shape(x - 2 * p, cands, params) == ("const", x, 2 * p)
    assert alias_shape(-x + 3, cands, params) == ("const", x, 3)
    assert alias_shape(x - 2 * y, cands, params) is None
    assert alias_shape(x - y * p, cands, params) is None
    assert alias_shape(x - S("time"), cands, params) is None


def test_signed_union_find_tracks_signs_and_constants():
    uf = SignedUnionFind()
    assert uf.union(x, y, -1, None) and uf.union(y, z, -1, None)  # x = -y, y = -z
    rx, sx = uf.find(x)
    rz, sz = uf.find(z)
    assert rx == rz and sx == sz  # x = z
    assert not uf.union(x, z, 1, None)  # already related: the equation stays
    assert uf.fix(w, p, None) and not uf.fix(w, 2 * p, None)


def test_alias_passes_repeat_until_nothing_has_alias_shape():
    """s = 0 turns a = b - s into the alias a = b in the second pass."""
    a, b, s = S("a"), S("b"), S("s")
    dae = hand_dae("Passes", [var("a"), var("b"), var("s")],
                   [(s, 0), (a, b - s), (der(b), -b)])
    result = eliminate_aliases(dae)
    assert result.system.variables == (b,) and len(result.system.equations) == 1
    assert result.substitution[s] == 0 and result.substitution[a] == b


def test_shift_free_column_prefers_algebraic_variables():
    rows = [{x, y}]
    match = {0: y}
    assert shift_free_column(x, rows, match, lambda c: c == y) == y and match == {0: x}


def test_shift_free_row_leaves_the_latest_equation_unmatched():
    rows = [{x}, {x, y}, {y}]
    match = {1: x, 2: y}
    assert shift_free_row(0, rows, match) == 2 and match == {0: x, 1: y}


def test_alternating_reach_gives_the_over_determined_part():
    rows = [{x}, {x}, {y}]
    match = maximum_matching(rows, [x, y])
    extra = [i for i in range(3) if i not in match]
    eqs, cols = reach_from_rows(extra, rows, match)
    assert sorted(eqs) == [0, 1] and cols == [x]


def test_pantelides_differentiates_the_constraint_twice():
    v, f = S("v"), S("f")
    dae = hand_dae("Slider", [var("x"), var("v"), var("f")],
                   [(der(x), v), (der(v), f), (x, sympy.sin(S("time")))])
    reduced = reduce_index(eliminate_aliases(dae).system)
    texts = [e.text for e in reduced.equations[3:]]
    assert sorted(texts) == sorted(["der(x = sin(time))", "der(der(x) = v)",
                                    "der(der(x = sin(time)))"])
    second = next(e for e in reduced.equations if e.text == "der(der(x = sin(time)))")
    assert sympy.simplify(second.residual - (der(der(x)) + sympy.sin(S("time")))) == 0
    selection = select_states(reduced, dae)
    assert selection.states == ()  # the constraint fixes x: no state is left
    assert set(selection.dummies) == {der(x), der(der(x)), der(v)}


def test_pick_columns_respects_preference_then_pivot():
    a = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 3.0]])
    assert sorted(pick_columns(a, [(0, 0), (0, 0), (1, 0)])[0]) == [0, 1]
    assert sorted(pick_columns(a, [(1, 0), (0, 0), (0, 0)])[0]) == [1, 2]
    assert pick_columns(np.array([[1.0, 1.0], [1.0, 1.0]]), [(0, 0), (0, 0)])[0] is None


def test_fixed_preference_yields_to_a_much_larger_pivot():
    a = np.array([[1e-4, 1.0]])
    assert pick_columns(a, [(3, 0), (3, 1)])[0] == [1]  # the unfixed pivot is under 1%
    assert pick_columns(np.array([[0.5, 1.0]]), [(3, 0), (3, 1)])[0] == [0]


def test_blt_orders_components_topologically():
    incidence = [frozenset({x}), frozenset({x, y, z}), frozenset({y, z}), frozenset({z, w})]
    match = {0: x, 1: y, 2: z, 3: w}
    blocks = sort_blocks(incidence, match)
    assert [b.equations for b in blocks] == [(0,), (1, 2), (3,)]
    assert blocks[1].unknowns == (y, z)


def test_linear_split_and_explicit_solution():
    assert linear_split(3 * x + y, x) == (3, y)
    a, rest = linear_split(p * (x - y) + sympy.sin(y), x)
    assert sympy.simplify(a * x + rest - (p * (x - y) + sympy.sin(y))) == 0 and a == p
    assert linear_split(x**2 + y, x) is None
    assert explicit_solution(sympy.exp(y) * x - 1, x) == sympy.exp(-y)


def test_tearing_picks_the_variable_equations_cannot_be_solved_for():
    eqs = [type("E", (), {"residual": r})() for r in (x - y * z, y - z - w, z - w**2,
                                                       sympy.exp(w) + x - 5)]
    incidence = [e.residual.free_symbols for e in eqs]
    torn = Tearing(eqs, [x, y, z, w], incidence, explicit_solution).run()
    assert torn.tears == [w] and len(torn.inner) == 3 and len(torn.residuals) == 1
    known = {w}
    for a in torn.inner:  # each assignment uses only the tear and earlier targets
        assert a.expr.free_symbols <= known
        known.add(a.target)


def test_tearing_prefers_pivots_that_cannot_vanish():
    """The temperature loop of MSL Electrical.Analog.Examples.Resistor: i can be had from
    v = R_act*i or from P = v*i, where the known v is 0 at t = 0. With safe pivots first no
    assignment divides by v (nor by any variable): i becomes the tear variable and the
    residual v - R_act*i has the derivative -R_act (about R)."""
    from compiler.structure.tearing import safe_solution

    T, R_act, i, dT, P, v, R, alpha, G, Tf = (S(n) for n in
                                              ("T", "R_act", "i", "dT", "P", "v", "R", "alpha",
                                               "G", "Tf"))
    residuals = (R_act - R * (1 + alpha * (T - 293.15)), v - R_act * i, P - v * i,
                 dT - (T - Tf), G * dT - P)
    eqs = [type("E", (), {"residual": r})() for r in residuals]
    unknowns = [T, R_act, i, dT, P]
    incidence = [r.free_symbols & set(unknowns) for r in residuals]
    params = frozenset({R, alpha, G, Tf})
    torn = Tearing(eqs, unknowns, incidence, explicit_solution, safe_solution(params)).run()
    assert torn.tears == [i] and len(torn.inner) == 4
    block = set(unknowns) | {v}
    for a in torn.inner:  # every pivot is a number or a parameter expression
        for d in sympy.preorder_traversal(a.expr):
            if isinstance(d, sympy.Pow) and d.exp.is_negative:
                assert not d.base.free_symbols & block, a
    # where the unsafe pivot is the shorter way to i (P from T directly, R_act through q),
    # tearing without the safe solutions divides by v: P = v*i gives i = P/v; with them not
    q = S("q")
    residuals = (q - (T - Tf), R_act - R * (1 + alpha * q), v - R_act * i, P - v * i,
                 G * (T - Tf) - P)
    eqs = [type("E", (), {"residual": r})() for r in residuals]
    unknowns = [T, R_act, i, q, P]
    incidence = [r.free_symbols & set(unknowns) for r in residuals]

    def divides_by_v(torn):
        return any(isinstance(d, sympy.Pow) and d.base == v and d.exp.is_negative
                   for a in torn.inner for d in sympy.preorder_traversal(a.expr))
    old = Tearing(eqs, unknowns, incidence, explicit_solution).run()
    assert any(a.target == i and a.expr == P / v for a in old.inner)
    assert not divides_by_v(Tearing(eqs, unknowns, incidence, explicit_solution,
                                    safe_solution(params)).run())


def test_tearing_assigns_each_unknown_from_the_equation_nearest_the_tears():
    """The loop of MSL OpAmps.SchmittTrigger: v_out = lim(V0*v_in) (saturating at +-15),
    r1.v = vIn - v_in, i = r1.v/R1, r2.v = R2*i, v_out = v_in - r2.v. With v_in torn, the
    limiter gives v_out at once; the chain through the resistors would reach v_out three
    assignments later. The equations are taken first come first served, so v_out is the
    limiter's value (exactly -15 when saturated, as the reference has it) and the residual is
    in the chain; taken last come first (as before), v_out was v_in - r2.v, off from -15
    by rounding (up to 4 ulp), and the limiter was the residual."""
    v_in, v_out, r1v, i, r2v, vIn = (S(n) for n in ("v_in", "v_out", "r1v", "i", "r2v", "vIn"))
    V0, R1, R2, vps = 15000.0, 1000.0, 15000.0, 15.0
    lim = sympy.Piecewise((vps, V0 * v_in > vps), (-vps, V0 * v_in < -vps), (V0 * v_in, True))
    residuals = (v_out - lim, v_in + r1v - vIn, r1v - R1 * i, r2v - R2 * i, v_out - v_in + r2v)
    eqs = [type("E", (), {"residual": r})() for r in residuals]
    unknowns = [v_in, r1v, i, r2v, v_out]
    incidence = [r.free_symbols & set(unknowns) for r in residuals]
    torn = Tearing(eqs, unknowns, incidence, explicit_solution).run()
    assert torn.tears == [v_in] and len(torn.residuals) == 1
    given = {a.target: a.expr for a in torn.inner}
    assert given[v_out] == lim and torn.residuals != [0]
    # the chain's end is the residual: it holds at the saturated solution in floats
    known = {vIn: -3.3}
    known[v_in] = (-3.3 * R2 - 15.0 * R1) / (R1 + R2)
    for a in torn.inner:
        known[a.target] = float(a.expr.xreplace(known))
    assert known[v_out] == -15.0
    assert abs(float(residuals[torn.residuals[0]].xreplace(known))) < 1e-11
