"""Hand-built DAEs and CausalModels for the codegen and runtime tests (and the benchmark).

The structure pass is written in parallel, so these models are sorted by hand exactly as the
CausalModel contract describes. The tests at the bottom check the builders themselves.
"""
from __future__ import annotations

import sympy

from compiler.dae import DAE, DaeEquation, DaeVar, Experiment, Relation, der_symbol
from compiler.structure.causal import Assign, CausalModel, LinearSystem, NonlinearSystem

S = sympy.Symbol


def D(name: str) -> sympy.Symbol:
    return der_symbol(S(name))


def eq(residual, text: str = "") -> DaeEquation:
    return DaeEquation(residual, text or f"{residual} = 0")


def build(name, states, blocks, params=(), algebraics=(), aliases=(), initial=(), starts=None,
          experiment=None, derivatives=None, nominals=None, relations=(),
          when_clauses=()) -> CausalModel:
    """states: names; params: [(name, binding)]; blocks over sympy symbols."""
    variables = [DaeVar(s, S(s), "continuous", start=(starts or {}).get(s),
                        nominal=(nominals or {}).get(s)) for s in states]
    variables += [DaeVar(a, S(a), "continuous") for a in algebraics]
    variables += [DaeVar(p, S(p), "parameter", binding=b) for p, b in params]
    ders = derivatives or [D(s) for s in states]
    dae = DAE(name=name, variables=tuple(variables), equations=(),
              derivatives={S(s): d for s, d in zip(states, ders)},
              parameter_order=tuple(S(p) for p, _ in params),
              relations=tuple(Relation(S(n), e) for n, e in relations),
              when_clauses=tuple(when_clauses), experiment=experiment or Experiment())
    return CausalModel(
        name=name, dae=dae, states=tuple(S(s) for s in states), derivatives=tuple(ders),
        blocks=tuple(blocks), aliases=tuple(aliases), initial_equations=tuple(initial),
        state_starts=tuple((starts or {}).get(s, 0) for s in states))


def mass_spring(m=1.0, k=4.0, d=0.4, x0=1.0, stop=10.0) -> CausalModel:
    """m x'' = -k x - d x' with x(0) = x0, x'(0) = 0; the spring force 'F' is computed."""
    x, v, F = S("x"), S("v"), S("F")
    blocks = [Assign(D("x"), v), Assign(F, -S("k") * x - S("d") * v),
              Assign(D("v"), F / S("m"))]
    initial = [eq(x - S("x0"), "x = x0"), eq(v, "v = 0")]
    return build("MassSpring", ["x", "v"], blocks,
                 params=[("m", m), ("k", k), ("d", d), ("x0", x0)], algebraics=["F"],
                 aliases=[(S("a"), D("v")), (S("minusF"), -F)], initial=initial,
                 experiment=Experiment(0.0, stop, None, 1e-6))


def chain(n: int, J=1.0, c=1e3, tau=1.0, stop=1.0) -> CausalModel:
    """n inertias joined by n-1 springs, the first driven by a constant torque tau0, as the
    structure pass would sort it: spring phi_rel, spring tau, inertia a, der(w) = a.
    J a_i = flange_a.tau + flange_b.tau = -tau_(i-1) + tau_i (MSL sign conventions)."""
    params = [("J", J), ("c", c), ("tau0", tau)]
    params += [(f"inertia{i}.J", S("J")) for i in range(1, n + 1)]
    params += [(f"spring{i}.c", S("c")) for i in range(1, n)]
    states, blocks, alg, aliases, init = [], [], [], [], []
    for i in range(1, n + 1):
        states += [f"inertia{i}.phi", f"inertia{i}.w"]
    for i in range(1, n):
        pr, tau_i = S(f"spring{i}.phi_rel"), S(f"spring{i}.tau")
        blocks.append(Assign(pr, S(f"inertia{i + 1}.phi") - S(f"inertia{i}.phi")))
        blocks.append(Assign(tau_i, S(f"spring{i}.c") * pr))
        alg += [f"spring{i}.phi_rel", f"spring{i}.tau"]
    for i in range(1, n + 1):
        left = -S(f"spring{i - 1}.tau") if i > 1 else S("tau0")  # flange_a.tau
        right = S(f"spring{i}.tau") if i < n else 0  # flange_b.tau
        a = S(f"inertia{i}.a")
        blocks.append(Assign(a, (left + right) / S(f"inertia{i}.J")))
        blocks.append(Assign(D(f"inertia{i}.w"), a))
        blocks.append(Assign(D(f"inertia{i}.phi"), S(f"inertia{i}.w")))
        alg.append(f"inertia{i}.a")
        init += [eq(S(f"inertia{i}.phi"), f"inertia{i}.phi = 0"),
                 eq(S(f"inertia{i}.w"), f"inertia{i}.w = 0")]
    for i in range(1, n):
        aliases.append((S(f"spring{i}.flange_a.tau"), -S(f"spring{i}.tau")))
    return build(f"Chain{n}", states, blocks, params=params, algebraics=alg, aliases=aliases,
                 initial=init, experiment=Experiment(0.0, stop, None, 1e-6))


