"""Method auto's choice after DOPRI5 detects stiffness (compiler/runtime/stiffchoice.py): a
CVODE trial decides, checked against whole runs of both methods and against the closed form;
where DOPRI5 is kept, the run is DOPRI5's to the last bit."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api

pytest.importorskip("sksundae")
from compiler.runtime import cbackend, stiffchoice  # noqa: E402

pytestmark = pytest.mark.skipif(cbackend.compiler() is None, reason="no C compiler")

TOL = 1e-6  # ForcedMode's experiment tolerance (the default)
W_MODE, ZETA, W_FORCE, L = 2 * np.pi * 1e4, 0.07, 2 * np.pi * 1.5e3, 1e6  # its parameters


@pytest.fixture(scope="module")
def forced():
    return api.load(model_path("numbers.pshev"), model="Numbers.ForcedMode")


def reference(times):
    """The closed form of the same linear equations s' = J s + b sin(W t) (s = x, u =
    velocity / w, y; s(0) = 0): the forced response Im(z e^{iWt}) with (iW - J) z = b,
    plus expm(J t) (s(0) minus its value at 0)."""
    from scipy.linalg import expm

    jac = np.array([[0, W_MODE, 0], [-W_MODE, -2 * ZETA * W_MODE, 0], [L, 0, -L]])
    z = np.linalg.solve(1j * W_FORCE * np.eye(3) - jac, np.array([0, W_MODE, 0]))
    forced = np.imag(z[:, None] * np.exp(1j * W_FORCE * np.asarray(times))[None, :])
    free = np.array([expm(jac * t) @ -np.imag(z) for t in times]).T
    return forced + free


def cost(stats) -> float:
    """A whole run's work in rhs calls, by the trial's cost model."""
    if stats.method == "CVODE":
        return stats.rhs_calls + stiffchoice.CVODE_STEP_COST * stats.steps
    return stats.rhs_calls


def recorded(monkeypatch) -> list:
    """The Trials that method auto makes, in order."""
    trials, trial = [], stiffchoice.trial

    def record(integration, solver):
        trials.append(trial(integration, solver))
        return trials[-1]

    monkeypatch.setattr(stiffchoice, "trial", record)
    return trials


def test_auto_switches_where_the_cvode_trial_is_cheaper(forced, monkeypatch):
    """The stiff lag holds DOPRI5 at its stability limit (3.3 us steps); CVODE steps over
    it. The trial's costs per second match whole runs of each method (within 1.5x), and
    auto's CVODE answer is within 10x the tolerance of the reference."""
    trials = recorded(monkeypatch)
    res = forced.simulate(progress=False)
    assert res.stats.method == "CVODE" and len(trials) == 1
    note = next(n for n in res.stats.notes if "switched to CVODE" in n)
    assert trials[0].text() in note, note
    dopri5 = forced.simulate(method="DOPRI5", progress=False)
    cvode = forced.simulate(method="CVODE", progress=False)
    span = res.time[-1] - res.time[0]
    assert cost(cvode.stats) < cost(dopri5.stats), (cvode.stats.steps, dopri5.stats.steps)
    assert 1 / 1.5 < trials[0].cvode_cost / (cost(cvode.stats) / span) < 1.5, trials[0]
    assert 1 / 1.5 < trials[0].dopri5_cost / (cost(dopri5.stats) / span) < 1.5, trials[0]
    ref = reference(res.time)
    for i, name in enumerate(("x", "u", "y")):
        assert np.max(np.abs(res[name] - ref[i])) < 10 * TOL, name


def test_auto_keeps_dopri5_where_cvode_would_cost_more(forced, monkeypatch):
    """With CVODE's step made dearer than DOPRI5's whole work, the trial keeps DOPRI5: the
    result is method DOPRI5's bit for bit (the trial leaves the run alone), with a note."""
    monkeypatch.setattr(stiffchoice, "CVODE_STEP_COST", 1e4)
    trials = recorded(monkeypatch)
    res = forced.simulate(progress=False)
    assert res.stats.method == "DOPRI5" and len(trials) == 1 and not trials[0].switch
    assert any(n.startswith("method auto kept DOPRI5: it detected stiffness at time")
               for n in res.stats.notes), res.stats.notes
    dopri5 = forced.simulate(method="DOPRI5", progress=False)
    assert res.stats.steps == dopri5.stats.steps
    for name in ("x", "u", "y"):
        np.testing.assert_array_equal(res[name], dopri5[name])
    ref = reference(res.time)
    for i, name in enumerate(("x", "u", "y")):
        assert np.max(np.abs(res[name] - ref[i])) < 10 * TOL, name


