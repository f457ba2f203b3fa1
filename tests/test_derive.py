"""pshev derive on the four stage models: exact agreement with the seed's jerk laws and rate limits.

Under the convention of docs/derive.md (torques positive when they accelerate their member,
the MSL flange convention; I_MG1 stands for the seed's I_MG1 + I_S1), each derived law is
compared with the paper's equation as printed where the print is consistent, and as corrected
(docs/derive.md, seed/NOTES.md) where it is not, by sympy.simplify(derived - expected) == 0.
"""
from __future__ import annotations

import json

import pytest
import sympy

from compiler.symbolic import derive, solve_for
from compiler.symbolic import formats
from pshev_dsl import api

S = sympy.Symbol
i0, i1, i2 = S("i0"), S("i1"), S("i2")
I_MG1, I_MG2, I_R, I_C = S("I_MG1"), S("I_MG2"), S("I_R"), S("I_C")
m, R_t, I_tire, n_tire = S("m"), S("R_t"), S("I_tire"), S("n_tire")
j_set = S("j_set")


def d(name, k=1):
    return S("der(" * k + name + ")" * k)


dT1, dT2, dTf = d("MG1.tau"), d("MG2.tau"), d("T_f")
thR, thC, th1, th2 = d("ring.phi", 3), d("carrier.phi", 3), d("MG1.phi", 3), d("MG2.phi", 3)

I_j = (2 * I_tire + m * R_t**2) / (i0 * R_t)          # after eq (20)
J_eq = I_MG1 * i1**2 + I_MG2 * i2**2 + I_R            # the bracket of eq (19)-(26)
PAPER = {n_tire: 2}                                    # eq (19) counts two tyre inertias

KNOWNS = {
    "EVLocked": ["der(MG1.tau)", "der(MG2.tau)", "der(T_f)", "der(der(der(ring.phi)))"],
    "EVOpening": ["der(MG1.tau)", "der(MG2.tau)", "der(T_f)", "der(der(der(ring.phi)))",
                  "der(der(der(carrier.phi)))"],
    "Motoring": ["der(MG1.tau)", "der(MG2.tau)", "der(T_f)", "der(der(der(MG1.phi)))",
                 "der(der(der(MG2.phi)))"],
}
KNOWNS["ECVT"] = KNOWNS["Motoring"]


@pytest.fixture(scope="module")
def jerk():
    """The derived jerk law of each stage (one derivation per stage for the whole module)."""
    return {stage: derive(api.load(f"PSHEV.Stages.{stage}").dae(), "der(vehicle.a)", kn)
            for stage, kn in KNOWNS.items()}


def same(a, b) -> bool:
    return sympy.simplify(sympy.sympify(a).subs(PAPER) - sympy.sympify(b).subs(PAPER)) == 0


# ---------------------------------------------------------------- stage (a): eq (20), (22)
def test_stage_a_jerk_is_eq20(jerk):
    law = jerk["EVLocked"].expression
    eq20 = (i2 * dT2 - J_eq * thR - dTf / i0) / I_j
    assert same(law.subs(dT1, 0), eq20)              # T_MG1 = 0 in stage (a)
    assert same(law, eq20 + i1 * dT1 / I_j)          # the MG1 term, if MG1 were commanded


def test_stage_a_rate_limit_is_eq22_corrected(jerk):
    lim = solve_for(jerk["EVLocked"], "der(MG2.tau)", "j_set").solved
    eq22 = (j_set * I_j + J_eq * thR + dTf / i0) / i2  # +dT_f/dt/i0, not -d2T_f/dt2/i0
    assert same(lim.subs(dT1, 0), eq22)


# ---------------------------------------------------------------- stage (b): eq (24)-(26)
def test_stage_b_jerk_is_eq24_plus_carrier_term(jerk):
    law = jerk["EVOpening"].expression
    eq24 = (dT1 * i1 + dT2 * i2 - dTf / i0 - thR * J_eq) / I_j
    assert same(law.subs(thC, 0), eq24)              # the paper holds the engine still
    carrier = (I_MG1 * i1 * (1 - i1) + I_MG2 * i2 * (1 - i2)) * thC / I_j
    assert same(law, eq24 - carrier)


