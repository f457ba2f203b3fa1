"""Ride-comfort and observer metrics of one run: |jerk| max, A_RMS, improvements, jerk spectrum.

A_RMS is the running RMS of ISO 2631-1:1997 (section 6.3.1) of the longitudinal vehicle
acceleration weighted with W_d (the horizontal-axis weighting: band limit 0.4-100 Hz,
acceleration-velocity transition at 2 Hz, Q = 0.63; Table 3 of the standard), integration
time tau (1 s by default):  A_RMS(t) = sqrt(1/tau * integral_{t-tau}^{t} a_w(s)^2 ds). The seed
does not define its A_RMS; this is the standard's measure of the same thing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ARMS_WINDOW = 1.0  # s, ISO 2631-1 running RMS integration time


@dataclass(frozen=True)
class RunMetrics:
    jerk_max: float  # m/s^3, max |jerk| from t_from on
    t_jerk_max: float  # s, where it occurs
    arms_max: float  # m/s^2, max A_RMS from t_from on
    t_arms_max: float
    t_from: float
    arms_window: float
    jerk_felt: float = float("nan")  # m/s^3, max |d/dt| of the acceleration band-limited to 100 Hz


def wd_sos(fs: float):
    """ISO 2631-1 W_d as second-order sections at sampling rate fs (bilinear transform)."""
    from scipy import signal

    w1, w2, w3, w4 = (2 * math.pi * f for f in (0.4, 100.0, 2.0, 2.0))
    q1 = q2 = 1 / math.sqrt(2)
    q4 = 0.63
    num = np.polymul([1, 0, 0], [w2 ** 2])
    num = np.polymul(num, [1 / w3, 1])
    den = np.polymul([1, w1 / q1, w1 ** 2], [1, w2 / q2, w2 ** 2])
    den = np.polymul(den, [1 / w4 ** 2, 1 / (q4 * w4), 1])
    z, p, k = signal.tf2zpk(num, den)
    zd, pd, kd = signal.bilinear_zpk(z, p, k, fs)
    return signal.zpk2sos(zd, pd, kd)


def weighted_acceleration(time: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """a_w: the acceleration filtered with W_d (uniform time grid required)."""
    from scipy import signal

    dt = _uniform_step(time)
    return signal.sosfilt(wd_sos(1.0 / dt), acc - acc[0])


def running_rms(time: np.ndarray, x: np.ndarray, window: float = ARMS_WINDOW) -> np.ndarray:
    """sqrt(1/tau * integral of x^2 over the last tau); partial windows at the start are
    normalised by their own length."""
    dt = _uniform_step(time)
    n = max(1, int(round(window / dt)))
    c = np.concatenate([[0.0], np.cumsum(x * x) * dt])
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(k - n, 0)
    length = (k - lo) * dt
    return np.sqrt((c[k] - c[lo]) / length)


def arms(time, acc, window: float = ARMS_WINDOW) -> np.ndarray:
    """A_RMS(t) of the vehicle acceleration."""
    return running_rms(time, weighted_acceleration(time, acc), window)


def run_metrics(time, jerk, acc, t_from: float, window: float = ARMS_WINDOW) -> RunMetrics:
    sel = time >= t_from - 1e-12
    aj = np.abs(jerk)
    i = int(np.argmax(np.where(sel, aj, -1.0)))
    a = arms(time, acc, window)
    k = int(np.argmax(np.where(sel, a, -1.0)))
    return RunMetrics(float(aj[i]), float(time[i]), float(a[k]), float(time[k]), t_from, window,
                      felt_jerk_max(time, acc, t_from))


def improvement(reference: float, value: float) -> float:
    """Percent reduction of value against reference (the seed's 'jerk improvement')."""
    return 100.0 * (reference - value) / reference


@dataclass(frozen=True)
class Spectrum:
    frequency: np.ndarray  # Hz
    amplitude: np.ndarray  # single-sided amplitude, units of the signal
    peak_frequency: float  # Hz, parabolic interpolation of the largest bin
    window: tuple


def spectrum(time, x, t0: float, t1: float, pad: int = 1 << 16) -> Spectrum:
    """Amplitude spectrum of x over [t0, t1] (linear trend removed, Hann window, zero-padded);
    the peak frequency is refined by a parabola through the log-amplitudes of the three bins
    around the largest one."""
    dt = _uniform_step(time)
    sel = (time >= t0 - 1e-12) & (time <= t1 + 1e-12)
    y = np.asarray(x, dtype=float)[sel]
    tt = time[sel]
    y = y - np.polyval(np.polyfit(tt - tt[0], y, 1), tt - tt[0])
    w = np.hanning(len(y))
    n = max(pad, 1 << int(math.ceil(math.log2(len(y)))))
    F = np.fft.rfft(y * w, n)
    amp = 2 * np.abs(F) / w.sum()
    f = np.fft.rfftfreq(n, dt)
    i = int(np.argmax(amp[1:])) + 1
    peak = f[i]
    if 1 <= i < len(amp) - 1 and min(amp[i - 1:i + 2]) > 0:
        a, b, c = np.log(amp[i - 1:i + 2])
        den = a - 2 * b + c
        if den != 0:
            peak = f[i] + 0.5 * (a - c) / den * (f[1] - f[0])
    return Spectrum(f, amp, float(peak), (t0, t1))


def firing_frequency(time, w_eng, t0: float, t1: float) -> float:
    """Two firings per revolution of a four-stroke four-cylinder: f = 2*mean(w)/(2*pi)."""
    sel = (time >= t0 - 1e-12) & (time <= t1 + 1e-12)
    return float(2 * np.mean(w_eng[sel]) / (2 * math.pi))


def early_firing_window(time, w_ref, delay: float, length: float) -> tuple:
    """The window of the jerk spectrum: `length` seconds starting `delay` after the engine speed
    reference reaches its final (ECVT) value, when the engine fires at a steady speed. The
    paper's 4.1-4.3 s (Fig 25) is the same moment of its timeline: 40 Hz = 1200 rpm."""
    target = float(np.max(w_ref))
    if not target > 0:
        raise ValueError("the engine speed reference never rises: no firing window")
    k = int(np.argmax(w_ref >= target * (1 - 1e-9)))
    t0 = float(time[k]) + delay
    if t0 + length > time[-1] + 1e-12:
        raise ValueError(f"the run ends before the firing window {t0:g}-{t0 + length:g} s")
    return (t0, t0 + length)


@dataclass(frozen=True)
class ObserverCheck:
    max_error: float  # N.m, max |T_S_hat - T_S| from t_from on
    max_torque: float  # N.m, max |T_S| from t_from on
    share: float  # max_error / max_torque


def observer_check(time, estimate, actual, t_from: float) -> ObserverCheck:
    sel = time >= t_from - 1e-12
    err = float(np.max(np.abs(estimate[sel] - actual[sel])))
    top = float(np.max(np.abs(actual[sel])))
    return ObserverCheck(err, top, err / top)


def _uniform_step(time) -> float:
    d = np.diff(np.asarray(time, dtype=float))
    if len(d) == 0:
        raise ValueError("a metric needs at least two samples")
    dt = float(np.median(d))
    if np.max(np.abs(d - dt)) > 1e-6 * dt + 1e-12:
        raise ValueError("metrics need a uniform time grid (record without event points)")
    return dt


def mt_duration(time, w_eng, t_mt: float, w_target: float = 1200 * np.pi / 30,
                share: float = 0.98) -> float:
    """Seconds from the MT request until the engine first reaches `share` of its ECVT speed
    (nan if it does not within the run)."""
    sel = np.nonzero((time >= t_mt) & (np.asarray(w_eng) >= share * w_target))[0]
    return float(time[sel[0]] - t_mt) if len(sel) else float("nan")


FELT_BAND = 100.0  # Hz: the upper band limit of ISO 2631-1's W_d weighting


def felt_jerk_max(time, acc, t_from: float, band: float = FELT_BAND) -> float:
    """max |d/dt a_b| from t_from on, a_b the acceleration through a zero-phase second-order
    Butterworth low-pass at `band` (filtfilt): the jerk a passenger can feel, without the
    kHz vibration a compliant gearset sends through the stiff drive-shaft model."""
    from scipy import signal

    dt = _uniform_step(time)
    b, a = signal.butter(2, band * 2 * dt)
    ab = signal.filtfilt(b, a, np.asarray(acc, dtype=float))
    jb = np.gradient(ab, time)
    sel = time >= t_from - 1e-12
    return float(np.max(np.abs(jb[sel])))
