"""Initialization as OpenModelica and Dymola do it (issue 13): start values complete an
under-determined initial problem, a consistent over-determined one is checked, discrete
initial equations are solved, and --strict-init keeps the old errors (docs/initialization.md)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.diagnostics import InitializationError
from test_analytic import lever_reference

J1, J2, RATIO, TAU = 0.2, 3.0, 4.0, 1.5
A1 = TAU / (J1 + J2 / RATIO ** 2)  # acceleration of inertia1 behind the ideal gear

GEAR = """model Gear "Ideal gear (index 3) driven by a constant torque"
  Rotational.Components.Inertia inertia1(J=0.2{m1});
  Rotational.Components.IdealGear idealGear(ratio=4);
  Rotational.Components.Inertia inertia2(J=3{m2});
  Rotational.Sources.ConstantTorque tq(tau_constant=1.5);
equation
  connect(tq.flange, inertia1.flange_a);
  connect(inertia1.flange_b, idealGear.flange_a);
  connect(idealGear.flange_b, inertia2.flange_a);
end Gear;
"""

# The same gear and a three-node planetary lever written with equations only (no library),
# so that another Modelica tool reads the same text.
GEAR_FLAT = """model GearFlat "Two inertias tied by an ideal gear (index 3)"
  parameter Real J1 = 0.2;
  parameter Real J2 = 3;
  parameter Real ratio = 4;
  parameter Real tau = 1.5;
  Real phi1(start = 0.4{f});
  Real w1(start = 2{f});
  Real phi2(start = {phi2}{f});
  Real w2(start = 0.5{f});
  Real t1;
  Real t2;
equation
  der(phi1) = w1;
  J1*der(w1) = tau - t1;
  der(phi2) = w2;
  J2*der(w2) = t2;
  phi1 = ratio*phi2;
  t2 = ratio*t1;
end GearFlat;
"""

LEVER_FLAT = """model Lever3 "Sun, carrier and ring inertias on a planetary lever (index 3)"
  parameter Real i = -2.5;
  parameter Real JS = 0.05;
  parameter Real JC = 0.4;
  parameter Real JR = 0.2;
  Real phiS(start = 0.3);
  Real wS(start = -4);
  Real phiC(start = 0.1);
  Real wC(start = 1);
  Real phiR(start = 0.02);
  Real wR(start = 3);
  Real tS;
  Real tC;
  Real tR;
equation
  der(phiS) = wS;
  JS*der(wS) = 2 + tS;
  der(phiC) = wC;
  JC*der(wC) = 1 - 0.3*wC + tC;
  der(phiR) = wR;
  JR*der(wR) = -0.5*wR + tR;
  phiS = i*phiR + (1 - i)*phiC;
  tR + i*tS = 0;
  tC + (1 - i)*tS = 0;
end Lever3;
"""

PULSE = """model PulseInit "The MSL Blocks.Sources.Pulse (4.0) integrated: count and T_start from
  the {kind} (startTime before the start, so the first pulse is already running)"
  parameter Real amplitude = 2;
  parameter Real width = 30;
  parameter Real period = 0.4;
  parameter Real offset = 0.5;
  parameter Real startTime = -0.05;
  parameter Real T_width = period*width/100;
  Real y;
  Real x(start = 0, fixed = true);
  discrete Real T_start "Start time of the current period";
  Integer count "Period count";
{section}
equation
  when integer((time - startTime)/period) > pre(count) then
    count = pre(count) + 1;
    T_start = time;
  end when;
  y = offset + (if time < startTime then 0 else if time < T_start + T_width then amplitude else 0);
  der(x) = y;
end PulseInit;
"""
PULSE_SECTIONS = {
    "initial equation": "initial equation\n  count = integer((time - startTime)/period);\n"
                        "  T_start = startTime + count*period;",
    "initial algorithm": "initial algorithm\n  count := integer((time - startTime)/period);\n"
                         "  T_start := startTime + count*period;",
}

BOOLEAN = """model BooleanInit "A Boolean set by an initial equation, cleared at t = 0.5"
  Boolean on;
  Real z(start = 0, fixed = true);
