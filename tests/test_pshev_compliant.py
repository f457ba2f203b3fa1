"""PSHEV.RavigneauxCompliant (seed eq 3-8, Fig 8) against PSHEV.RavigneauxLever in the same
drive (MG2 driving with the carrier held, MG1 free, MG2 torque passing through zero): equal mean
ring torque, mesh-frequency ripple, and the backlash at the torque reversal."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path

Z_R = 89
STOP, INTERVAL = 0.32, 2e-5


@pytest.fixture(scope="module")
def runs():
    from pshev_dsl import api

    out = {}
    for name, prefix in [("GearsetDriveLever", "lever"), ("GearsetDrive", "gears")]:
        res = api.load(model_path("pshev_compliant.pshev"), model=name).simulate(
            start=0.0, stop=STOP, interval=INTERVAL, tolerance=1e-6)
        out[prefix] = res
    return out


def ring_torque(runs, prefix):
    return runs[prefix][f"{prefix}.ring.tau"]


def window(res, t0, t1):
    return (res.time >= t0) & (res.time < t1)


def test_mean_ring_torque_agrees_with_the_lever(runs):
    lever, gears = runs["lever"], runs["gears"]
    assert np.array_equal(lever.time, gears.time)
    for t0, t1 in [(0.05, 0.10), (0.10, 0.20), (0.20, 0.25)]:
        w = window(lever, t0, t1)
        mean_lever = np.mean(ring_torque(runs, "lever")[w])
        mean_gears = np.mean(ring_torque(runs, "gears")[w])
        assert abs(mean_lever) > 100.0
        assert mean_gears == pytest.approx(mean_lever, rel=1e-2), (t0, t1)


def spectrum(t, y, pad=8):
    y = np.asarray(y) - np.mean(y)
    n = len(y) * pad
    return np.fft.rfftfreq(n, t[1] - t[0]), np.abs(np.fft.rfft(y * np.hanning(len(y)), n))


def test_ring_torque_ripple_is_at_the_mesh_frequency(runs):
    gears = runs["gears"]
    w = window(gears, 0.10, 0.20)
    t = gears.time[w]
    f_mesh = Z_R * np.mean(gears["ring.w"][w]) / (2 * np.pi)  # carrier held: w_C = 0
    ripple = ring_torque(runs, "gears")[w] - ring_torque(runs, "lever")[w]
    freq, amp = spectrum(t, ripple)
    f_peak = freq[np.argmax(amp)]
    assert f_peak == pytest.approx(f_mesh, rel=2e-2), f"peak {f_peak:.0f} Hz, mesh {f_mesh:.0f} Hz"
    assert np.std(ripple) > 2.0  # N.m: clearly visible, as in Fig 8 area A
    _, amp_lever = spectrum(t, ring_torque(runs, "lever")[w])
    k = np.argmin(np.abs(freq - f_mesh))
    assert amp[k - 20:k + 21].max() > 100 * amp_lever[k - 20:k + 21].max()


def test_backlash_at_the_torque_reversal(runs):
    """Around the reversal every mesh is in its backlash for a while (no ring torque although
    the lever transmits some), and the re-contact is an impact (Fig 8 areas B and C)."""
    gears, tau_g, tau_l = runs["gears"], ring_torque(runs, "gears"), ring_torque(runs, "lever")
    after = gears.time > 0.2
    free = after & (tau_g == 0.0) & (np.abs(tau_l) > 2.0)
    runs_of_free = np.split(np.flatnonzero(free), np.flatnonzero(np.diff(np.flatnonzero(free)) > 1) + 1)
    longest = max(runs_of_free, key=len)
    assert len(longest) * INTERVAL > 2e-3, "no backlash traversal of at least 2 ms"
    assert np.all(gears["gears.F[3]"][longest] == 0.0)  # the ring mesh is open
    # the S2-a and R-b meshes cross their backlash, from one flank (+-b/2) to the other
    d2, d3 = gears["gears.d[2]"], gears["gears.d[3]"]
    before = longest[0] - 1000
    assert d2[before] > 50e-6 and d2[-1] < -50e-6
    assert d3[before] < -50e-6 and d3[-1] > 50e-6
    end = longest[-1]
    impact = np.max(np.abs(tau_g[end:end + 250] - tau_l[end:end + 250]))  # 5 ms after re-contact
    assert impact > 20.0, f"re-contact peak {impact:.1f} N.m"
