"""The native Dormand-Prince integrator (compiler/runtime/dopri5.py) on hand-written models."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from compiler.runtime import native
from compiler.runtime.dopri5 import WORK_ROWS, dense_eval, integrate, locate

pytestmark = pytest.mark.skipif(not native.available(), reason="numba not installed")

# One module for all tests (one numba compile): k[0] selects the model.
FUNCTIONS = '''
@njit(SIGNATURE, cache=True)
def rhs(t, x, k, dx):
    model = int(k[0])
    if model == 0:  # harmonic oscillator
        dx[0] = x[1]
        dx[1] = -x[0]
    elif model == 1:  # van der Pol, mu = 1
        dx[0] = x[1]
        dx[1] = (1.0 - x[0] * x[0]) * x[1] - x[0]
    elif model == 2:  # falling body
        dx[0] = x[1]
        dx[1] = -9.81
    elif model == 3:  # a singular system after t = 1
        dx[0] = -x[0]
        if t > 1.0:
            return 3
    elif model == 4:  # a NaN derivative after t = 1
        dx[0] = -x[0] if t <= 1.0 else nan
    else:  # stiff relaxation to cos t
        dx[0] = -1000.0 * (x[0] - math.cos(t))
    return 0


@njit(SIGNATURE, cache=True)
def crossings(t, x, k, g):
    g[0] = x[0]
    return 7 if int(k[0]) == 0 else 0  # fails for the oscillator
'''

NO_INT = np.zeros(0, dtype=np.int64)


@pytest.fixture(scope="module")
def mod(tmp_path_factory):
    source = native.module_source(FUNCTIONS)
    return native.load_module(source, "test_dopri5", tmp_path_factory.mktemp("native"))


def run(mod, model, x0, t_bound, times, rtol=1e-6, atol=1e-6, h=0.0, j=1, t0=0.0,
        relations=None, max_steps=0, stiff_check=0, out=None, info=None):
    """One integrate call; returns (status, x, out, work, info)."""
    x = np.array(x0, dtype=float)
    times = np.asarray(times, dtype=float)
    if out is None:
        out = np.full((len(times), len(x)), np.nan)
        out[0] = x
    frozen, watch, ops = relations or (NO_INT, NO_INT, NO_INT)
    work = np.zeros((WORK_ROWS, len(x)))
    info = np.zeros(11) if info is None else info
    status = integrate(mod.rhs, mod.crossings, t0, x, t_bound, np.array([float(model)]),
                       rtol, np.full(len(x), atol), h, math.inf, times, j, out, frozen, watch, ops, 0.0,
                       max_steps, stiff_check, work, info)
    return status, x, out, work, info


def test_harmonic_oscillator_matches_cos_sin_and_ends_exactly_at_t_bound(mod):
    times = np.linspace(0.0, 10.0, 101)
    status, x, out, work, info = run(mod, 0, [1.0, 0.0], 10.0, times, rtol=1e-8, atol=1e-10)
    assert status == 0
    t_old, h = info[2], info[0] - info[2]  # the dense rows hold the last step on any return
    start, end = dense_eval(work, t_old, h, [t_old, info[0]])
    assert np.max(np.abs(start - [math.cos(t_old), -math.sin(t_old)])) < 1e-6
    assert np.max(np.abs(end - x)) < 1e-14
    assert info[0] == 10.0 and info[2] < 10.0 and int(info[3]) == len(times)
    exact = np.column_stack([np.cos(times), -np.sin(times)])
    assert np.max(np.abs(out - exact)) < 1e-6
    assert np.array_equal(out[-1], x)  # the output at the step end is the state itself
    assert info[6] == 1 + 1 + 6 * (info[4] + info[5])  # start, hinit, six per attempt


def test_crossings_are_called_only_with_watched_relations(mod):
    times = [0.0, 1.0]
    status, x, _, _, info = run(mod, 0, [1.0, 0.0], 1.0, times)  # no relations: no call
    assert status == 0
    relations = (np.array([0]), np.array([0]), np.array([2]))
    status, x, _, _, info = run(mod, 0, [1.0, 0.0], 1.0, times, relations=relations)
    assert status == -1 and info[7] == 7 and info[0] == 0.0 and np.array_equal(x, [1.0, 0.0])


def test_van_der_pol_matches_dop853_with_rk45_step_counts(mod):
    times = np.linspace(0.0, 10.0, 101)
    status, _, out, _, info = run(mod, 1, [2.0, 0.0], 10.0, times, rtol=1e-6, atol=1e-6)
    assert status == 0

    def f(t, y):
        return [y[1], (1.0 - y[0] ** 2) * y[1] - y[0]]

    ref = solve_ivp(f, (0.0, 10.0), [2.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=times)
    assert np.max(np.abs(out - ref.y.T)) < 1e-4
    rk45 = solve_ivp(f, (0.0, 10.0), [2.0, 0.0], method="RK45", rtol=1e-6, atol=1e-6)
    accepted = len(rk45.t) - 1
    attempts = (rk45.nfev - 2) // 6
    assert accepted / 1.5 <= info[4] <= accepted * 1.5
    assert attempts / 1.5 <= info[4] + info[5] <= attempts * 1.5


def test_relation_change_stops_without_recording_and_dense_output_locates_it(mod):
    times = np.linspace(0.0, 5.0, 51)
    relations = (np.array([0]), np.array([0]), np.array([0]))  # y < 0, frozen false
    status, x, out, work, info = run(mod, 2, [10.0, 0.0], 5.0, times, rtol=1e-8, atol=1e-10,
                                     relations=relations)
    assert status == 1
    t_old, t_new = info[2], info[0]
    assert x[0] < 0.0 and np.allclose(x, [10.0 - 4.905 * t_new ** 2, -9.81 * t_new])
    lo, hi = t_old, t_new
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if dense_eval(work, t_old, t_new - t_old, [mid])[0, 0] < 0.0:
            hi = mid
        else:
            lo = mid
    assert abs(hi - math.sqrt(2.0 * 10.0 / 9.81)) < 1e-8
    j = int(info[3])
    assert j == np.searchsorted(times, t_old, side="right")
    assert np.all(np.isnan(out[j:]))
    recorded = 10.0 - 4.905 * times[:j] ** 2
    assert np.max(np.abs(out[:j, 0] - recorded)) < 1e-8
    # the compiled search (Illinois, as events.py) finds the same root, to 1e-12 relative
    g, y = np.zeros(1), np.zeros(2)
    root = locate(mod.crossings, work, t_old, t_new - t_old, np.array([2.0]), g, y, 0, 0, 0,
                  t_old, t_new)
    assert abs(root - hi) < 1e-11 and root > hi - 1e-11


def test_max_steps_then_continuing_reaches_the_same_state(mod):
    times = np.linspace(0.0, 10.0, 11)
    _, x_one, out_one, _, info_one = run(mod, 0, [1.0, 0.0], 10.0, times, rtol=1e-8,
                                         atol=1e-10)
    status, x, out, _, info = run(mod, 0, [1.0, 0.0], 10.0, times, rtol=1e-8, atol=1e-10,
                                  max_steps=20)
    assert status == 2 and info[4] == 20 and info[0] < 10.0
    status, x, out, _, info = run(mod, 0, x, 10.0, times, rtol=1e-8, atol=1e-10, h=info[1],
                                  j=int(info[3]), t0=info[0], out=out, info=info)
    assert status == 0 and info[0] == 10.0
    assert np.max(np.abs(x - x_one)) < 1e-12
    assert np.max(np.abs(out - out_one)) < 1e-12


def test_rhs_code_is_reported_with_the_last_accepted_state(mod):
    status, x, _, _, info = run(mod, 3, [1.0], 5.0, [0.0, 5.0])
    assert status == -1 and info[7] == 3
    assert info[8] > 1.0 and info[0] <= 1.0
    assert np.all(np.isfinite(x)) and abs(x[0] - math.exp(-info[0])) < 1e-5


def test_nan_derivative_is_reported_as_code_minus_one(mod):
    status, x, _, _, info = run(mod, 4, [1.0], 5.0, [0.0, 5.0])
    assert status == -1 and info[7] == -1
    assert 0.9 < info[0] <= 1.0 and np.all(np.isfinite(x))


def relaxation(t):
    """The solution of y' = -1000 (y - cos t), y(0) = 0."""
    a = 1000.0
    return (a * a * math.cos(t) + a * math.sin(t) - a * a * math.exp(-a * t)) / (a * a + 1.0)


def test_stiffness_is_detected_only_when_asked(mod):
    times = [0.0, 10.0]
    status, x, _, _, info = run(mod, 5, [0.0], 10.0, times, stiff_check=1)
    assert status == 3 and info[0] < 5.0 and info[9] >= 15
    assert abs(x[0] - relaxation(info[0])) < 1e-4
    status, x, _, _, info = run(mod, 5, [0.0], 10.0, times, stiff_check=0)
    assert status == 0 and info[4] > 2000  # the stability limit h < 3.3/1000 holds it back
    assert abs(x[0] - relaxation(10.0)) < 1e-4
