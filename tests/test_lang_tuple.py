"""Tuple equations `(a, b) = f(x)` in equation sections and when-clauses, with a skipped
output; against the analytic answers and rumoca."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.diagnostics import PshevError

MODELS = model_path("lang_tuple.pshev")


def run(model, **kw):
    kw.setdefault("progress", False)
    kw.setdefault("tolerance", 1e-10)
    kw.setdefault("method", "DOP853")
    kw.setdefault("interval", 0.05)
    return api.load(MODELS, model=model).simulate(**kw)


def test_each_output_gives_an_equation():
    res = run("Circle")
    t = res.time
    assert np.max(np.abs(res["x"] - np.cos(t))) < 1e-12
    assert np.max(np.abs(res["y"] - np.sin(t))) < 1e-12
    assert np.max(np.abs(res["x2"] - 2 * np.cos(t))) < 1e-12
    assert np.max(np.abs(res["s"] - (1 - np.cos(t)))) < 1e-9


def test_a_tuple_equation_in_a_when_clause():
    res = run("Sampled", interval=0.01)
    t = res.time
    last = np.floor(t / 0.25 + 1e-9) * 0.25  # the latest sample at or before t
    inside = np.abs(t / 0.25 - np.round(t / 0.25)) > 1e-6
    assert np.max(np.abs(res["px"] - 2 * np.cos(last))[inside]) < 1e-12
    assert np.max(np.abs(res["py"] - 2 * np.sin(last))[inside]) < 1e-12


def test_more_targets_than_outputs_is_a_located_error(tmp_path):
    path = tmp_path / "m.pshev"
    path.write_text(open(MODELS).read().replace("(x2, ) = polar(2, time);",
                                                "(x2, x2, x2) = polar(2, time);"))
    with pytest.raises(PshevError) as info:
        api.load(str(path), model="Circle").flat()
    text = info.value.render()
    assert "m.pshev:20:5: error: 'polar' has 2 output(s) but 3 are taken here" in text


def test_rumoca_gives_the_same():
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    # rumoca 0.x refuses the when-clause form ("multi-output event calls"): Circle only
    res = run("Circle", stop=1.0)
    r = rm.Session().loads(open(MODELS).read(), model="Tuples.Circle").simulate(
        t=(0.0, 1.0), dt=0.05, config=rm.SimConfig(rtol=1e-11, atol=1e-11))
    for name in ("x", "y", "x2", "s"):
        ref = np.interp(res.time, np.asarray(r.time), np.asarray(r[name]))
        assert np.max(np.abs(res[name] - ref)) < 1e-6, name
