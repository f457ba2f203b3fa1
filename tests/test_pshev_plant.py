"""PSHEV.Plant (seed Fig 1, Table 1) over an MT-like run with prescribed inputs (EV with B1
locked, B1 release, MG1 cranking the engine, ignition, ECVT): energy balance and stage checks."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path

RPM = np.pi / 30


@pytest.fixture(scope="module")
def run():
    from pshev_dsl import api

    model = api.load(model_path("pshev_plant.pshev"), model="PlantMTEnergy")
    return model.simulate(start=0.0, stop=6.0, interval=1e-3, tolerance=1e-6)


def test_energy_balance_of_the_plant_closes(run):
    """Work in by motors and engine = change of kinetic and elastic energy + dissipated energy."""
    w_in = run["W_in"]
    stored = (run["E_kin"] - run["E_kin"][0]) + (run["E_spring"] - run["E_spring"][0])
    residual = w_in - (stored + run["E_diss"])
    throughput = (np.abs(run["W_MG1"]) + np.abs(run["W_MG2"]) + np.abs(run["W_gas"]))[-1]
    assert throughput > 1e4  # tens of kJ pass through the powertrain
    assert np.max(np.abs(residual)) <= 5e-3 * throughput, \
        f"energy residual {np.max(np.abs(residual)):.3e} J of {throughput:.3e} J"
    for name in ("E_friction", "E_tds", "E_ti", "E_road"):  # every loss is a loss
        assert np.all(np.diff(run[name]) >= -1e-9), name
    assert run["E_brake"][-1] >= -1e-9


def test_mt_stages(run):
    t = run.time
    stage1 = t < 1.0
    assert np.all(run["plant.carrier.w"][stage1] == 0.0)  # B1 locked, engine at rest
    assert np.all(run["plant.brakeB1.locked"][stage1] == 1)
    # after the release B1 is open (free) and MG1 cranks the engine up to the ignition speed
    assert np.all(run["plant.brakeB1.free"][t > 1.4] == 1)
    assert np.max(run["plant.w_eng"][t < 2.25]) > 850 * RPM
    assert np.max(run["plant.w_eng"][t < 1.45]) < 100 * RPM
    # ECVT: the firing engine delivers positive mean work, the vehicle keeps going forward
    firing = t > 3.0
    assert np.mean(run["plant.engine.tau"][firing]) > 30.0
    assert np.all(run["plant.v"] > 30 / 3.6 - 0.1)
    # lever kinematics inside the plant
    i1, i2 = -3.179, 2.342
    w_R, w_C = run["plant.ring.w"], run["plant.carrier.w"]
    assert np.max(np.abs(run["plant.w_MG1"] - (i1 * w_R + (1 - i1) * w_C))) <= 1e-9 * np.max(np.abs(run["plant.w_MG1"]))
    assert np.max(np.abs(run["plant.w_MG2"] - (i2 * w_R + (1 - i2) * w_C))) <= 1e-9 * np.max(np.abs(run["plant.w_MG2"]))
    # the outputs are the plant's variables
    assert np.array_equal(run["plant.jerk"], run["plant.vehicle.jerk"])
    assert np.array_equal(run["plant.tau_TI"], -run["plant.halfShaft.tau"])
