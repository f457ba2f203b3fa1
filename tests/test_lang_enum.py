"""Enumerations: `type E = enumeration(...)`, literals, comparisons, Integer(e), loops and
array dimensions over an enumeration, discrete enumeration variables; StateSelect as a real
enumeration. Numbers against the analytic answers, and against rumoca where it supports the
model."""
from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.diagnostics import PshevError
from pshev_dsl.parser import parse_text

MODELS = model_path("lang_enum.pshev")


def run(model, **kw):
    kw.setdefault("progress", False)
    kw.setdefault("tolerance", 1e-10)
    kw.setdefault("method", "DOP853")
    kw.setdefault("interval", 0.05)
    return api.load(MODELS, model=model).simulate(**kw)


def test_the_parser_keeps_literals_and_descriptions():
    cls = parse_text('type E = enumeration(a "first", b, c) "abc";').classes[0]
    assert [(lit.name, lit.description) for lit in cls.enumeration] == \
        [("a", "first"), ("b", ""), ("c", "")]
    assert cls.kind == "type" and cls.description == "abc"


def test_arrays_loops_and_ordinals_over_an_enumeration():
    res = run("Ratios")
    assert res["total"][-1] == 6.0
    assert [res[f"seen[{k}]"][-1] for k in (1, 2, 3)] == [10.0, 20.0, 30.0]
    assert res["k"][-1] == 2.0  # Integer(Gear.mid)
    assert res["w"][-1] == pytest.approx(2.0, abs=1e-12)  # ratio[Gear.mid] * t


def test_a_discrete_enumeration_switches_and_compares():
    res = run("Shift", interval=0.01)
    t = res.time
    assert np.all(res["gear"][t < 0.49] == 1.0) and np.all(res["gear"][t > 0.51] == 3.0)
    assert np.all(res["r"][t < 0.49] == 3.0) and np.all(res["r"][t > 0.51] == 1.0)


def test_state_select_is_an_enumeration():
    res = run("Select")
    assert res["n"][-1] == 4.0 and res["preferred"][-1] == 1.0
    assert res["x"][-1] == pytest.approx(math.exp(-1.0), abs=1e-9)
    flat = api.load(MODELS, model="Select").flat()
    assert flat.var("x").state_select == "prefer"


def test_an_unknown_literal_is_a_located_error():
    m = api.load(MODELS, model="Indexed")
    text = open(MODELS).read().replace("ratio[Gear.low]", "ratio[Gear.top]")
    other = MODELS.replace("lang_enum.pshev", "lang_enum_bad.pshev")
    try:
        open(other, "w").write(text)
        with pytest.raises(PshevError) as info:
            api.load(other, model="Indexed").flat()
        assert "enumeration 'Enums.Gear' has no literal 'top' (its literals: low, mid, high)" \
            in info.value.render()
        assert "lang_enum_bad.pshev:" in info.value.render()
    finally:
        import os
        os.remove(other)
    assert m.flat() is not None


MIXED = """model Mixed "comparisons across enumeration types"
  type Gear = enumeration(first, second);
  type Mode = enumeration(off, on);
  type Speed = Gear "a short type of Gear: the same enumeration";
  parameter Gear g = Gear.second;
  parameter Mode m = Mode.on;
  Speed s(start = Gear.second);
  Real x(start = 1, fixed = true);
equation
  when time > 0.5 then
    s = Gear.first;
  end when;
  der(x) = if {cond} then -x else x;
end Mixed;
"""


@pytest.mark.parametrize("cond, needle", [
    ("g == Mode.on", "'==' compares values of two enumeration types, Mixed.Gear and Mixed.Mode"),
    ("g < m", "'<' compares values of two enumeration types, Mixed.Gear and Mixed.Mode"),
    ("s <> Mode.off", "'<>' compares values of two enumeration types, Mixed.Gear and "
                      "Mixed.Mode"),
    ("g == 2", "'==' compares a value of the enumeration Mixed.Gear with a number"),
])
def test_comparing_two_enumeration_types_or_a_number_is_a_located_error(tmp_path, cond, needle):
    """Modelica compares values of one enumeration type only; pshev computes with ordinals,
    so Gear.second == Mode.on used to be silently true."""
    f = tmp_path / "Mixed.mo"
    f.write_text(MIXED.replace("{cond}", cond))
    with pytest.raises(PshevError) as info:
        api.load(str(f), model="Mixed").flat()
    assert needle in info.value.render()
    assert info.value.span is not None and info.value.span.line == 13


@pytest.mark.parametrize("cond, rate", [("g == Gear.second and s == g", -1.0),
                                        ("Integer(g) == Integer(m)", -1.0),
                                        ("s >= Gear.second", -1.0), ("m == Mode.off", 1.0)])
def test_comparisons_within_one_enumeration_type_run(tmp_path, cond, rate):
    f = tmp_path / "Mixed.mo"
    f.write_text(MIXED.replace("{cond}", cond))
    res = api.load(str(f), model="Mixed").simulate(stop=0.4, interval=0.1, tolerance=1e-10,
                                                    progress=False)
    assert res["x"][-1] == pytest.approx(math.exp(rate * 0.4), rel=1e-8)


@pytest.mark.parametrize("model", ["Enums.Shift", "Enums.Indexed"])
def test_rumoca_gives_the_same(model):
    rm = pytest.importorskip("rumoca", reason="rumoca is not installed (pip install rumoca)")
    # rumoca 0.x refuses `for g in Gear` ("'Gear' is a class, not a variable") and has no
    # StateSelect literals in equations: Ratios and Select run in pshev only
    res = run(model.split(".")[1], stop=1.0)
    r = rm.Session().loads(open(MODELS).read(), model=model).simulate(
        t=(0.0, 1.0), dt=0.05, config=rm.SimConfig(rtol=1e-11, atol=1e-11))
    for name in r.names:
        if name.startswith("der("):
            continue
        ref = np.interp(res.time, np.asarray(r.time), np.asarray(r[name]))
        near_event = np.abs(res.time - 0.5) < 0.051
        assert np.max(np.abs(res[name] - ref)[~near_event]) < 1e-6, name
