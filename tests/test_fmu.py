"""FMI 2.0 Model Exchange export (compiler/fmi/export.py, `pshev fmu`): FMPy (an independent
FMI importer, a test dependency) validates the FMU and simulates it with its own solver; the
result matches pshev's own under the MSL 2e-3 rule, and the analytic solution of
tests/models/native.pshev's Relay (a state relation and a time relation), for Model Exchange
(FMPy integrates) and Co-Simulation (the FMU's own DOPRI5). Hybrid models carry the C event
loop: CoupledClutches and the mode-transition scenario against pshev's run, the bouncing
ball and the sampled PI of tests/models/events.pshev against analytic answers. Refusals:
events only pshev's Python loop takes (terminate(), assert())."""
from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

from helpers import compare_with_reference, format_outcome, model_path
from compiler.runtime import cbackend
from pshev_dsl.cli import main

fmpy = pytest.importorskip("fmpy")
pytestmark = pytest.mark.skipif(cbackend.compiler() is None, reason="no C compiler")

NATIVE = model_path("native.pshev")
EVENTS = model_path("events.pshev")


def export(tmp_path, target, *extra):
    out = tmp_path / "m.fmu"
    assert main(["fmu", target, "--out", str(out), *extra]) == 0
    return out


def fmpy_run(fmu, names, stop, interval):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    r = fmpy.simulate_fmu(str(fmu), stop_time=stop, output=list(names),
                          output_interval=interval, relative_tolerance=1e-8)
    return {"time": np.asarray(r["time"]), **{n: np.asarray(r[n]) for n in names}}


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_first_fmu_validates_and_matches_pshev(tmp_path, kind):
    """Examples.First (a time event: the sine source's start): FMPy's run (ME: its CVode;
    CS: the FMU's own DOPRI5 at 1 ms communication steps) against pshev's DOPRI5 run, each
    signal within 2e-3 of its range (the MSL rule)."""
    from pshev_dsl import api

    fmu = export(tmp_path, "Examples.First", "--kind", kind)
    with zipfile.ZipFile(fmu) as z:
        files = set(z.namelist())
    assert {"modelDescription.xml", "sources/Examples_First.c",
            "binaries/linux64/Examples_First.so"} <= files
    names = ["inertia1.w", "inertia2.w", "inertia3.w", "inertia3.phi", "spring.phi_rel",
             "torque.tau", "damper.tau"]
    ours = api.load("Examples.First").simulate(progress=False, tolerance=1e-8)
    theirs = fmpy_run(fmu, names, 1.0, 1e-3)
    reference = {"time": ours.time, **{n: ours[n] for n in names}}
    outcome = compare_with_reference(theirs, reference, names)
    assert all(ok for ok, _ in outcome.values()), format_outcome(outcome)


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_relay_fmu_switches_at_the_state_event_and_the_time_event(tmp_path, kind):
    """x = exp(-2 t) until x = 0.5 (t1 = ln(2)/2), then 0.5 exp(-(t - t1)/2): within 1e-5
    in FMPy; y's right-hand side switches at the time event 0.5 (y matches pshev's within
    2e-3 of its range)."""
    from pshev_dsl import api

    fmu = export(tmp_path, NATIVE, "--model", "Relay", "--kind", kind)
    r = fmpy_run(fmu, ["x", "y"], 1.0, 1e-3)
    t1 = math.log(2) / 2
    t = r["time"]
    x = np.where(t < t1, np.exp(-2 * t), 0.5 * np.exp(-(t - t1) / 2))
    np.testing.assert_allclose(r["x"], x, atol=1e-5)
    ours = api.load(NATIVE, model="Relay").simulate(progress=False, tolerance=1e-9)
    outcome = compare_with_reference(r, {"time": ours.time, "y": ours["y"]}, ["y"])
    assert all(ok for ok, _ in outcome.values()), format_outcome(outcome)


def test_a_parameter_fixed_at_export_reaches_the_fmu(tmp_path):
    """Decay with --param a=3: x = exp(-3 t) in FMPy (within 1e-6)."""
    fmu = export(tmp_path, NATIVE, "--model", "Decay", "--param", "a=3")
    r = fmpy_run(fmu, ["x"], 1.0, 0.01)
    np.testing.assert_allclose(r["x"], np.exp(-3 * r["time"]), atol=1e-6)


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_a_state_start_value_set_in_the_fmu_is_used(tmp_path, kind):
    """Decay's x is initial="exact": FMPy sets its start to 2.5 before initialization and
    the FMU runs x = 2.5 exp(-a t), a = 2 (within 1e-6)."""
    fmu = export(tmp_path, NATIVE, "--model", "Decay", "--kind", kind)
    assert variables(fmu)["x"].initial == "exact"
    r = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output=["x"], output_interval=0.01,
                          relative_tolerance=1e-8, start_values={"x": 2.5})
    np.testing.assert_allclose(r["x"], 2.5 * np.exp(-2 * r["time"]), atol=1e-6)


