"""The derivative annotation of functions (Modelica 3.6, section 12.7.1) in index reduction
(compiler/derivative_calls.py): a call is differentiated into its derivative function's
call, and the inputs named in noDerivative/zeroDerivative are not differentiated. Checked
against closed forms: F = m*d2/dt2 of the prescribed angle."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import model_path
from pshev_dsl import api
from pshev_dsl.diagnostics import PshevError

FILE = model_path("derivative_annotation.pshev")


@pytest.mark.slow  # 21-25 s with an empty cache: three finely sampled callable inputs
def test_index_three_through_a_call_with_no_derivative_of_its_input():
    """Move's position(u, time) with u a top-level input: inlined, index reduction would
    need der(u[1]), which an input does not have; the annotation gives u[2] and u[3]."""
    m = api.load(FILE, model="DerivativeAnnotation.Forced")
    res = m.simulate(inputs={"u[1]": np.sin, "u[2]": np.cos, "u[3]": lambda t: -np.sin(t)},
                     stop=2.0, interval=0.01, progress=False)
    t = np.asarray(res["time"])
    assert np.max(np.abs(res["F"] + 3 * np.sin(t))) < 1e-9
    assert np.max(np.abs(res["w"] - np.cos(t))) < 1e-9
    texts = [str(e.residual) for e in m.causal().differentiated_equations]
    assert "der(phi) - u[2]" in texts and "der(der(phi)) - u[3]" in texts


def test_without_the_annotation_the_input_would_need_a_derivative(tmp_path):
    text = open(FILE).read()
    stripped = text.replace("annotation(derivative(noDerivative = q_qd_qdd) = position_der);",
                            "")
    assert stripped != text
    path = tmp_path / "stripped.pshev"
    path.write_text(stripped)
    with pytest.raises(PshevError, match="time derivative of the input `u\\[1\\]`"):
        api.load(str(path), model="DerivativeAnnotation.Forced").simulate(
            inputs={"u[1]": np.sin, "u[2]": np.cos, "u[3]": np.sin}, stop=0.1,
            progress=False)


def test_zero_derivative_input_and_a_parameter_binding():
    m = api.load(FILE, model="DerivativeAnnotation.Zero")
    res = m.simulate(stop=2.0, interval=0.01, progress=False)
    t = np.asarray(res["time"])
    assert np.max(np.abs(res["F"] + 3 * 2 * np.sin(t))) < 1e-9
    q = 2 * np.sin(1.0)  # the parameter's call is evaluated as it is
    assert np.max(np.abs(res["z"] - q * (1 - np.cos(t)))) < 1e-7
    texts = [str(e.residual) for e in m.causal().differentiated_equations]
    assert "der(phi) - p*cos(time)" in texts  # from f_der, not from differentiating f


def test_msl_move_drives_an_inertia():
    m = api.load(FILE, model="DerivativeAnnotation.MoveInertia")
    res = m.simulate(stop=2.0, interval=0.01, progress=False)
    t = np.asarray(res["time"])
    assert np.max(np.abs(res["torque.tau"] - 0.5 * (-4 * np.sin(2 * t)))) < 1e-9
    assert np.max(np.abs(res["inertia.w"] - 2 * np.cos(2 * t))) < 1e-9


def test_an_unknown_derivative_function_is_a_located_error(tmp_path):
    path = tmp_path / "bad.pshev"
    path.write_text("model Bad\n  function f\n    input Real x;\n    output Real y;\n"
                    "  algorithm\n    y := 2*x;\n    annotation(derivative = f_nosuch);\n"
                    "  end f;\n  Real x;\nequation\n  x = f(time);\nend Bad;\n")
    with pytest.raises(PshevError, match="unknown derivative function 'f_nosuch' of") as e:
        api.load(str(path)).simulate(stop=0.1, progress=False)
    assert e.value.span is not None and e.value.span.line == 11