def test_stage_b_rate_limits_are_eq25_eq26_corrected(jerk):
    law = jerk["EVOpening"]
    lim2 = solve_for(law, "der(MG2.tau)").solved.subs(thC, 0)
    lim1 = solve_for(law, "der(MG1.tau)").solved.subs(thC, 0)
    assert same(lim2, (-dT1 * i1 + J_eq * thR + dTf / i0 + j_set * I_j) / i2)  # / i2 added
    assert same(lim1, (-dT2 * i2 + J_eq * thR + dTf / i0 + j_set * I_j) / i1)  # / i1 added


# ---------------------------------------------------------------- stages (c)/(d): eq (27)-(32)
def _eq30_corrected():
    """Eq (30) with the rate of the carrier-torque estimate (28) substituted (it depends on
    the motor torques), without the separate I_c term (the estimate is the torque at the
    lever node, already net of the carrier inertia), and eq (17) for the ring."""
    dTc_est = (i1 - 1) * dT1 + (i2 - 1) * dT2 - (i1 - 1) * I_MG1 * th1 - (i2 - 1) * I_MG2 * th2
    thR17 = ((1 - i1) * th2 - (1 - i2) * th1) / (i2 - i1)
    return (dT1 + dT2 + dTc_est - I_MG1 * th1 - I_MG2 * th2 - I_R * thR17 - dTf / i0) / I_j


@pytest.mark.parametrize("stage", ["Motoring", "ECVT"])
def test_stages_c_d_jerk_is_eq30_corrected(jerk, stage):
    assert same(jerk[stage].expression, _eq30_corrected())


def test_stages_c_d_have_the_same_law(jerk):
    assert sympy.simplify(jerk["Motoring"].expression - jerk["ECVT"].expression) == 0


def test_stages_c_d_rate_limits_are_eq31_eq32_corrected(jerk):
    law = jerk["Motoring"]
    rest = _eq30_corrected() * I_j                   # I_j * j as a function of the rates
    rest2 = sympy.expand(rest - rest.diff(dT2) * dT2)
    rest1 = sympy.expand(rest - rest.diff(dT1) * dT1)
    assert same(solve_for(law, "der(MG2.tau)").solved, (j_set * I_j - rest2) / i2)
    assert same(solve_for(law, "der(MG1.tau)").solved, (j_set * I_j - rest1) / i1)
    # the coefficient of the limited rate is i2 (i1), not the 1 that eq (31)/(32) imply
    assert same(rest.diff(dT2), i2) and same(rest.diff(dT1), i1)


def test_eq27_form_is_the_sum_of_ring_and_carrier_balances():
    """Eq (27) with T_c_axle the TDS torque on the carrier (every member's inertia, all
    external torques): the derivation in those knowns is ambiguous, because the carrier's own
    balance ties them together -- the reason eq (31)/(32) cannot hold the others fixed."""
    from compiler.symbolic import DerivationError
    dae = api.load("PSHEV.Stages.Motoring").dae()
    knowns = ["der(MG1.tau)", "der(MG2.tau)", "der(T_c_axle)", "der(T_f)",
              "der(der(der(carrier.phi)))", "der(der(der(ring.phi)))"]
    with pytest.raises(DerivationError, match="ambiguous") as err:
        derive(dae, "der(vehicle.a)", knowns)
    assert "der(T_c_axle)" in err.value.message


# ---------------------------------------------------------------- request forms and results
def test_solve_for_through_derive_matches_solve_for(jerk):
    dae = api.load("PSHEV.Stages.EVLocked").dae()
    r = derive(dae, "der(vehicle.a)", KNOWNS["EVLocked"], solve_for="der(MG2.tau)",
               given="der(vehicle.a)=j_set")
    assert r.solve_for == dT2 and r.given == j_set
    assert sympy.simplify(r.solved - solve_for(jerk["EVLocked"], "der(MG2.tau)").solved) == 0