def test_the_states_of_a_hybrid_fmu_are_calculated_not_settable(tmp_path):
    """A hybrid FMU fixes the discrete start values at export, and they depend on the states:
    its states are initial="calculated" with no start (FMI 2.0: not settable), listed among
    the initial unknowns, and the FMU validates; FMPy refuses to set one."""
    from fmpy import read_model_description

    fmu = export(tmp_path, EVENTS, "--model", "SampledPI")
    md = read_model_description(str(fmu))
    w = next(v for v in md.modelVariables if v.name == "w")
    assert (w.initial, w.start) == ("calculated", None)
    assert w in [u.variable for u in md.initialUnknowns]
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    with pytest.raises(Exception, match="w"):
        fmpy.simulate_fmu(str(fmu), stop_time=0.01, start_values={"w": 1.0})


def test_models_whose_events_the_c_loop_cannot_take_are_refused(tmp_path, capsys):
    """terminate() in a when-branch and assert() are pshev's Python event loop's: refused at
    export with the reason; a wrong file name too; no file is written."""
    out = tmp_path / "t.fmu"
    assert main(["fmu", EVENTS, "--model", "Terminates", "--out", str(out)]) == 2
    assert "calls assert() or terminate()" in capsys.readouterr().err
    assert main(["fmu", EVENTS, "--model", "AssertFails", "--out", str(out)]) == 2
    assert "assert()" in capsys.readouterr().err
    assert main(["fmu", "Examples.First", "--out", str(tmp_path / "x.zip")]) == 2
    assert "must name a .fmu file" in capsys.readouterr().err
    assert not out.exists()


