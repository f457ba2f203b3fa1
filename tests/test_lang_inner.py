"""inner / outer (Modelica 5.4): an outer element is the nearest enclosing inner element of
its name — a parameter, a record and a component shared by users at two nesting depths;
without an inner the outer is a located error. Analytic answers and rumoca."""
from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.diagnostics import PshevError

MODELS = model_path("lang_inner.pshev")


def run(model="World", **kw):
    kw.setdefault("progress", False)
    kw.setdefault("tolerance", 1e-10)
    kw.setdefault("method", "DOP853")
    kw.setdefault("interval", 0.05)
    return api.load(MODELS, model=model).simulate(**kw)


def test_outer_elements_are_the_one_inner_instance():
    names = [v.name for v in api.load(MODELS, model="World").flat().variables]
    assert names.count("ambient.T") == 1 and names.count("src.y") == 1
    assert not any(n.endswith((".ambient.T", ".gain", ".src.y")) for n in names)


def test_nested_users_see_the_inner_values():
    res = run()
    t = res.time
    rate = 2 * 0.5  # the inner gain times the inner ambient.k (modified at the inner)
    for name, t0 in (("pack.a.T", 350.0), ("pack.b.T", 400.0), ("direct.T", 280.0)):
        expected = 280 + (t0 - 280) * np.exp(-rate * t)
        assert np.max(np.abs(res[name] - expected)) < 1e-8, name
    assert res["pack.sum_T"][-1] == pytest.approx(
        res["pack.a.T"][-1] + res["pack.b.T"][-1] + 1.0, abs=1e-9)
    assert res["src.y"][-1] == pytest.approx(1.0, abs=1e-12)


def test_an_inner_parameter_is_one_parameter():
    res = run(params={"gain": 1.0})
    assert res["pack.b.T"][-1] == pytest.approx(280 + 120 * math.exp(-0.5), abs=1e-8)


def error(tmp_path, text):
    path = tmp_path / "m.pshev"
    path.write_text(open(MODELS).read().replace("end Env;", text + "\nend Env;"))
    with pytest.raises(PshevError) as info:
        api.load(str(path), model="Bad").flat()
    return info.value.render()


def test_an_outer_without_inner_is_a_located_error(tmp_path):
    text = error(tmp_path, "model Bad\n  Cell c;\nend Bad;")
    assert "m.pshev:9:" in text and "no enclosing instance of 'c' declares 'inner Ambient " \
        "ambient'" in text


def test_an_outer_cannot_be_modified_nor_mismatch_its_inner(tmp_path):
    text = error(tmp_path, "model Bad\n  inner Ambient ambient;\n  inner parameter Real gain = 1;"
                           "\n  Cell c(ambient(T = 3));\nend Bad;")
    assert "the outer element 'ambient' cannot be modified" in text
    text = error(tmp_path, "model Bad\n  inner Source ambient;\n  inner parameter Real gain = 1;"
                           "\n  Cell c;\nend Bad;")
    assert "the inner 'ambient' is of type Env.Source, not Ambient" in text


def test_rumoca_gives_the_same():
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    res = run(stop=1.0)
    r = rm.Session().loads(open(MODELS).read(), model="Env.World").simulate(
        t=(0.0, 1.0), dt=0.05, config=rm.SimConfig(rtol=1e-11, atol=1e-11))
    for name in r.names:
        if not name.startswith("der("):
            ref = np.interp(res.time, np.asarray(r.time), np.asarray(r[name]))
            assert np.max(np.abs(res[name] - ref)) < 1e-6, name
