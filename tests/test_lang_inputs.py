"""Top-level inputs driven from data: tables and callables through the API, CSV files through
`pshev simulate --input`, against the analytic answer of a first-order lag T y' = u - y, and
against rumoca running the same lag with the input written as an equation."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from helpers import model_path, read_csv
from pshev_dsl import api
from pshev_dsl.diagnostics import UsageError

T = 0.5
LAG = model_path("lang_inputs.pshev")


def run(model="Lag", **kw):
    kw.setdefault("progress", False)
    kw.setdefault("tolerance", 1e-10)
    kw.setdefault("interval", 0.01)
    kw.setdefault("method", "DOP853")
    return api.load(LAG, model=model).simulate(**kw)


def ramp_answer(t, k=1.0, t0=0.0):
    """y of the lag for u = k (t - t0) from t0 on (0 before), y(0) = 0."""
    s = np.maximum(t - t0, 0.0)
    return k * (s - T * (1 - np.exp(-s / T)))


def test_a_table_ramp_gives_the_analytic_lag():
    res = run(inputs={"u": ([0.0, 10.0], [0.0, 10.0])})
    assert np.max(np.abs(res["y"] - ramp_answer(res.time))) < 1e-9
    assert np.allclose(res["u"], res.time, atol=1e-12)
    assert not res.stats.notes or all("not driven" not in n for n in res.stats.notes)


def test_a_table_is_held_constant_outside_its_times():
    res = run(inputs={"u": ([0.5, 1.0], [0.0, 1.0])})
    t, y = res.time, res["y"]
    y1 = ramp_answer(np.array([1.0]), k=2.0, t0=0.5)[0]
    expected = np.where(t <= 1.0, ramp_answer(t, k=2.0, t0=0.5),
                        1 + (y1 - 1) * np.exp(-(t - 1.0) / T))
    assert np.max(np.abs(y - expected)) < 1e-8
    assert np.all(res["u"][t < 0.5] == 0.0) and np.all(res["u"][t > 1.0] == 1.0)


def test_a_callable_drives_the_input():
    res = run(inputs={"u": lambda t: 3.0 * t})
    assert np.max(np.abs(res["y"] - ramp_answer(res.time, k=3.0))) < 1e-9


def test_a_smooth_callable_is_sampled_finely():
    w = 2.0
    res = run(inputs={"u": lambda t: np.sin(w * t)})
    t = res.time  # T y' + y = sin(w t), y(0) = 0
    a = 1 + (w * T) ** 2
    expected = (np.sin(w * t) - w * T * np.cos(w * t) + w * T * np.exp(-t / T)) / a
    assert np.max(np.abs(res["y"] - expected)) < 1e-6


def test_an_undriven_input_is_a_note_that_names_it():
    res = run(model="TwoInputs", inputs={"u": ([0.0, 1.0], [1.0, 1.0])})
    notes = [n for n in res.stats.notes if "not driven" in n]
    assert len(notes) == 1 and "input w " in notes[0] and " u" not in notes[0]
    assert res["y"][-1] == pytest.approx(1.0, abs=1e-9)


def test_driving_an_unknown_name_is_refused():
    with pytest.raises(UsageError, match="'v' is not an undriven top-level input.*: u"):
        run(inputs={"v": ([0.0], [1.0])})
    with pytest.raises(UsageError, match="times must not decrease"):
        run(inputs={"u": ([0.0, 2.0, 1.0], [0.0, 1.0, 2.0])})


def pshev(*args):
    return subprocess.run([sys.executable, "-m", "pshev_dsl", *args], capture_output=True,
                          text=True)


def test_cli_input_csv(tmp_path):
    data = tmp_path / "drive.csv"
    data.write_text("time,u\n0,0\n10,10\n")
    out = tmp_path / "o.csv"
    r = pshev("simulate", LAG, "--model", "Lag", "--input", str(data), "--out", str(out),
              "--tolerance", "1e-10", "--interval", "0.01", "--method", "DOP853")
    assert r.returncode == 0, r.stderr
    res = read_csv(out)
    assert np.max(np.abs(res["y"] - ramp_answer(res["time"]))) < 1e-9
    bad = tmp_path / "bad.csv"
    bad.write_text("time,u\n0,0\n1,x\n")
    r = pshev("simulate", LAG, "--model", "Lag", "--input", str(bad))
    assert r.returncode == 2 and "bad.csv:3:1: error: 'x' in column 'u' is not a number" \
        in r.stderr and "Traceback" not in r.stderr
    r = pshev("simulate", LAG, "--model", "Lag", "--quiet", "--stop", "0.1")
    assert r.returncode == 0
    r = pshev("simulate", LAG, "--model", "Lag", "--stop", "0.1", "--out", str(out))
    assert "note: top-level input u not driven" in r.stderr


RUMOCA_RAMP = open(LAG).read() + """
model LagRamp "the lag with its input as an equation, for the cross-check"
  Lag lag;
equation
  lag.u = time;
end LagRamp;
"""


def test_rumoca_gives_the_same_lag_for_the_input_as_an_equation():
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    # rumoca 0.x has no time-varying inputs= ("a fast-follower"): drive it by an equation
    res = run(inputs={"u": ([0.0, 10.0], [0.0, 10.0])}, interval=0.05)
    r = rm.Session().loads(RUMOCA_RAMP, model="LagRamp").simulate(
        t=(0.0, 2.0), dt=0.05, config=rm.SimConfig(rtol=1e-11, atol=1e-11))
    ref = np.interp(res.time, np.asarray(r.time), np.asarray(r["lag.y"]))
    assert np.max(np.abs(res["y"] - ref)) < 1e-6


def test_a_jump_in_the_table_and_a_discrete_input(tmp_path):
    res = run(inputs={"u": ([0.0, 1.0, 1.0, 2.0], [1.0, 1.0, 0.0, 0.0])}, interval=0.05)
    t = res.time  # u = 1 up to t = 1, then 0: y = 1 - e^{-t/T}, then decays
    y1 = 1 - np.exp(-1.0 / T)
    expected = np.where(t <= 1.0, 1 - np.exp(-t / T), y1 * np.exp(-(t - 1.0) / T))
    assert np.max(np.abs(res["y"] - expected)) < 1e-7
    path = tmp_path / "b.pshev"
    path.write_text("model B\n  input Boolean on;\n  Real y;\nequation\n"
                    "  y = if on then 1 else 0;\nend B;\n")
    with pytest.raises(UsageError, match="only Real inputs"):
        api.load(str(path)).simulate(inputs={"on": ([0.0], [1.0])}, progress=False)