initial equation
  on = true;
equation
  when time > 0.5 then
    on = false;
  end when;
  der(z) = if on then 1 else 0;
end BooleanInit;
"""

TWO_FREE = """model TwoFree "One initial equation for two states: the one with a start keeps it"
  Real x{x};
  Real y{y};
initial equation
  x + y = 1;
equation
  der(x) = -x;
  der(y) = -2*y;
end TwoFree;
"""


def write(tmp_path, text, name="m.pshev") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def gear(tmp_path, m1="", m2=""):
    return api.load(write(tmp_path, GEAR.format(m1=m1, m2=m2)))


def sim(model, **kw):
    kw.setdefault("progress", False)
    kw.setdefault("tolerance", 1e-10)
    kw.setdefault("method", "DOP853")
    return model.simulate(**kw)


def assert_gear(res, phi0, w0):
    t = res.time
    phi1 = phi0 + w0 * t + 0.5 * A1 * t ** 2
    np.testing.assert_allclose(res["inertia1.phi"], phi1, atol=1e-8)
    np.testing.assert_allclose(res["inertia1.w"], w0 + A1 * t, atol=1e-8)
    np.testing.assert_allclose(res["inertia2.phi"], phi1 / RATIO, atol=1e-8)


# start values complete an under-determined problem -----------------------------------------
def test_gear_with_start_values_and_no_fixed_uses_the_starts_of_the_states(tmp_path):
    m = gear(tmp_path, ", phi(start=0.1), w(start=2)", ", phi(start=0.025), w(start=0.5)")
    res = sim(m, stop=1.0, interval=0.1)
    assert_gear(res, 0.1, 2.0)
    note = " ".join(res.stats.notes)
    assert "under-specified" in note and "inertia1.phi = 0.1" in note and "inertia1.w = 2" in note


def test_start_on_the_side_that_is_not_a_state_is_used(tmp_path):
    """The states are inertia1's; only inertia2 has starts: they are used, not the default 0."""
    m = gear(tmp_path, m2=", phi(start=0.3), w(start=0.5)")
    assert [s.name for s in m.causal().states] == ["inertia1.phi", "inertia1.w"]
    res = sim(m, stop=1.0, interval=0.1)
    assert_gear(res, 0.3 * RATIO, 0.5 * RATIO)
    assert "inertia2.w = 0.5 (the start of a variable that is not a state)" in res.stats.notes[0]


def test_gear_without_any_start_starts_at_rest(tmp_path):
    res = sim(gear(tmp_path), stop=1.0, interval=0.1)
    assert_gear(res, 0.0, 0.0)
    assert "no start given: the default" in res.stats.notes[0]


def test_lever_drivetrain_with_starts_and_no_fixed_matches_the_reduced_lever_ode(tmp_path):
    """tests/models/ravigneaux.pshev's LeverDrivetrain with every `fixed = true` removed and
    the engine and load starts equal to the carrier's and the ring's (the spring-dampers'
    relative states, stateSelect = prefer, start at 0). The selected states are mg1, mg2 (no
    start) and the relative ones: the carrier and ring starts complete the problem."""
    text = open(model_path("ravigneaux.pshev")).read().replace(", fixed=true", "")
    text = text.replace("phi(start=0.01), w(start=19)", "phi(start=0), w(start=20)")
    text = text.replace("phi(start=-0.02), w(start=30.5)", "phi(start=0), w(start=30)")
    assert "fixed" not in text and text.count("w(start=") == 4
    m = api.load(write(tmp_path, text), "LeverDrivetrain")
    res = sim(m, start=0.0, stop=1.5, interval=5e-3, method="Radau")
    ref = lever_reference(res.time, s0=(0.0, 0.0, 0.0, 0.0, 30.0, 20.0, 20.0, 30.0))
    for name, expected in ref.items():
        scale = max(1.0, float(np.max(np.abs(expected))))
        np.testing.assert_allclose(res[name], expected, atol=1e-6 * scale, err_msg=name)
    note = res.stats.notes[0]
    assert "under-specified" in note and "carrierInertia.w = 20.0 (the start of a variable" \
        in note and "ringInertia.w = 30.0 (the start of a variable" in note


