"""Test helpers: paths of test models and the MSL reference-comparison rule (as tools/compare_csv.py).

The rule, as the MSL regression tests apply it:
- continuous signals: the result is interpolated linearly onto the reference times; the error at
  each time is |result - reference| divided by the reference signal's range (max - min, or 1
  where the range is zero); a signal passes when its largest error is <= tol (2e-3);
- discrete signals (names ending in .mode, .startForward, .startBackward, .locked, .free, or
  whose reference takes only integer values): the result, sampled as the last value at or before
  each reference time, equals the reference except within one reference output interval of a
  switching time of the reference.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
TEST_MODELS = PROJECT_ROOT / "tests" / "models"
SHARED = PROJECT_ROOT.parent / "shared"
MSL_REFERENCE = SHARED / "reference" / "msl"
DISCRETE_SUFFIXES = (".mode", ".startForward", ".startBackward", ".locked", ".free")


def model_path(name: str) -> str:
    """The path of a model file in tests/models, as a string."""
    return str(TEST_MODELS / name)


def read_csv(path) -> dict:
    """A CSV with a header row of (quoted) names, as {name: numpy array}."""
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    names = [h.strip().strip('"') for h in rows[0]]
    data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=float)
    return {n: data[:, k] for k, n in enumerate(names)}


def read_signal_list(path) -> list:
    """The compared signal names of a `<Name>.signals.txt` file, without 'time'."""
    names = [line.strip() for line in Path(path).read_text().splitlines() if line.strip()]
    return [n for n in names if n != "time"]


def is_discrete(name: str, ref_values) -> bool:
    """Whether the reference rule treats this signal as discrete."""
    values = np.asarray(ref_values, dtype=float)
    return name.endswith(DISCRETE_SUFFIXES) or bool(np.all(values == np.round(values)))


def continuous_error(t_res, y_res, t_ref, y_ref) -> float:
    """Largest |result - reference| over the reference times, relative to the reference range."""
    t_res, y_res = np.asarray(t_res, float), np.asarray(y_res, float)
    t_ref, y_ref = np.asarray(t_ref, float), np.asarray(y_ref, float)
    span = float(np.max(y_ref) - np.min(y_ref)) or 1.0
    return float(np.max(np.abs(np.interp(t_ref, t_res, y_res) - y_ref)) / span)


def discrete_mismatches(t_res, y_res, t_ref, y_ref) -> int:
    """Reference samples (away from reference switching times) where the result differs."""
    t_res, y_res = np.asarray(t_res, float), np.asarray(y_res, float)
    t_ref, y_ref = np.asarray(t_ref, float), np.asarray(y_ref, float)
    dt = (t_ref[-1] - t_ref[0]) / max(len(t_ref) - 1, 1)
    switches = t_ref[1:][y_ref[1:] != y_ref[:-1]]
    k = np.clip(np.searchsorted(t_res, t_ref + 1e-12, side="right") - 1, 0, len(t_res) - 1)
    near = np.zeros(len(t_ref), dtype=bool)
    for s in switches:
        near |= np.abs(t_ref - s) <= dt * 1.0001
    return int(np.sum((y_res[k] != y_ref) & ~near))


def compare_with_reference(result, reference: dict, signals, tol: float = 2e-3) -> dict:
    """{signal: (passed, measure)} for each signal; `result` maps names to arrays (and 'time').

    `measure` is the largest relative error (continuous) or the number of mismatching samples
    (discrete). A signal missing from the result fails with measure None.
    """
    t_res = np.asarray(result["time"], float)
    outcome = {}
    for name in signals:
        try:
            y_res = np.asarray(result[name], float)
        except KeyError:
            outcome[name] = (False, None)
            continue
        t_ref, y_ref = reference["time"], reference[name]
        if is_discrete(name, y_ref):
            bad = discrete_mismatches(t_res, y_res, t_ref, y_ref)
            outcome[name] = (bad == 0, bad)
        else:
            err = continuous_error(t_res, y_res, t_ref, y_ref)
            outcome[name] = (err <= tol, err)
    return outcome


def format_outcome(outcome: dict) -> str:
    """One line per signal, for assertion messages."""
    lines = []
    for name, (ok, measure) in outcome.items():
        lines.append(f"{'ok  ' if ok else 'FAIL'} {name}: {measure}")
    return "\n".join(lines)


def bounce_times(e=0.8, g=9.81, h0=1.0, n=4):
    """Analytic bounce times of a ball dropped from h0 with restitution e."""
    t = [math.sqrt(2 * h0 / g)]
    v = g * t[0]
    for _ in range(n - 1):
        v *= e
        t.append(t[-1] + 2 * v / g)
    return np.array(t)


def sampled_pi_reference(a, b, Kp, Ki, T, w_ref, n):
    """The exact zero-order-hold recursion of a PI controller sampled every T on the plant
    w(k+1) = a w(k) + b u(k): (plant speeds, controller outputs) at the n samples."""
    w, xi, ws, us = 0.0, 0.0, [], []
    for _ in range(n):
        e = w_ref - w
        xi += T * e
        u = Kp * e + Ki * xi
        ws.append(w)
        us.append(u)
        w = a * w + b * u
    return np.array(ws), np.array(us)
