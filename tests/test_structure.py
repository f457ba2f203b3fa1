"""Structural analysis end to end: DAEs built by hand -> causalize -> blocks evaluated numerically.

Each model's causal blocks are evaluated with the reference evaluator at a test point and the
computed derivatives compared with a hand-derived ODE (tolerance 1e-9 relative unless stated).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy
from sympy import Symbol as S

from compiler.structure import causalize
from compiler.structure.causal import Assign, LinearSystem, NonlinearSystem
from compiler.structure.evaluate import evaluate
from pshev_dsl.diagnostics import StructureError
from test_structure_models import (Flat, damper, der, fixed, hand_dae, ideal_gear, inertia,
                                   spring, torque, var)

TOL = 1e-9
TIME = S("time")


def close(a, b, tol=TOL):
    return abs(a - b) <= tol * max(1.0, abs(b))


# ------------------------------------------------------------------ damped mass-spring (explicit)
def mass_spring_dae():
    x, v, m, c, d = S("x"), S("v"), S("m"), S("c"), S("d")
    variables = [var("x", start=1.0, fixed=True), var("v", start=0.0, fixed=True),
                 var("m", "parameter", binding=2.0), var("c", "parameter", binding=3.0),
                 var("d", "parameter", binding=0.5)]
    return hand_dae("MassSpring", variables, [(der(x), v), (m * der(v), -c * x - d * v)])


def test_mass_spring_two_states_explicit():
    cm = causalize(mass_spring_dae())
    assert cm.states == (S("x"), S("v"))
    assert cm.derivatives == (der(S("x")), der(S("v")))
    assert all(isinstance(b, Assign) for b in cm.blocks)
    assert cm.dummy_derivatives == () and cm.differentiated_equations == ()
    values = evaluate(cm, {S("x"): 0.4, S("v"): -1.5})
    assert close(values[der(S("v"))], (-3.0 * 0.4 - 0.5 * -1.5) / 2.0)
    assert close(values[der(S("x"))], -1.5)
    assert cm.state_starts == (1.0, 0.0)
    residuals = [float(e.residual.subs({S("x"): 1.0, S("v"): 0.0})) for e in cm.initial_equations]
    assert residuals == [0.0, 0.0] and len(cm.initial_equations) == 2


def component_mass_spring(J=2.0, c=3.0, d=0.5):
    """Fixed -- Spring -- Inertia and Fixed -- Damper (relative states, prefer) -- Inertia."""
    m = Flat("MassSpringComponents")
    f = fixed(m, "fixed")
    sa, sb = spring(m, "spring", c)
    da, db = damper(m, "damper", d)
    ia, _ = inertia(m, "inertia", J)
    m.connect(f, sa, da)
    m.connect(ia, sb, db)
    return m.dae()


def test_component_mass_spring_relative_states_preferred():
    """Damper and inertia both differentiate the same angle: index reduction picks w_rel."""
    cm = causalize(component_mass_spring())
    assert cm.states == (S("damper.phi_rel"), S("damper.w_rel"))
    values = evaluate(cm, {S("damper.phi_rel"): 0.2, S("damper.w_rel"): -0.5})
    expected = (-3.0 * 0.2 - 0.5 * -0.5) / 2.0
    assert close(values[S("inertia.a")], expected)
    assert close(values[der(S("damper.w_rel"))], expected)
    assert close(values[S("spring.phi_rel")], 0.2) and close(values[S("inertia.w")], -0.5)
    assert all(c.static for c in cm.dummy_choices)


# ---------------------------------------------------------------------------- ideal gear (index 3)
def gear_dae(ratio=3.0, J1=2.0, J2=5.0, select1="default", select2="default"):
    m = Flat("Gear")
    drive = torque(m, "torque", sympy.sin(TIME))
    a1, b1 = inertia(m, "inertia1", J1, state_select=select1)
    ga, gb = ideal_gear(m, "gear", ratio)
    a2, _ = inertia(m, "inertia2", J2, state_select=select2)
    m.connect(drive, a1)
    m.connect(b1, ga)
    m.connect(gb, a2)
    return m.dae()


def gear_accelerations(t, ratio=3.0, J1=2.0, J2=5.0):
    """Hand reduction: phi1 = r*phi2, J1*a1 = tau - t, J2*a2 = r*t -> a2 = r*tau/(J1*r^2 + J2)."""
    a2 = ratio * math.sin(t) / (J1 * ratio**2 + J2)
    return ratio * a2, a2


def test_gear_index3_one_state_pair_static_choice():
    cm = causalize(gear_dae())
    assert len(cm.states) == 2
    assert set(cm.states) == {S("inertia1.phi"), S("inertia1.w")}  # largest pivot: ratio 3 > 1
    assert len(cm.differentiated_equations) == 4  # constraint twice, two der equations once
    assert any(e.text.startswith("der(der(") for e in cm.differentiated_equations)
    assert len(cm.dummy_derivatives) == 4 and all(c.static for c in cm.dummy_choices)
    values = evaluate(cm, {S("inertia1.phi"): 0.3, S("inertia1.w"): -0.2}, time=0.7)
    a1, a2 = gear_accelerations(0.7)
    assert close(values[der(S("inertia1.w"))], a1) and close(values[S("inertia2.a")], a2)
    assert close(values[S("inertia2.phi")], 0.1) and close(values[S("inertia2.w")], -0.2 / 3)


@pytest.mark.parametrize("select1, select2, states", [
    ("default", "prefer", ("inertia2.phi", "inertia2.w")),
    ("never", "default", ("inertia2.phi", "inertia2.w")),
    ("prefer", "never", ("inertia1.phi", "inertia1.w")),
])
def test_gear_state_select_honoured(select1, select2, states):
    cm = causalize(gear_dae(select1=select1, select2=select2))
    assert tuple(s.name for s in cm.states) == states
    point = {sym: 0.25 for sym in cm.states}
    values = evaluate(cm, point, time=1.1)
    a1, a2 = gear_accelerations(1.1)
    assert close(values[S("inertia1.a")], a1) and close(values[S("inertia2.a")], a2)


def test_gear_small_ratio_keeps_the_other_inertia():
    cm = causalize(gear_dae(ratio=0.25))
    assert set(cm.states) == {S("inertia2.phi"), S("inertia2.w")}
    values = evaluate(cm, {S("inertia2.phi"): 1.0, S("inertia2.w"): 2.0}, time=0.3)
    a1, a2 = gear_accelerations(0.3, ratio=0.25)
    assert close(values[S("inertia1.a")], a1) and close(values[S("inertia2.a")], a2)


# ------------------------------------------------------------------- Cartesian pendulum (index 3)
PEND = dict(L=1.3, g=9.81, m=0.8)


def pendulum_point(theta, omega, L=PEND["L"], g=PEND["g"]):
    """Consistent state and accelerations from the angle ODE theta'' = -g/L sin(theta)."""
    alpha = -g / L * math.sin(theta)
    return {
        "x": L * math.sin(theta), "y": -L * math.cos(theta),
        "vx": L * omega * math.cos(theta), "vy": L * omega * math.sin(theta),
        "ax": L * (alpha * math.cos(theta) - omega**2 * math.sin(theta)),
        "ay": L * (alpha * math.sin(theta) + omega**2 * math.cos(theta)),
    }


def pendulum_dae(theta=0.4, omega=0.7, fixed_vars=()):
    p = pendulum_point(theta, omega)
    x, y, vx, vy, lam = (S(n) for n in ("x", "y", "vx", "vy", "lambda"))
    L, g, m = S("L"), S("g"), S("m")
    variables = [var(n, start=p[n], fixed=n in fixed_vars) for n in ("x", "y", "vx", "vy")]
    variables += [var("lambda", start=PEND["m"] * PEND["g"])]
    variables += [var(k, "parameter", binding=v) for k, v in PEND.items()]
    eqs = [(der(x), vx), (der(y), vy), (m * der(vx), -lam * x), (m * der(vy), -lam * y - m * g),
           (x**2 + y**2, L**2)]
    return hand_dae("Pendulum", variables, eqs)


@pytest.mark.parametrize("theta, omega, fixed_vars, states", [
    (0.4, 0.7, (), ("x", "vx")),  # |y| > |x|: x is the better coordinate
    (1.3, -0.4, (), ("y", "vy")),  # near horizontal: y is
    (0.4, 0.7, ("y", "vy"), ("y", "vy")),  # fixed starts preferred as states
    (0.4, 0.7, ("x", "vx"), ("x", "vx")),
])
def test_pendulum_two_states_match_angle_ode(theta, omega, fixed_vars, states):
    cm = causalize(pendulum_dae(theta, omega, fixed_vars))
    assert tuple(s.name for s in cm.states) == states
    assert not any(c.static for c in cm.dummy_choices)  # pivots 2x, 2y depend on the state
    p = pendulum_point(theta, omega)
    values = evaluate(cm, {s: p[s.name] for s in cm.states})
    for name in ("x", "y", "vx", "vy"):
        assert close(values[S(name)], p[name])
    assert close(values[der(S("vx"))], p["ax"]) and close(values[der(S("vy"))], p["ay"])
    assert close(PEND["m"] * p["ax"], -values[S("lambda")] * p["x"])


def test_pendulum_blocks_contain_the_constraint_solved_by_newton():
    cm = causalize(pendulum_dae())
    newton = [b for b in cm.blocks if isinstance(b, NonlinearSystem)]
    assert [b.unknowns for b in newton] == [(S("y"),)]  # x^2 + y^2 = L^2 for y, start picks branch
    assert close(float(newton[0].start[0]), pendulum_point(0.4, 0.7)["y"])
    texts = {e.text for e in cm.differentiated_equations}
    assert "der(x**2 + y**2 = L**2)" in texts and "der(der(x**2 + y**2 = L**2))" in texts


# ------------------------------------------------------------------------------- algebraic loops
def test_linear_loop_is_torn_to_a_smaller_linear_system():
    x, y, z, p = S("x"), S("y"), S("z"), S("p")
    variables = [var("x"), var("y"), var("z"), var("p", "parameter", binding=2.0)]
    dae = hand_dae("Linear", variables,
                   [(x + y + z, sympy.sin(TIME)), (x - p * y, 1), (y + 3 * z, x)])
    cm = causalize(dae)
    kinds = [type(b).__name__ for b in cm.blocks]
    assert kinds == ["LinearSystem", "Assign", "Assign"]  # one tear, coefficients constant
    assert len(cm.blocks[0].unknowns) == 1
    values = evaluate(cm, {}, time=0.5)
    expected = np.linalg.solve([[1, 1, 1], [1, -2, 0], [-1, 1, 3]], [math.sin(0.5), 1, 0])
    assert np.allclose([values[x], values[y], values[z]], expected, rtol=1e-12, atol=1e-12)


def test_linear_loop_with_varying_coefficients_stays_whole():
    """Tearing would divide by inputs that may vanish: the block stays one LinearSystem."""
    x, y, u, w = S("x"), S("y"), S("u"), S("w")
    variables = [var("x"), var("y"), var("u", "input"), var("w", "input")]
    dae = hand_dae("LinearWhole", variables, [(u * x + w * y, 1), (w * x - u * y, TIME)])
    (block,) = causalize(dae).blocks
    assert isinstance(block, LinearSystem) and set(block.unknowns) == {x, y}
    values = evaluate(causalize(dae), {}, knowns={u: 0.0, w: 2.0}, time=3.0)
    assert close(values[x], 1.5) and close(values[y], 0.5)


def test_nonlinear_loop_is_torn_and_solvable():
    x, y, z, w = S("x"), S("y"), S("z"), S("w")
    variables = [var("x", start=1.0), var("y", start=1.0), var("z", start=1.0),
                 var("w", start=1.0)]
    eqs = [(x, y * z), (y, z + w), (z, w**2), (sympy.exp(w) + x, 5)]
    cm = causalize(hand_dae("Nonlinear", variables, eqs))
    assert len(cm.blocks) == 1
    block = cm.blocks[0]
    assert isinstance(block, NonlinearSystem)
    assert len(block.unknowns) == 1 and len(block.inner) == 3  # one tear, three explicit
    values = evaluate(cm, {})
    wv = values[w]
    assert abs(math.exp(wv) + (wv**2 + wv) * wv**2 - 5) < 1e-10
    assert close(values[x], values[y] * values[z]) and close(values[z], wv**2)


def test_single_implicit_equation_is_a_one_unknown_newton_block():
    x = S("x")
    cm = causalize(hand_dae("Implicit", [var("x", start=0.5)], [(sympy.exp(x) + x, 2 + TIME)]))
    (block,) = cm.blocks
    assert isinstance(block, NonlinearSystem) and block.unknowns == (x,)
    xv = evaluate(cm, {}, time=1.0)[x]
    assert abs(math.exp(xv) + xv - 3.0) < 1e-10


def test_linear_coefficient_that_may_vanish_is_still_an_assign():
    x, u = S("x"), S("u")
    dae = hand_dae("Division", [var("x"), var("u", "input")], [(u * x, sympy.cos(TIME))])
    (block,) = causalize(dae).blocks
    assert isinstance(block, Assign) and sympy.simplify(block.expr - sympy.cos(TIME) / u) == 0


def test_knowns_are_not_unknowns():
    """Discrete, pre-, relation and input symbols are known to the continuous part."""
    x, y, k, r, u = S("x"), S("y"), S("k"), S("r"), S("u")
    variables = [var("x", start=0.0), var("y"), var("k", "discrete", start=2.0),
                 var("u", "input")]
    eqs = [(der(x), -k * x + u), (y, sympy.Piecewise((x, r), (S("pre(k)"), True)))]
    cm = causalize(hand_dae("Hybrid", variables, eqs))
    assert cm.states == (x,) and all(isinstance(b, Assign) for b in cm.blocks)
    values = evaluate(cm, {x: 1.5}, knowns={k: 2.0, u: 0.25, r: sympy.false, S("pre(k)"): 7.0})
    assert close(values[der(x)], -2.0 * 1.5 + 0.25) and close(values[y], 7.0)


# ------------------------------------------------------------------------------ structural errors
def test_under_determined_names_the_free_variable():
    x, y, z = S("x"), S("y"), S("z")
    dae = hand_dae("Under", [var("x"), var("y"), var("z")], [(x + y, 1), (x - y, z * 0 + 2)])
    with pytest.raises(StructureError) as err:
        causalize(dae)
    e = err.value
    assert "under-determined" in e.message and "2 equations for 3 unknowns" in e.message
    assert "nothing determines `z`" in e.message  # z*0 cancels: z appears in no equation
    assert e.notes == ("variable `z`",) and e.span is None


def test_under_determined_counts_before_alias_elimination():
    a, b, c, d = S("a"), S("b"), S("c"), S("d")
    dae = hand_dae("Under2", [var("a"), var("b"), var("c"), var("d")],
                   [(a, b), (c, a**2 + d * c)])
    with pytest.raises(StructureError) as err:
        causalize(dae)
    assert "2 equations for 4 unknowns" in err.value.message
    free = err.value.message.split("nothing determines ")[1]
    assert len(free.split(",")) == 2 and any(n in free for n in ("`a`", "`b`", "`c`", "`d`"))


def test_over_determined_names_the_redundant_equation():
    x, y = S("x"), S("y")
    dae = hand_dae("Over", [var("x"), var("y")],
                   [(x + y, 1), (x - y, 2), (2 * x + sympy.sin(y), 3)])
    with pytest.raises(StructureError) as err:
        causalize(dae)
    e = err.value
    assert "over-determined" in e.message and "3 equations for 2 unknowns" in e.message
    assert "`2*x + sin(y) = 3`" in e.message
    assert any("equation `2*x + sin(y) = 3` (model.pshev:4:3)" in n for n in e.notes)
    assert e.span.line == 4  # the redundant equation comes first
    assert "error: the model is over-determined" in e.render()


def test_redundant_alias_cycle_is_over_determined():
    a, b, c = S("a"), S("b"), S("c")
    dae = hand_dae("Cycle", [var("a"), var("b"), var("c")],
                   [(a, b), (b, c), (c, a), (a + b + c, TIME)])
    with pytest.raises(StructureError) as err:
        causalize(dae)
    assert "4 equations for 3 unknowns" in err.value.message and "`c = a`" in err.value.message


def test_structurally_singular_names_equations_and_variables():
    x, y, z = S("x"), S("y"), S("z")
    dae = hand_dae("Singular", [var("x"), var("y"), var("z")],
                   [(x + y + z, 1), (x**2, TIME), (sympy.sin(x), 1)])
    with pytest.raises(StructureError) as err:
        causalize(dae)
    e = err.value
    assert "structurally singular" in e.message
    assert "`x**2 = time`" in e.message and "`sin(x) = 1`" in e.message
    assert "only 1 unknown (`x`)" in e.message
    assert "nothing determines" in e.message and ("`y`" in e.message or "`z`" in e.message)
    assert e.span.line in (3, 4)
    assert sum(n.startswith("equation") for n in e.notes) == 2


# ---------------------------------------------------------------------------- alias elimination
def test_sign_alias_and_derivative_consistency():
    """x = -y with der(x) used: der(x) -> -der(y); y keeps its fixed start."""
    x, y, v, k = S("x"), S("y"), S("v"), S("k")
    variables = [var("x"), var("y", start=2.0, fixed=True), var("v", start=0.5, fixed=True),
                 var("k", "parameter", binding=4.0)]
    dae = hand_dae("Sign", variables, [(x, -y), (der(x), v), (der(v), -k * x)])
    cm = causalize(dae)
    assert dict(cm.aliases) == {x: -y, der(x): -der(y)}
    assert cm.states == (y, v) and cm.state_starts == (2.0, 0.5)
    values = evaluate(cm, {y: 0.3, v: 1.2})
    assert close(values[der(y)], -1.2) and close(values[der(v)], -4.0 * -0.3)
    assert close(values[x], -0.3) and close(values[der(x)], 1.2)


def test_alias_representative_has_the_fixed_start_and_merges_starts():
    a, b, c = S("a"), S("b"), S("c")
    variables = [var("a", start=9.0), var("b", start=-3.0, fixed=True), var("c")]
    dae = hand_dae("Merge", variables, [(a, -b), (c, a), (der(c), -c)])
    cm = causalize(dae)
    assert cm.states == (b,)  # b carries the fixed start; a = -b and c = -b
    assert dict(cm.aliases)[c] == -b and dict(cm.aliases)[der(c)] == -der(b)
    assert cm.state_starts == (-3.0,)
    (init,) = cm.initial_equations
    assert sympy.simplify(init.residual - (b + 3)) == 0


def test_fixed_start_of_an_eliminated_alias_becomes_an_initial_equation_of_its_alias():
    x, y = S("x"), S("y")
    variables = [var("x", state_select="prefer"), var("y", start=4.0, fixed=True)]
    dae = hand_dae("Through", variables, [(y, -x), (der(x), -x)])
    cm = causalize(dae)
    assert cm.states == (x,)
    (init,) = cm.initial_equations
    assert sympy.simplify(init.residual - (x + 4)) == 0 and "y = 4.0" in init.text
    assert cm.state_starts == (-4.0,)


def test_conflicting_fixed_starts_name_both_variables():
    x, y = S("x"), S("y")
    variables = [var("x", start=1.0, fixed=True), var("y", start=2.0, fixed=True)]
    dae = hand_dae("Conflict", variables, [(x, y), (der(x), -x)])
    with pytest.raises(Exception) as err:
        causalize(dae)
    message = err.value.message
    assert "conflicting fixed start" in message and "`x`" in message and "`y`" in message


def test_sign_aliases_with_agreeing_fixed_starts_are_accepted():
    x, y = S("x"), S("y")
    variables = [var("x", start=1.0, fixed=True), var("y", start=-1.0, fixed=True)]
    cm = causalize(hand_dae("Agree", variables, [(x, -y), (der(x), -x)]))
    assert len(cm.initial_equations) == 1 and len(cm.states) == 1


def test_constant_alias_and_its_fixed_start():
    x, y, p = S("x"), S("y"), S("p")
    variables = [var("x", start=3.0, fixed=True), var("y"), var("p", "parameter", binding=3.0)]
    cm = causalize(hand_dae("Const", variables, [(x, p), (y, 2 * x + TIME)]))
    assert dict(cm.aliases)[x] == p and cm.states == () and cm.initial_equations == ()
    assert close(evaluate(cm, {}, time=1.0)[y], 7.0)
    bad = [var("x", start=1.0, fixed=True), var("y"), var("p", "parameter", binding=3.0)]
    with pytest.raises(Exception) as err:
        causalize(hand_dae("Const", bad, [(x, p), (y, 2 * x + TIME)]))
    assert "`x`" in err.value.message and "fixed start" in err.value.message


def test_connect_sets_are_alias_eliminated():
    cm = causalize(component_mass_spring())
    eliminated = {s.name for s, _ in cm.aliases}
    assert {"inertia.flange_a.phi", "spring.flange_b.phi", "fixed.flange.phi",
            "spring.flange_a.tau", "damper.flange_b.tau"} <= eliminated
    assert dict(cm.aliases)[S("fixed.flange.phi")] == S("fixed.phi0")


def test_initial_equations_are_substituted_through_aliases():
    x, y = S("x"), S("y")
    dae = hand_dae("Init", [var("x"), var("y")], [(x, y), (der(x), -x)],
                   initial=[(der(x), 2.0)])
    cm = causalize(dae)
    (init,) = cm.initial_equations
    kept = cm.states[0]
    assert init.residual.free_symbols == {der(kept)}


def test_pendulum_without_start_values_still_selects_two_states():
    """All starts 0 make every pivot 2x, 2y vanish: a generic point decides instead."""
    x, y, vx, vy, lam = (S(n) for n in ("x", "y", "vx", "vy", "lambda"))
    L, g, m = S("L"), S("g"), S("m")
    variables = [var(n) for n in ("x", "y", "vx", "vy", "lambda")]
    variables += [var(k, "parameter", binding=v) for k, v in PEND.items()]
    eqs = [(der(x), vx), (der(y), vy), (m * der(vx), -lam * x), (m * der(vy), -lam * y - m * g),
           (x**2 + y**2, L**2)]
    cm = causalize(hand_dae("PendulumNoStart", variables, eqs))
    assert len(cm.states) == 2 and {s.name for s in cm.states} in ({"x", "vx"}, {"y", "vy"})


def test_index_reduction_through_an_input_is_reported():
    x, v, f, u = S("x"), S("v"), S("f"), S("u")
    variables = [var("x"), var("v"), var("f"), var("u", "input")]
    dae = hand_dae("InputConstraint", variables, [(der(x), v), (der(v), f - x), (x, u)])
    with pytest.raises(StructureError) as err:
        causalize(dae)
    assert "time derivative of the input `u`" in err.value.message
    assert err.value.span.line == 4


def test_fixed_without_start_means_start_zero():
    x = S("x")
    cm = causalize(hand_dae("FixedZero", [var("x", fixed=True)], [(der(x), 1 - x)]))
    (init,) = cm.initial_equations
    assert init.residual == x and cm.state_starts == (0.0,)