def lever_ode(t, y, i=-2.5, JS=0.05, JC=0.4, JR=0.2):
    """Lever3 reduced to the carrier and ring: unknowns aC, aR and the sun torque tS."""
    _, wC, _, wR = y
    A = np.array([[JS * (1 - i), JS * i, -1.0], [JC, 0.0, 1 - i], [0.0, JR, i]])
    b = np.array([2.0, 1 - 0.3 * wC, -0.5 * wR])
    aC, aR, _ = np.linalg.solve(A, b)
    return [wC, aC, wR, aR]


def test_planetary_lever_with_consistent_starts_matches_scipy_on_the_reduced_ode(tmp_path):
    m = api.load(write(tmp_path, LEVER_FLAT))
    res = sim(m, stop=1.0, interval=0.05)
    ref = solve_ivp(lever_ode, (0, 1), [0.1, 1.0, 0.02, 3.0], t_eval=res.time, rtol=1e-11,
                    atol=1e-12)
    for k, name in enumerate(["phiC", "wC", "phiR", "wR"]):
        np.testing.assert_allclose(res[name], ref.y[k], atol=1e-7, err_msg=name)
    np.testing.assert_allclose(res["wS"], -2.5 * ref.y[3] + 3.5 * ref.y[1], atol=1e-7)


def test_contradicting_starts_are_noted_and_the_constraint_holds(tmp_path):
    """wS(start = -5.5) contradicts the lever (i*wR + (1 - i)*wC = -4): which start gives
    way depends on the selected states; the note names it with its initial value."""
    m = api.load(write(tmp_path, LEVER_FLAT.replace("wS(start = -4)", "wS(start = -5.5)")))
    res = sim(m, stop=0.1, interval=0.05)
    wS, wC, wR = res["wS"][0], res["wC"][0], res["wR"][0]
    assert wS == pytest.approx(-2.5 * wR + 3.5 * wC, abs=1e-12)
    unused = [n for n in res.stats.notes if n.startswith("start values not used")]
    assert len(unused) == 1
    assert f"wS (start -5.5, initial value {wS:.6g})" in unused[0] or \
        f"wC (start 1.0, initial value {wC:.6g})" in unused[0] or \
        f"wR (start 3.0, initial value {wR:.6g})" in unused[0], unused[0]


@pytest.mark.parametrize("x, y, x0", [("(start = 0.2)", "", 0.2), ("", "(start = 0.7)", 0.3),
                                      ("(start = 0.2, stateSelect = StateSelect.prefer)",
                                       "(start = 0.7)", 0.2),
                                      ("(start = 0.2)",
                                       "(start = 0.7, stateSelect = StateSelect.prefer)", 0.3)])
def test_the_state_with_a_start_or_the_higher_stateselect_keeps_its_start(tmp_path, x, y, x0):
    res = sim(api.load(write(tmp_path, TWO_FREE.format(x=x, y=y))), stop=1.0, interval=0.25)
    np.testing.assert_allclose(res["x"], x0 * np.exp(-res.time), atol=1e-8)
    np.testing.assert_allclose(res["y"], (1 - x0) * np.exp(-2 * res.time), atol=1e-8)


# over-determined problems --------------------------------------------------------------------
def test_fixed_speeds_on_both_sides_of_an_ideal_gear_are_checked_and_accepted(tmp_path):
    m = gear(tmp_path, ", phi(start=1.2, fixed=true), w(start=2, fixed=true)",
             ", phi(start=0.3, fixed=true), w(start=0.5, fixed=true)")
    res = sim(m, stop=1.0, interval=0.1)
    assert_gear(res, 1.2, 2.0)
    assert res.stats.notes[0].startswith("the initial conditions are over-determined but "
                                         "consistent: 'inertia2.phi = 0.3 (fixed start)'")
    assert len(res.stats.notes) == 1  # no start was tried in place of a fixed one


