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
    assert "computing 'y' = 1.0/a divides by zero with a = 0" in err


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
    assert "computing 1.0/motor.J divides by zero with motor.J = 0.0" in err


FIRST = str(Path(__file__).resolve().parents[1] / "examples" / "first.pshev")
SHORT = ["--stop", "0.002", "--interval", "0.001", "--quiet"]


def test_simulate_without_out_writes_the_csv_to_stdout(capsys):
    status, out, _ = check(capsys, "simulate", FIRST, *SHORT, "--vars", "load.w")
    assert status == 0
    assert out.splitlines()[0] == '"time","load.w"'
    assert len(out.splitlines()) == 4


def test_out_that_cannot_be_written(tmp_path, capsys):
    a_file = tmp_path / "a.txt"
    a_file.write_text("")
    cases = {str(tmp_path / "missing" / "x.csv"): "the folder '%s' does not exist"
             % (tmp_path / "missing"),
             str(a_file / "x.csv"): "is a file, not a folder",
             str(tmp_path): "is a folder; give the name of the file to write"}
    if Path("/dev/full").exists():
        cases["/dev/full"] = "cannot write '/dev/full': No space left on device"
    for out, message in cases.items():
        status, _, err = check(capsys, "simulate", FIRST, *SHORT, "--out", out)
        assert status == 2 and message in err, (out, err)


def test_mt_out_that_is_a_file(tmp_path, capsys):
    a_file = tmp_path / "a.txt"
    a_file.write_text("")
    status, _, err = check(capsys, "mt", "--out", str(a_file))
    assert status == 2
    assert f"--out '{a_file}' is a file, not a folder" in err


def test_flatten_into_a_closed_pipe():
    import subprocess
    import sys
    # `true` reads nothing and exits at once, long before pshev has started up and writes
    proc = subprocess.run(f"'{sys.executable}' -m pshev_dsl flatten '{FIRST}' | true",
                          shell=True, capture_output=True, text=True, timeout=120)
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


MODELS = Path(__file__).resolve().parents[1] / "models"


def test_check_a_library_file(capsys):
    status, out, _ = check(capsys, "check", str(MODELS / "Blocks" / "Math.pshev"))
    assert status == 0
    assert "Blocks.Math.Division: ok (1 equations, 0 states; initial values not checked: " \
           "unconnected inputs u1, u2)" in out
    assert out.splitlines()[-1].endswith("6 models/blocks checked; checked only where used: "
                                         "1 package")


def test_check_library_components_with_connectors(capsys):
    status, out, _ = check(capsys, "check", str(MODELS / "Rotational" / "Sources.pshev"),
                           str(MODELS / "Electrical" / "Analog" / "Basic.pshev"))
    assert status == 0
    assert "Electrical.Analog.Basic.Resistor: ok as a library class (6 equations, balanced; " \
           "the flows of n, p are set where it is connected)" in out
    assert "ConstantTorque: ok as a library class (not analysed on its own: parameter " \
           "'tau_constant' has no value, to be given where it is used)" in out


def test_a_users_component_file_is_still_checked_as_a_model(tmp_path, capsys):
    """Outside the library path the same class is a model to simulate: singular on its own."""
    text = (MODELS / "Electrical" / "Analog" / "Basic.pshev").read_text()
    path = model_file(tmp_path, text.replace("within Electrical.Analog;", "").replace(
        "package Basic", "package MyBasic").replace("end Basic;", "end MyBasic;").replace(
        "extends Interfaces.", "extends Electrical.Analog.Interfaces."))
    status, _, err = check(capsys, "check", path, "--model", "Resistor")
    assert status == 2 and "structurally singular" in err, err


def test_check_the_pshev_library_with_its_clocked_controller(capsys):
    """PSHEV.DCCSClocked's blocks and PSHEV.SensorsClocked's take their clock from their
    connectors where they are used: checked on their own they are library classes, not
    errors (they were: 'cannot be inferred'), and the clocked DCCS with its inputs unconnected
    is balanced (its inputs were counted as unknowns of its clocked partition: 263 equations
    for 269 variables)."""
    status, out, err = check(capsys, "check", "PSHEV.DCCSClocked", "PSHEV.SensorsClocked")
    assert status == 0, err
    assert "PSHEV.DCCSClocked.ADFC: ok as a library class (a clocked block: its clock comes " \
           "from its connectors where it is used, not analysed on its own)" in out
    assert "PSHEV.SensorsClocked.Resolver: ok as a library class (a clocked block" in out
    assert "PSHEV.DCCSClocked.DCCS: ok (" in out


def test_a_clocked_model_without_a_clock_is_still_an_error(tmp_path, capsys):
    """A model (no connectors to take a clock from) whose clocked equations have no clock."""
    path = model_file(tmp_path, "model NoClock\n  Real y(start = 0);\nequation\n"
                                "  y = previous(y) + 1;\nend NoClock;\n")
    status, _, err = check(capsys, "check", str(path))
    assert status == 2
    assert "cannot be inferred: sample one of its inputs with a clock" in err


def test_check_the_msl_classes_that_need_their_use(capsys):
    """Classes of the bundled MSL that cannot be analysed alone are library classes, each
    with the reason (they were errors, so `pshev check Modelica` exited 2): an empty default
    table, conditional inputs bound to internal variables, an inverse-model block, a lossy
    gear whose initial point needs its flanges connected; the MSL Trapezoid with its default
    rising = 0 simulates."""
    status, out, err = check(capsys, "check", "Modelica.Blocks.Sources", "Modelica.Blocks.Tables",
                             "Modelica.Blocks.Math.InverseBlockConstraints",
                             "Modelica.Mechanics.Rotational.Components.LossyGear")
    assert status == 0, err
    assert "Modelica.Blocks.Tables.CombiTable1Ds: ok as a library class (not analysed on its " \
           "own: it indexes an array that is empty by default" in out
    assert "Modelica.Blocks.Sources.SineVariableFrequencyAndAmplitude: ok as a library class " \
           "(not analysed on its own: amplitude, f get their values where it is connected)" in out
    assert "InverseBlockConstraints: ok as a library class (not analysed on its own: y1 gets " \
           "its value where it is connected)" in out
    assert "LossyGear: ok as a library class (not analysed on its own: its initial point " \
           "needs the connections of flange_a, flange_b" in out
    assert "Modelica.Blocks.Sources.Trapezoid: ok (" in out