def mass_matrix_entries(q, n: int):
    """M(q) of `coupled_masses` (diagonally dominant, so never singular)."""
    cos = sympy.cos
    return [[(3 + sympy.Rational(1, 2) * cos(q[i])) if i == j else sympy.Rational(2, 5) * cos(q[i] - q[j])
             for j in range(n)] for i in range(n)]


def coupled_masses(n: int, stop=3.0) -> CausalModel:
    """M(q) q'' = -k q - d q' + coupling + F sin(w t) e_1: one LinearSystem for the
    accelerations (n <= 3 is solved symbolically, larger numerically)."""
    q = [S(f"q{i}") for i in range(n)]
    v = [S(f"v{i}") for i in range(n)]
    a = [S(f"a{i}") for i in range(n)]
    k, d, kc, F, w = S("k"), S("d"), S("kc"), S("F"), S("w")
    rhs = []
    for i in range(n):
        b = -k * q[i] - d * v[i]
        if i > 0:
            b += kc * (q[i - 1] - q[i])
        if i < n - 1:
            b += kc * (q[i + 1] - q[i])
        if i == 0:
            b += F * sympy.sin(w * S("time"))
        rhs.append(b)
    system = LinearSystem(tuple(a), tuple(tuple(r) for r in mass_matrix_entries(q, n)),
                          tuple(rhs), equations=tuple(eq(0 * q[0], f"newton {i}") for i in range(n)))
    blocks = [system]
    states, init = [], []
    for i in range(n):
        blocks += [Assign(D(f"v{i}"), a[i]), Assign(D(f"q{i}"), v[i])]
        states += [f"q{i}", f"v{i}"]
        init += [eq(q[i] - S("q_start") * (i + 1), f"q{i} = {i + 1}*q_start"), eq(v[i], f"v{i} = 0")]
    return build(f"Coupled{n}", states, blocks,
                 params=[("k", 4.0), ("d", 0.3), ("kc", 1.5), ("F", 2.0), ("w", 3.0),
                         ("q_start", 0.2)],
                 algebraics=[f"a{i}" for i in range(n)], initial=init,
                 experiment=Experiment(0.0, stop, None, 1e-6))


def implicit_scalar(stop=4.0) -> CausalModel:
    """x' = -y + cos(t) with y^3 + y = x: a one-unknown NonlinearSystem."""
    x, y = S("x"), S("y")
    system = NonlinearSystem((y,), (y ** 3 + y - x,), start=(0.0,),
                             equations=(eq(y ** 3 + y - x, "y^3 + y = x"),), name="cubic block (y)")
    return build("ImplicitScalar", ["x"], [system, Assign(D("x"), -y + sympy.cos(S("time")))],
                 params=[("x0", 2.0)], algebraics=["y"], initial=[eq(x - S("x0"), "x = x0")],
                 experiment=Experiment(0.0, stop, None, 1e-6))