def test_rigid_lever_with_every_inertia_fixed_consistently_is_accepted(tmp_path):
    """LeverDrivetrain with mg1 and mg2 fixed too, at the lever's speeds: 4 equations are
    redundant, and the run is the one of the 8 fixed starts (the reduced lever ODE)."""
    text = open(model_path("ravigneaux.pshev")).read()
    for name, w in (("mg1(J=J_S1", -3.179 * 30 + 4.179 * 20), ("mg2(J=J_S2", 2.342 * 30 - 1.342 * 20)):
        text = text.replace(name, f"{name}, phi(start=0, fixed=true), w(start={w!r}, fixed=true)")
    res = sim(api.load(write(tmp_path, text), "LeverDrivetrain"), stop=0.5, interval=5e-3,
              method="Radau")
    ref = lever_reference(res.time)
    for name, expected in ref.items():
        scale = max(1.0, float(np.max(np.abs(expected))))
        np.testing.assert_allclose(res[name], expected, atol=1e-6 * scale, err_msg=name)
    assert len(res.stats.notes) == 1 and "over-determined but consistent" in res.stats.notes[0]


def test_inconsistent_fixed_speeds_are_an_error_naming_both_equations(tmp_path):
    m = gear(tmp_path, ", phi(start=1.2, fixed=true), w(start=2, fixed=true)",
             ", phi(start=0.3, fixed=true), w(start=0.6, fixed=true)")
    with pytest.raises(InitializationError) as err:
        sim(m, stop=0.1)
    text = err.value.render()
    assert ("inconsistent: 'inertia2.w = 0.6 (fixed start)' does not hold (residual -0.1) "
            "when 'inertia1.w = 2.0 (fixed start)' holds") in text
    assert "inertia1.w = 2" in text


# discrete initial equations ------------------------------------------------------------------
@pytest.mark.parametrize("kind", sorted(PULSE_SECTIONS))
def test_pulse_counter_and_period_start_are_set_by_the_initial_section(tmp_path, kind):
    """count = 0 and T_start = -0.05 at t = 0: the pulse is on until 0.07, then from 0.35 and
    0.75 for 0.12 s each, so x(1) = 0.5 + 2*(0.07 + 0.12 + 0.12) = 1.12."""
    text = PULSE.format(kind=kind, section=PULSE_SECTIONS[kind])
    res = sim(api.load(write(tmp_path, text)), stop=1.0, interval=0.01, method="LSODA")
    assert res["count"][0] == 0 and res["T_start"][0] == pytest.approx(-0.05, abs=1e-15)
    on = (res.time < 0.07) | ((res.time >= 0.35) & (res.time < 0.47)) | \
         ((res.time >= 0.75) & (res.time < 0.87))
    phase = (res.time + 0.05) % 0.4
    mid = (np.abs(phase - 0.12) > 1e-6) & (phase > 1e-6) & (phase < 0.4 - 1e-6)  # no switch
    np.testing.assert_array_equal(res["y"][mid], np.where(on, 2.5, 0.5)[mid])
    assert res["x"][-1] == pytest.approx(1.12, abs=1e-8)


def test_boolean_initial_equation_sets_the_value_a_when_clause_later_changes(tmp_path):
    res = sim(api.load(write(tmp_path, BOOLEAN)), stop=1.0, interval=0.1, method="LSODA")
    assert res["on"][0] == 1 and res["on"][-1] == 0
    assert res["z"][-1] == pytest.approx(0.5, abs=1e-8)


PRE = """model PreInit "pre(count) set by an initial equation (count = pre(count) there)"
  Integer count;
  Real x(start = 0, fixed = true);
initial equation
  pre(count) = 3;
equation
  when time > 0.5 then
    count = pre(count) + 1;
  end when;
  der(x) = count;
end PreInit;
"""


