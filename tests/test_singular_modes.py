"""Friction elements that lock together (a singular locked system: the split of the torque
between them is not unique): the event iteration searches the mode configurations
(compiler/runtime/hybrid.py, Hybrid.from_singular), holding a relation at its boundary
where that is what makes a configuration consistent (an element exactly at its holding
limit). Checked against the closed form of two Coulomb frictions on one inertia."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from helpers import model_path
from pshev_dsl import api

J, A, C = 2.0, 5.0, 3.0  # inertia, torque amplitude (5 sin(pi t)), the two frictions 1 + 2
T1 = math.asin(C / A) / math.pi  # the torque reaches the holding limit of both


def _slide(t):
    """Speed and angle of the first forward slide, from rest at T1: J w' = A sin(pi t) - C."""
    w = (A / math.pi * (math.cos(math.pi * T1) - np.cos(math.pi * t)) - C * (t - T1)) / J
    phi = (A / math.pi * (math.cos(math.pi * T1) * (t - T1)
                          - (np.sin(math.pi * t) - math.sin(math.pi * T1)) / math.pi)
           - C / 2 * (t - T1) ** 2) / J
    return w, phi


T2 = brentq(lambda t: _slide(t)[0], T1 + 0.1, 1.0 + T1, xtol=1e-15)  # back at rest


def closed_form(t):
    """At rest until T1; slide to T2; at rest (both hold) until 1 + T1; the mirrored slide
    back to phi = 0 at 1 + T2; at rest until 2 + T1; a forward slide again."""
    w, phi = np.zeros_like(t), np.zeros_like(t)
    _, phi2 = _slide(T2)
    for k, sign in ((0, 1.0), (1, -1.0), (2, 1.0)):
        s = t - k
        on = (s >= T1) & (s <= T2)
        ws, ps = _slide(s[on])
        w[on] = sign * ws
        phi[on] = ps if k != 1 else phi2 - ps
        rest = (s > T2) & (s < 1 + T1)
        phi[rest] = phi2 if k == 0 else 0.0
    return w, phi


@pytest.fixture(scope="module")
def result():
    return api.load(model_path("two_bearings.mo")).simulate(
        stop=2.5, interval=1e-3, tolerance=1e-10, event_points=True, progress=False)


def test_two_frictions_that_lock_together_follow_the_closed_form(result):
    t = np.asarray(result.time)
    w, phi = closed_form(t)
    assert result.time[-1] == 2.5
    assert np.max(np.abs(np.asarray(result["inertia.w"]) - w)) < 1e-7
    assert np.max(np.abs(np.asarray(result["inertia.phi"]) - phi)) < 1e-7


def test_the_locked_intervals_and_the_slides_start_and_end_where_the_closed_form_does(result):
    t = np.asarray(result.time)
    f2 = np.asarray(result["f2.mode"])  # the stronger element: stuck exactly while at rest
    moving = np.flatnonzero(np.diff(f2 != 0))  # indices before each change
    changes = t[moving + 1]
    want = [T1, T2, 1 + T1, 1 + T2, 2 + T1]
    assert len(changes) == len(want)
    np.testing.assert_allclose(changes, want, atol=1e-9)
