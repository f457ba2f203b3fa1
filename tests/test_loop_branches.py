"""A nonlinear loop with several solutions keeps its branch with the integrator's accepted
steps (compiler/runtime/support.py, Branches): MSL OpAmps.Multivibrator switches where the
accepted solution passes the fold, at the closed-form times, and its output points show the
branch the integration was on."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pshev_dsl import api

NAME = "Modelica.Electrical.Analog.Examples.OpAmps.Multivibrator"


def exact_switch_times(n: int) -> np.ndarray:
    """R1 = R2: in_p = v_out/2, so the -15 branch ends (a fold) where V0*(v_out/2 - c.v)
    reaches -15, c.v = -(7.5 - 15/V0), and the +15 branch at c.v = +(7.5 - 15/V0). The
    capacitor charges through R towards v_out: from c.v(0) = 1 towards -15 first, then
    between the two folds."""
    f, R, V0 = 10.0, 1000.0, 15000.0
    RC = R / f / (2 * R * math.log(3.0))
    edge = 7.5 - 15.0 / V0
    first = RC * math.log((15.0 + 1.0) / (15.0 - edge))
    half = RC * math.log((15.0 + edge) / (15.0 - edge))
    return first + half * np.arange(n)


@pytest.fixture(scope="module")
def run():
    return api.load(NAME).simulate(stop=1.0, interval=1e-4, progress=False)


def test_multivibrator_switches_at_the_closed_form_times(run):
    t, v = np.asarray(run["time"]), np.asarray(run["opAmp.out.v"])
    flips = t[1:][np.sign(v[1:]) != np.sign(v[:-1])]
    exact = exact_switch_times(len(flips))
    assert len(flips) == 20  # 1 s: the first at 34.5 ms, then every 50 ms
    # each within two output intervals (the jump is seen at the next output point); when
    # the branch followed the last evaluation, each half period came out ~0.5 ms short
    assert np.max(np.abs(flips - exact)) < 2e-4, flips - exact


def test_output_points_show_the_integrations_branch(run):
    """Between the switches the capacitor charges towards v_out: d(c.v)/dt has v_out's sign
    wherever |c.v| < 7.5 (the output points were all -15 when they followed a branch of
    their own)."""
    v, dc = np.asarray(run["opAmp.out.v"]), np.gradient(np.asarray(run["c.v"]))
    assert set(np.unique(np.abs(v))) == {15.0}
    inside = np.abs(np.asarray(run["c.v"])) < 7.0
    assert np.all(np.sign(dc[inside]) == np.sign(v[inside]))
