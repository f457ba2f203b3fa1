"""Hand-built DAEs and CausalModels for the codegen and runtime tests (and the benchmark).

The structure pass is written in parallel, so these models are sorted by hand exactly as the
CausalModel contract describes. The tests at the bottom check the builders themselves.
"""
from __future__ import annotations

import sympy

from compiler.dae import DAE, DaeEquation, DaeVar, Experiment, der_symbol
from compiler.structure.causal import Assign, CausalModel, LinearSystem, NonlinearSystem

S = sympy.Symbol


def D(name: str) -> sympy.Symbol:
    return der_symbol(S(name))


def eq(residual, text: str = "") -> DaeEquation:
    return DaeEquation(residual, text or f"{residual} = 0")


def build(name, states, blocks, params=(), algebraics=(), aliases=(), initial=(), starts=None,
          experiment=None, derivatives=None, nominals=None) -> CausalModel:
    """states: names; params: [(name, binding)]; blocks over sympy symbols."""
    variables = [DaeVar(s, S(s), "continuous", start=(starts or {}).get(s),
                        nominal=(nominals or {}).get(s)) for s in states]
    variables += [DaeVar(a, S(a), "continuous") for a in algebraics]
    variables += [DaeVar(p, S(p), "parameter", binding=b) for p, b in params]
    ders = derivatives or [D(s) for s in states]
    dae = DAE(name=name, variables=tuple(variables), equations=(),
              derivatives={S(s): d for s, d in zip(states, ders)},
              parameter_order=tuple(S(p) for p, _ in params),
              experiment=experiment or Experiment())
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
    """n inertias joined by n-1 springs, the first driven by a constant torque, as the
    structure pass would sort it: spring phi_rel, spring tau, inertia a, der(w) = a."""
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
        left = S(f"spring{i - 1}.tau") if i > 1 else S("tau0")
        right = S(f"spring{i}.tau") if i < n else 0
        a = S(f"inertia{i}.a")
        blocks.append(Assign(a, (left - right) / S(f"inertia{i}.J")))
        blocks.append(Assign(D(f"inertia{i}.w"), a))
        blocks.append(Assign(D(f"inertia{i}.phi"), S(f"inertia{i}.w")))
        alg.append(f"inertia{i}.a")
        init += [eq(S(f"inertia{i}.phi"), f"inertia{i}.phi = 0"),
                 eq(S(f"inertia{i}.w"), f"inertia{i}.w = 0")]
    for i in range(1, n):
        aliases.append((S(f"spring{i}.flange_a.tau"), -S(f"spring{i}.tau")))
    return build(f"Chain{n}", states, blocks, params=params, algebraics=alg, aliases=aliases,
                 initial=init, experiment=Experiment(0.0, stop, None, 1e-6))


def test_chain_builder_shape():
    m = chain(3)
    assert [s.name for s in m.states] == ["inertia1.phi", "inertia1.w", "inertia2.phi",
                                          "inertia2.w", "inertia3.phi", "inertia3.w"]
    assert len(m.blocks) == 2 * 2 + 3 * 3
    assert len(m.initial_equations) == 6
