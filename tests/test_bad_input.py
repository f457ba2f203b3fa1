"""Bad input that the corpus under tests/errors/ cannot hold (binary files, CLI requests):
each ends in `file:line:col: error:` or `pshev: error:`, exit status 2, and no traceback."""
from __future__ import annotations

from pathlib import Path

from pshev_dsl.cli import main


def check(capsys, *argv) -> tuple[int, str, str]:
    status = main(list(argv))
    out = capsys.readouterr()
    assert "Traceback" not in out.err + out.out
    return status, out.out, out.err


def test_binary_file_is_located(tmp_path, capsys):
    path = tmp_path / "blob.pshev"
    path.write_bytes(bytes(range(256)) * 4)
    status, _, err = check(capsys, "check", str(path))
    assert status == 2
    head, quoted, caret = err.splitlines()[:3]
    assert head.endswith(":2:118: error: binary data: a .pshev file must be UTF-8 text "
                         "(invalid start byte)")
    assert quoted.isprintable() and caret.index("^") == 2 + 117


def test_long_operator_chains_are_not_nesting(tmp_path):
    """`a + b + ...` with 3000 terms (a left-deep tree) flattens without recursion."""
    from pshev_dsl import api
    terms = " + ".join(f"{i}*time" for i in range(3000))
    path = tmp_path / "chain.pshev"
    path.write_text(f"model M\n  Real y;\n  Boolean b;\nequation\n  y = {terms};\n"
                    f"  b = {' or '.join(['time > 0.5'] * 3000)};\nend M;\n")
    flat = api.load(str(path)).flat()
    assert len(flat.equations) == 2


def model_file(tmp_path, text: str) -> str:
    path = tmp_path / "m.pshev"
    path.write_text(text)
    return str(path)


def test_division_by_zero_in_a_binding_names_the_parameter(tmp_path, capsys):
    path = model_file(tmp_path, "model M\n  parameter Real a = 0;\n  parameter Real b = 1/a;\n"
                                "  Real y;\nequation\n  y = b;\nend M;\n")
    status, _, err = check(capsys, "check", path)
    assert status == 2
    assert "the binding of parameter 'b' (1/a) divides by zero with a = 0" in err


def test_division_by_zero_in_an_equation_names_the_variable(tmp_path, capsys):
    path = model_file(tmp_path, "model M\n  parameter Real a = 0;\n  Real y;\nequation\n"
                                "  y = 1/a;\nend M;\n")
    status, _, err = check(capsys, "check", path)
    assert status == 2
    assert "computing 'y' = 1.0/a from the parameters divides by zero with a = 0" in err


def test_parameter_too_large_for_a_real(tmp_path, capsys):
    path = model_file(tmp_path, "model M\n  parameter Real a = 10^200;\n  parameter Real b = a*a;"
                                "\n  Real y;\nequation\n  y = b;\nend M;\n")
    status, _, err = check(capsys, "check", path)
    assert status == 2
    assert "parameter 'b' is too large for a Real" in err


def test_param_override_that_divides_by_zero(tmp_path, capsys):
    first = Path(__file__).resolve().parents[1] / "examples" / "first.pshev"
    status, _, err = check(capsys, "simulate", str(first), "--param", "motor.J=0", "--quiet",
                           "--stop", "0.01", "--out", str(tmp_path / "o.csv"))
    assert status == 2
    assert "computing 1.0/motor.J from the parameters divides by zero with motor.J = 0.0" in err
