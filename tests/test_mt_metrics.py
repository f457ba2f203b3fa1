"""compiler/mt/metrics.py against analytic values: W_d weighting, running RMS, spectrum peak."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from compiler.mt import metrics as M


def wd_magnitude(f):
    """|W_d(j 2 pi f)| of ISO 2631-1, written out from the standard's four factors."""
    s = 2j * math.pi * f
    w1, w2, w3, w4 = (2 * math.pi * x for x in (0.4, 100.0, 2.0, 2.0))
    hh = s ** 2 / (s ** 2 + w1 * s * math.sqrt(2) + w1 ** 2)
    hl = w2 ** 2 / (s ** 2 + w2 * s * math.sqrt(2) + w2 ** 2)
    ht = (1 + s / w3) / (1 + s / (0.63 * w4) + (s / w4) ** 2)
    return abs(hh * hl * ht)


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 31.5])
def test_wd_filter_matches_the_standard_weighting(f):
    fs = 1000.0
    w, h = signal.sosfreqz(M.wd_sos(fs), worN=[f], fs=fs)
    assert abs(h[0]) == pytest.approx(wd_magnitude(f), rel=5e-3)  # bilinear warping near 100 Hz


def test_wd_weighting_values_of_the_standard_table():
    # ISO 2631-1 Table 3 (W_d, x 1000): 0.5 Hz 853, 1 Hz 1011, 2 Hz 890, 4 Hz 512, 8 Hz 253,
    # 16 Hz 125, 31.5 Hz 63.2
    for f, w in [(0.5, 0.853), (1, 1.011), (2, 0.890), (4, 0.512), (8, 0.253), (16, 0.125),
                 (31.5, 0.0632)]:
        assert wd_magnitude(f) == pytest.approx(w, rel=0.01)


def test_running_rms_of_a_sine_and_its_start():
    t = np.arange(0, 3, 1e-3)
    x = 2.0 * np.sin(2 * np.pi * 10 * t)
    r = M.running_rms(t, x, 1.0)
    assert r[-1] == pytest.approx(2 / math.sqrt(2), rel=1e-3)
    assert r[0] == 0.0 and np.all(np.isfinite(r))


def test_spectrum_peak_between_bins_and_firing_frequency():
    t = np.arange(0, 0.2 + 1e-9, 1e-3)
    x = 3 * np.sin(2 * np.pi * 37.3 * t) + 0.5 * np.sin(2 * np.pi * 80 * t) + 4 * t
    sp = M.spectrum(t, x, 0.0, 0.2)
    assert sp.peak_frequency == pytest.approx(37.3, abs=0.1)
    assert M.firing_frequency(t, np.full_like(t, 1200 * math.pi / 30), 0.0, 0.2) == pytest.approx(40.0)


def test_metrics_of_a_run_and_improvement():
    t = np.arange(3.0, 4.0, 1e-3)
    jerk = np.where(t < 3.49, 100.0, 5.0) * np.sin(60 * t)
    m = M.run_metrics(t, jerk, 0.01 * np.sin(60 * t), 3.5)
    assert m.jerk_max == pytest.approx(5.0, rel=1e-3) and m.t_jerk_max >= 3.5
    assert M.improvement(85.91, 17.5) == pytest.approx(79.63, abs=0.01)
    assert M.improvement(17.5, 7.02) == pytest.approx(59.89, abs=0.01)


def test_uniform_grid_required():
    with pytest.raises(ValueError):
        M.running_rms(np.array([0.0, 1e-3, 3e-3]), np.zeros(3))


def test_felt_jerk_keeps_the_band_and_drops_khz_vibration():
    """a = 0.5 sin(2 pi 10 t) + 0.05 sin(2 pi 2000 t): the raw jerk max is ~0.05*2 pi*2000 +
    0.5*2 pi*10 = 660 m/s^3, the felt one the 10 Hz line's 31.4 m/s^3 (Butterworth gain at
    10 Hz: 1 - 1e-4)."""
    import math

    from compiler.mt.metrics import felt_jerk_max

    t = np.arange(0, 1.0, 1e-4)
    a = 0.5 * np.sin(2 * math.pi * 10 * t) + 0.05 * np.sin(2 * math.pi * 2000 * t)
    assert felt_jerk_max(t, a, 0.2) == pytest.approx(0.5 * 2 * math.pi * 10, rel=2e-3)