def test_result_names_parameters_by_the_paper_and_records_use(jerk):
    r = jerk["EVLocked"]
    assert {s.name for s in r.parameter_values} == {"i0", "i1", "i2", "I_MG1", "I_MG2", "I_R",
                                                     "I_tire", "R_t", "m", "n_tire"}
    assert r.parameter_values[i1] == pytest.approx(-3.179)
    assert r.level == 3 and r.unused_knowns() == ()
    texts = [t for t, _, _ in r.equations_used]
    assert any("J*a = flange_a.tau + flange_b.tau" in t for t in texts)   # the ring
    assert max(n for _, _, n in r.equations_used) == 3                   # lever kinematics


def test_jerk_target_may_be_written_as_vehicle_jerk_or_an_expression(jerk):
    dae = api.load("PSHEV.Stages.EVLocked").dae()
    by_jerk = derive(dae, "vehicle.jerk", KNOWNS["EVLocked"]).expression
    scaled = derive(dae, "2*der(vehicle.a)", KNOWNS["EVLocked"]).expression
    assert sympy.simplify(by_jerk - jerk["EVLocked"].expression) == 0
    assert sympy.simplify(scaled - 2 * jerk["EVLocked"].expression) == 0


# ---------------------------------------------------------------- output formats
def test_json_expression_sympifies_back_with_its_symbol_map(jerk):
    r = solve_for(jerk["EVOpening"], "der(MG1.tau)")
    out = json.loads(json.dumps(formats.to_json(r)))
    table = {S(n): S(e["name"]) for n, e in out["symbols"].items()}
    back = sympy.sympify(out["expression"]).xreplace(table)
    assert sympy.simplify(back - r.expression) == 0
    solved = sympy.sympify(out["solved"]["expression"]).xreplace(table)
    assert sympy.simplify(solved - r.solved) == 0
    entry = out["symbols"]["der3_carrier_phi"]
    assert entry == {"name": "der(der(der(carrier.phi)))", "role": "known",
                     "variable": "carrier.phi", "order": 3}
    assert out["symbols"]["i2"]["value"] == pytest.approx(2.342)
    assert out["symbols"]["j_set"]["role"] == "given"


def test_latex_and_text_name_the_quantities(jerk):
    r = solve_for(jerk["EVLocked"], "der(MG2.tau)")
    tex = formats.to_latex(r)
    assert r"\dddot{\varphi_{\mathrm{ring}}}" in tex and r"\dot{\tau_{\mathrm{MG2}}}" in tex
    text = formats.to_text(r)
    assert text.startswith("PSHEV.Stages.EVLocked: der(vehicle.a) =")
    assert "solved for der(MG2.tau)" in text and "i2 = 2.342" in text


def test_generated_functions_parse_flatten_and_compute_the_law(jerk, tmp_path):
    r = solve_for(jerk["Motoring"], "der(MG1.tau)")
    fn = formats.to_pshev(r, "limitMG1")
    src = tmp_path / "Use.pshev"
    src.write_text("package Use\n" + fn + "\n"
                   "  model Call\n"
                   "    Real y = limitMG1(7, 2.5, 30.0, -4.0, 12.0, m=1600);\n"
                   "  end Call;\n"
                   "end Use;\n")
    res = api.load(str(src), "Use.Call").simulate(stop=0.0, progress=False)
    values = {**r.parameter_values, m: 1600.0}
    args = {j_set: 7, dT2: 2.5, dTf: 30.0, th1: -4.0, th2: 12.0}
    expected = float(r.solved.xreplace({**values, **args}))
    assert res["y"][0] == pytest.approx(expected, rel=1e-12)


def test_committed_stage_laws_are_current(jerk):
    """models/PSHEV/Stages/Laws.pshev is what `pshev derive --stage-laws` writes now."""
    from helpers import PROJECT_ROOT
    from pshev_dsl.commands.derive import STAGE_LAWS, stage_laws_text
    assert all(kn == KNOWNS[stage] for stage, _, kn, _ in STAGE_LAWS)
    committed = (PROJECT_ROOT / "models" / "PSHEV" / "Stages" / "Laws.pshev").read_text()
    assert committed == stage_laws_text(jerk)