def test_initial_equation_on_a_pre_value_sets_the_discrete_variable(tmp_path):
    res = sim(api.load(write(tmp_path, PRE)), stop=1.0, interval=0.25, method="LSODA")
    assert res["count"][0] == 3 and res["count"][-1] == 4
    assert res["x"][-1] == pytest.approx(3 * 0.5 + 4 * 0.5, abs=1e-8)


# --strict-init -------------------------------------------------------------------------------
def test_strict_init_keeps_the_under_specified_error(tmp_path):
    m = gear(tmp_path, ", phi(start=0.1), w(start=2)")
    with pytest.raises(InitializationError, match="under-specified: nothing determines the "
                                                  "start values of inertia1.phi, inertia1.w"):
        sim(m, stop=0.1, strict_init=True)


def test_strict_init_keeps_the_over_specified_error(tmp_path):
    m = gear(tmp_path, ", phi(start=1.2, fixed=true), w(start=2, fixed=true)",
             ", phi(start=0.3, fixed=true), w(start=0.5, fixed=true)")
    with pytest.raises(InitializationError, match="over-specified: 2 initial equations too "
                                                  "many: 'inertia2.phi = 0.3 \\(fixed start\\)'"):
        sim(m, stop=0.1, strict_init=True)


def pshev(*args):
    return subprocess.run([sys.executable, "-m", "pshev_dsl", *args], capture_output=True,
                          text=True)


def test_cli_check_notes_the_starts_and_strict_init_refuses(tmp_path):
    path = write(tmp_path, GEAR.format(m1=", phi(start=0.1), w(start=2)", m2=""))
    ok = pshev("check", path)
    assert ok.returncode == 0 and "note: the initial conditions are under-specified" in ok.stdout
    strict = pshev("check", "--strict-init", path)
    assert strict.returncode == 2 and "error: the initial conditions are under-specified" \
        in strict.stderr
    sim_strict = pshev("simulate", "--strict-init", path, "--out", str(tmp_path / "o.csv"))
    assert sim_strict.returncode == 2 and "under-specified" in sim_strict.stderr


# cross-check with rumoca (another Modelica compiler), where it is installed ------------------
def rumoca_run(text, times):
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    model = rm.Session().loads(text)
    dt = float(times[1] - times[0])
    r = model.simulate(t=(float(times[0]), float(times[-1])), dt=dt,
                       config=rm.SimConfig(rtol=1e-11, atol=1e-11))
    return {n: np.interp(times, np.asarray(r.time), np.asarray(r[n])) for n in r.names}


CROSS = {"gear, starts without fixed": GEAR_FLAT.format(f="", phi2=0.1),
         "gear, consistent fixed on both sides": GEAR_FLAT.format(f=", fixed = true", phi2=0.1),
         "planetary lever, starts without fixed": LEVER_FLAT}


@pytest.mark.parametrize("case", sorted(CROSS))
def test_rumoca_gives_the_same_trajectories(tmp_path, case):
    text = CROSS[case]
    res = sim(api.load(write(tmp_path, text)), stop=1.0, interval=0.05)
    ref = rumoca_run(text, res.time)
    names = [n for n in ref if not n.startswith("$")]
    assert len(names) >= 6
    for n in names:
        np.testing.assert_allclose(res[n], ref[n], atol=1e-6, rtol=1e-6, err_msg=n)


def test_rumoca_also_refuses_the_inconsistent_gear(tmp_path):
    text = GEAR_FLAT.format(f=", fixed = true", phi2=0.2)
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    with pytest.raises(rm.RumocaError):
        rm.Session().loads(text).simulate(t=(0.0, 0.1), dt=0.05)
    with pytest.raises(InitializationError, match="inconsistent: 'phi2 = 0.2 \\(fixed start\\)'"):
        sim(api.load(write(tmp_path, text)), stop=0.1)