def test_auto_keeps_dopri5_where_cvode_fails_in_the_trial(forced, monkeypatch):
    """A CVODE failure in the trial is no reason to rerun with CVODE: DOPRI5 goes on."""
    from compiler.runtime import cvode
    from pshev_dsl.diagnostics import SimulationError

    def fail(self, times, j, out, max_steps=cvode.STEPS_PER_CALL):
        raise SimulationError("the integrator CVODE failed at time 0.001 (test)")

    monkeypatch.setattr(cvode.CVodeSolver, "run", fail)
    res = forced.simulate(progress=False)
    assert res.stats.method == "DOPRI5"
    assert any("a CVODE trial from there failed (the integrator CVODE failed" in n
               for n in res.stats.notes), res.stats.notes
    ref = reference(res.time)
    assert np.max(np.abs(res["x"] - ref[0])) < 10 * TOL


PLANT_NAMES = ("plant.vehicle.w", "plant.engine.w", "plant.mg1.w", "plant.mg2.w")


@pytest.fixture(scope="module")
def compliant_plant(tmp_path_factory):
    """benchmarks/bench_plant.py's PlantMTCompliant: examples/plant_mt.pshev with the
    compliant Ravigneaux gearset (6 s, ~800 backlash events)."""
    from helpers import PROJECT_ROOT

    path = tmp_path_factory.mktemp("plant") / "plant_mt_compliant.pshev"
    path.write_text((PROJECT_ROOT / "examples" / "plant_mt.pshev").read_text() +
                    "\nmodel PlantMTCompliant\n  extends PlantMT(plant(compliantGears=true));\n"
                    "end PlantMTCompliant;\n")
    return api.load(str(path), model="PlantMTCompliant")


@pytest.mark.slow
def test_auto_keeps_dopri5_on_the_compliant_plant(compliant_plant, monkeypatch):
    """DOPRI5's stiffness test fires at t = 3.8 (the mesh modes); the trial finds CVODE
    ~2.7x dearer there (its BDF steps are 4x shorter than DOPRI5's), so auto is DOPRI5's run."""
    trials = recorded(monkeypatch)
    res = compliant_plant.simulate(progress=False, stop=6.0, interval=1e-3, tolerance=1e-6)
    assert res.stats.method == "DOPRI5" and len(trials) == 1, res.stats.notes
    assert 3.0 < trials[0].t < 4.5 and trials[0].cvode_cost > 1.5 * trials[0].dopri5_cost
    dopri5 = compliant_plant.simulate(progress=False, stop=6.0, interval=1e-3, tolerance=1e-6,
                                      method="DOPRI5")
    for name in PLANT_NAMES:
        np.testing.assert_array_equal(res[name], dopri5[name])


@pytest.mark.slow
def test_cvode_on_the_compliant_plant_agrees_with_a_tight_dopri5(compliant_plant):
    """To t = 2 s (the first backlash events, ~650 of them near t = 1.2): CVODE at 1e-6
    against DOPRI5 at 1e-9 (measured: vehicle 2.2e-5 rad/s, engine 7.9e-4, motors 0.08, the
    motors' speeds carrying the mesh vibration; DOPRI5 at 1e-8 is as far off)."""
    run = dict(progress=False, stop=2.0, interval=1e-3)
    cv = compliant_plant.simulate(method="CVODE", tolerance=1e-6, **run)
    ref = compliant_plant.simulate(method="DOPRI5", tolerance=1e-9, **run)
    assert cv.stats.state_events > 500
    for name, bound in zip(PLANT_NAMES, (1e-4, 4e-3, 0.3, 0.3)):
        assert np.max(np.abs(cv[name] - ref[name])) < bound, name