def implicit_pair(stop=4.0) -> CausalModel:
    """Two Newton unknowns with a torn inner variable w = y1 + sin(y2)/2."""
    x1, x2, y1, y2, w = S("x1"), S("x2"), S("y1"), S("y2"), S("w")
    res = (y1 ** 3 + w - x1, y2 + S("g") * w ** 2 - x2)
    system = NonlinearSystem((y1, y2), res, inner=(Assign(w, y1 + sympy.sin(y2) / 2),),
                             start=(0.0, 0.0), name="pair block (y1, y2)",
                             equations=(eq(res[0], "y1^3 + w = x1"), eq(res[1], "y2 + g*w^2 = x2")))
    t = S("time")
    blocks = [system, Assign(D("x1"), -y1 + sympy.sin(t)), Assign(D("x2"), -y2 + w / 10)]
    return build("ImplicitPair", ["x1", "x2"], blocks, params=[("g", 0.2)],
                 algebraics=["y1", "y2", "w"],
                 initial=[eq(x1 - 1, "x1 = 1"), eq(x2 + sympy.Rational(1, 2), "x2 = -0.5")],
                 experiment=Experiment(0.0, stop, None, 1e-6))


def vanishing_root(stop=2.0) -> CausalModel:
    """y^2 = x while x = 1 - t: the Newton block has no real root once t > 1."""
    x, y = S("x"), S("y")
    system = NonlinearSystem((y,), (y ** 2 - x,), start=(1.0,), name="root block (y)",
                             equations=(eq(y ** 2 - x, "y^2 = x"),))
    blocks = [system, Assign(D("x"), sympy.Integer(-1)), Assign(D("z"), y)]
    return build("VanishingRoot", ["x", "z"], blocks, algebraics=["y"],
                 initial=[eq(x - 1, "x = 1"), eq(S("z"), "z = 0")],
                 experiment=Experiment(0.0, stop, None, 1e-6))


def delayed_sine(T=0.3, A=2.0, f=1.5, stop=1.0) -> CausalModel:
    """x' = (if time < T then 0 else A*sin(2 pi f (time - T))): a time event at T."""
    t, rel = S("time"), S("$rel1")
    y = sympy.Piecewise((0, rel), (S("A") * sympy.sin(2 * sympy.pi * S("f") * (t - S("T"))), True))
    return build("DelayedSine", ["x"], [Assign(S("y"), y), Assign(D("x"), S("y"))],
                 params=[("T", T), ("A", A), ("f", f)], algebraics=["y"],
                 initial=[eq(S("x"), "x = 0")], relations=[("$rel1", t < S("T"))],
                 experiment=Experiment(0.0, stop, None, 1e-6))


def two_stiffness_oscillator(k1=4.0, k2=25.0, stop=4.0) -> CausalModel:
    """x'' = -(if x > 0 then k1 else k2) x: a state event at every zero of x."""
    x, v, rel = S("x"), S("v"), S("$rel1")
    k = sympy.Piecewise((S("k1"), rel), (S("k2"), True))
    blocks = [Assign(S("k"), k), Assign(D("x"), v), Assign(D("v"), -S("k") * x)]
    return build("TwoStiffness", ["x", "v"], blocks, params=[("k1", k1), ("k2", k2)],
                 algebraics=["k"], initial=[eq(x - 1, "x = 1"), eq(v, "v = 0")],
                 relations=[("$rel1", x > 0)], experiment=Experiment(0.0, stop, None, 1e-6))


def absolute_chain(n: int = 8) -> CausalModel:
    """States r_i; phi_i = phi_(i-1) + r_i (a recurrence, evaluated as a cumulative sum in
    vector mode); r_i' = -phi_i + phi_(i-1)/2, stiffer for longer chains."""
    blocks, states, init = [], [], []
    blocks.append(Assign(S("phi0"), S("base") * S("time")))
    for i in range(1, n + 1):
        phi, r = S(f"phi{i}"), S(f"r{i}")
        blocks.append(Assign(phi, S(f"phi{i - 1}") + r))
        states.append(f"r{i}")
        init.append(eq(r - sympy.Rational(1, i), f"r{i} = 1/{i}"))
    for i in range(1, n + 1):
        blocks.append(Assign(D(f"r{i}"), -S(f"phi{i}") + S(f"phi{i - 1}") / 2))
    return build(f"Absolute{n}", states, blocks, params=[("base", 0.3)],
                 algebraics=[f"phi{i}" for i in range(n + 1)], initial=init)


def test_chain_builder_shape():
    m = chain(3)
    assert [s.name for s in m.states] == ["inertia1.phi", "inertia1.w", "inertia2.phi",
                                          "inertia2.w", "inertia3.phi", "inertia3.w"]
    assert len(m.blocks) == 2 * 2 + 3 * 3
    assert len(m.initial_equations) == 6