def test_event_code_without_a_c_form_is_refused_with_the_reason(tmp_path, monkeypatch,
                                                                capsys):
    """When the event code's C translation fails (here made to fail), the export is refused
    with the translator's reason instead of an FMU without its events."""
    from compiler.codegen import emit_c_events

    def broken(self, freevars):
        raise emit_c_events.Unsupported("no C form for 'a construct' (made to fail)")

    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path))
    monkeypatch.setattr(cbackend, "_LOADED", {})
    monkeypatch.setattr(emit_c_events.EventC, "source", broken)
    out = tmp_path / "pi.fmu"
    assert main(["fmu", EVENTS, "--model", "SampledPI", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cannot be exported with its events: its event code has no C form" in err, err
    assert "made to fail" in err and not out.exists()


def variables(fmu) -> dict:
    from fmpy import read_model_description

    return {v.name: v for v in read_model_description(str(fmu)).modelVariables}


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_coupled_clutches_fmu_matches_pshev(tmp_path, kind):
    """MSL CoupledClutches (31 relations, friction modes, time events of the normal forces):
    FMPy's run (ME: CVode at 1e-8 over the FMU's event indicators, nextEventTime and
    fmi2NewDiscreteStates; CS: the FMU's own event loop) against pshev's run on the MSL
    reference signals (angles, speeds, and the clutch modes as discrete signals, which may
    differ only next to a switching time) under the 2e-3 rule."""
    from helpers import MSL_REFERENCE, read_signal_list
    from pshev_dsl import api

    target = "Modelica.Mechanics.Rotational.Examples.CoupledClutches"
    fmu = export(tmp_path, target, "--kind", kind)
    found = variables(fmu)
    assert found["clutch1.mode"].variability == "discrete"
    assert found["clutch1.locked"].variability == "discrete"
    names = [n for n in read_signal_list(MSL_REFERENCE / "CoupledClutches.signals.txt")
             if n != "time"]
    theirs = fmpy_run(fmu, names, 1.5, 1e-3)
    ours = api.load(target).simulate(progress=False)
    assert np.count_nonzero(np.diff(ours["clutch1.mode"])) >= 4  # the modes do switch
    outcome = compare_with_reference(theirs, {"time": ours.time, **{n: ours[n] for n in names}},
                                     names)
    assert all(ok for ok, _ in outcome.values()), format_outcome(outcome)


MT_SIGNALS = ["plant.engine.w", "plant.tds.phi_rel", "plant.tds.w_rel", "plant.mg1.i_q",
              "plant.mg2.i_q", "plant.halfShaft.phi_rel", "plant.vehicle.w",
              "plant.brakeB1.mode", "dccs.obs1.w", "dccs.obsT.w"]


@pytest.mark.parametrize("kind", ["cs", "me"])  # cold: 10 s, 3.5 s (the compile in the first)
def test_mode_transition_fmu_matches_pshev(tmp_path, kind):
    """PSHEV.Scenarios.ModeTransition (the DCCS: sampled when sample() clocks, observers,
    the brake's friction modes) from its start 3.0 to 3.8 s: FMPy's run against pshev's
    under the 2e-3 rule, for the plant's states, the brake mode and two observer values."""
    from pshev_dsl import api

    target = "PSHEV.Scenarios.ModeTransition"
    fmu = export(tmp_path, target, "--kind", kind)
    assert variables(fmu)["dccs.obs1.w"].variability == "discrete"
    theirs = fmpy_run(fmu, MT_SIGNALS, 3.8, 1e-3)
    assert theirs["time"][0] == 3.0
    ours = api.load(target).simulate(progress=False, stop=3.8)
    assert ours.stats.time_events >= 500  # the clocks tick
    outcome = compare_with_reference(
        theirs, {"time": ours.time, **{n: ours[n] for n in MT_SIGNALS}}, MT_SIGNALS)
    assert all(ok for ok, _ in outcome.values()), format_outcome(outcome)


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_bouncing_ball_fmu_reinit_at_the_analytic_bounce_times(tmp_path, kind):
    """reinit(v, -e pre(v)) at h < 0: the FMU's bounce counter and the time of the last
    bounce against the analytic bounce times (within 1e-6) up to t = 2.0 s."""
    from helpers import bounce_times

    fmu = export(tmp_path, EVENTS, "--model", "BouncingBall", "--kind", kind)
    r = fmpy_run(fmu, ["h", "bounces", "t_last"], 2.0, 1e-3)
    expected = bounce_times(n=10)
    seen = expected[expected <= 2.0]
    assert r["bounces"][-1] == len(seen)
    assert r["t_last"][-1] == pytest.approx(seen[-1], abs=1e-6)
    assert r["h"].min() > -1e-6


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_sampled_pi_fmu_follows_the_exact_zero_order_hold_recursion(tmp_path, kind):
    """SampledPI (when sample(0, 1e-3)): the FMU's speed and held torque at the samples
    against the exact ZOH recursion w(k+1) = a w(k) + b u(k), a = exp(-d T/J),
    b = (1 - a)/d: within 1e-6 of their ranges for CS (the FMU's DOPRI5), 5e-6 for ME
    (FMPy's CVode at 1e-8, restarted at each of the 1000 samples: 1.8e-6 measured)."""
    from helpers import sampled_pi_reference

    J, d, Kp, Ki, T, w_ref = 0.5, 0.2, 2.0, 5.0, 1e-3, 10.0
    a = math.exp(-d * T / J)
    ws, us = sampled_pi_reference(a, (1 - a) / d, Kp, Ki, T, w_ref, 1001)
    fmu = export(tmp_path, EVENTS, "--model", "SampledPI", "--kind", kind)
    r = fmpy_run(fmu, ["w", "u"], 1.0, 1e-3)
    after = np.append(r["time"][1:] != r["time"][:-1], True)  # ME: rows before, after events
    r = {k: v[after] for k, v in r.items()}
    np.testing.assert_allclose(r["time"], np.arange(1001) * T, atol=1e-12)
    tol = 1e-6 if kind == "cs" else 5e-6
    np.testing.assert_allclose(r["w"], ws, atol=tol * np.ptp(ws))
    np.testing.assert_allclose(r["u"], us, atol=tol * np.ptp(us))  # after each sample


def test_an_event_the_fmu_cannot_settle_is_an_error_not_a_result(tmp_path):
    """Chattering (b = not pre(b) from t = 0.5): pshev's run fails there; so does FMPy's run
    of the ME FMU, with the FMU's message logged, instead of going on."""
    fmu = export(tmp_path, EVENTS, "--model", "Chattering")
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException, match="fmi2NewDiscreteStates failed"):
        fmpy.simulate_fmu(str(fmu), stop_time=1.0, output=["x"], output_interval=0.01)


def test_the_cs_fmu_reports_a_failure_instead_of_wrong_numbers(tmp_path):
    """Pole (der(x) = 1/(1 - t), infinite at 1): the FMU's fmi2DoStep fails near t = 1 and
    FMPy raises; before that x = -log(1 - t) (within 1e-6 at t = 0.9)."""
    fmu = export(tmp_path, NATIVE, "--model", "Pole", "--kind", "cs")
    r = fmpy.simulate_fmu(str(fmu), stop_time=0.9, output=["x"], output_interval=0.01)
    assert r["x"][-1] == pytest.approx(-math.log(1 - 0.9), abs=1e-6)
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException, match="fmi2DoStep failed"):
        fmpy.simulate_fmu(str(fmu), stop_time=1.5, output=["x"], output_interval=0.01)
