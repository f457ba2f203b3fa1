"""The C back end (compiler/codegen/emit_c.py, compiler/runtime/cbackend.py, runtime/c/dopri5.c):
the C model functions against the Python ones, the C DOPRI5 loop against the numba one,
analytic solutions and the MSL references, failures as SimulationErrors, the choice of back
end and the on-disk cache. Models: tests/models/native.pshev, events.pshev, mass_spring.pshev,
the MSL examples of models/Examples and examples/plant_mt.pshev."""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from helpers import MSL_REFERENCE, PROJECT_ROOT, SHARED, model_path
from pshev_dsl.diagnostics import SimulationError, UsageError
from compiler.runtime import cbackend, native
from compiler.runtime.parameters import knowns as knowns_of

pytestmark = pytest.mark.skipif(cbackend.compiler() is None, reason="no C compiler")

NATIVE = model_path("native.pshev")
EVENTS = model_path("events.pshev")
PLANT = str(PROJECT_ROOT / "examples" / "plant_mt.pshev")
REFERENCE = str(MSL_REFERENCE)
COMPARE = str(SHARED / "tools" / "compare_csv.py")
MODELS = {  # name -> (target, class, stop time of the comparisons)
    "First": ("Examples.First", None, None),
    "CoupledClutches": ("Examples.CoupledClutches", None, None),
    "Friction": ("Examples.Friction", None, None),
    "MassSpring": (model_path("mass_spring.pshev"), "MassSpring", None),
    "Relay": (NATIVE, "Relay", None),
    "BouncingBall": (EVENTS, "BouncingBall", None),
    "PlantMT": (PLANT, "PlantMT", 1.2),
}
_LOADED: dict = {}


def load(target, name=None):
    from pshev_dsl import api

    key = (target, name)
    if key not in _LOADED:
        _LOADED[key] = api.load(target, model=name)
    return _LOADED[key]


def simulate(target, name=None, backend="c", **options):
    os.environ["PSHEV_BACKEND"] = backend
    try:
        return load(target, name).simulate(progress=False, **options)
    finally:
        os.environ.pop("PSHEV_BACKEND", None)


@pytest.fixture(autouse=True)
def c_backend(monkeypatch):
    monkeypatch.setenv("PSHEV_BACKEND", "c")


def failure_time(message: str) -> float:
    return float(re.findall(r"time ([-+0-9.eE]+)", message)[-1])


# 1. the C functions = the Python functions -------------------------------------------------
def sample_points(c, rng, n=6):
    """(t, x, knowns) at n random points: states of magnitude ~1, random relation values
    in the knowns (both branches of each if-expression)."""
    base = knowns_of(c)
    for _ in range(n):
        x = rng.standard_normal(c.n_states) * np.asarray(c.state_nominals)
        k = list(base)
        for slot in c.relation_slots:
            k[slot] = float(rng.integers(0, 2))
        yield float(rng.uniform(0, 2)), x, k


@pytest.mark.parametrize("model", list(MODELS))
def test_c_rhs_and_crossings_equal_the_python_ones(model):
    """At random states, times and relation values: relative difference <= 1e-12 (with
    1e-12 times the vector's largest entry as an absolute floor for entries that cancel)."""
    target, name, _ = MODELS[model]
    c = load(target, name).compiled()
    lib = cbackend.model_functions(c)
    rng = np.random.default_rng(11)
    checked = 0
    for t, x, k in sample_points(c, rng):
        fns = c.bind(k)
        kn = np.array(fns["native_knowns"](), dtype=float)
        with np.errstate(all="ignore"):
            try:
                expected = np.asarray(fns["rhs"](t, x), dtype=float)
            except (ArithmeticError, ValueError):
                continue  # a random point outside the model's domain
        dx = np.full(c.n_states, np.nan)
        g = np.full(max(1, len(c.relation_names)), np.nan)
        assert lib.rhs(t, x, kn, dx) == 0 and lib.crossings(t, x, kn, g) == 0
        scale = 1e-12 * max(1.0, np.max(np.abs(expected)))
        np.testing.assert_allclose(dx, expected, rtol=1e-12, atol=scale)
        if c.relation_names:
            expected_g = np.asarray(fns["crossings"](t, x), dtype=float)
            scale = 1e-12 * max(1.0, np.max(np.abs(expected_g)))
            np.testing.assert_allclose(g[:len(expected_g)], expected_g, rtol=1e-12,
                                       atol=scale)
        checked += 1
    assert checked >= 3


# 2. the C loop = the numba loop; analytic solutions; the MSL references ----------------------
@pytest.mark.skipif(not native.available(), reason="numba not installed")
@pytest.mark.parametrize("model", list(MODELS))
def test_c_dopri5_equals_numba_dopri5(model):
    """The same method in C and in numba: the same steps, events and rhs calls, and every
    recorded value within 1e-10 relative (1e-10 of the signal's range absolute)."""
    target, name, stop = MODELS[model]
    a = simulate(target, name, "c", stop=stop, method="DOPRI5")
    b = simulate(target, name, "numba", stop=stop, method="DOPRI5")
    assert a.stats.backend.startswith("C") and b.stats.backend == "numba"
    assert (a.stats.steps, a.stats.rhs_calls, a.stats.state_events) == \
        (b.stats.steps, b.stats.rhs_calls, b.stats.state_events)
    assert a.names == b.names and len(a.time) == len(b.time)
    va, vb = np.asarray(a.values), np.asarray(b.values)
    span = np.ptp(vb, axis=0) + 1e-300
    assert np.max(np.abs(va - vb) / np.maximum(span, np.abs(vb))) <= 1e-10


def test_c_dopri5_damped_mass_spring_matches_analytic():
    """J phi'' + d phi' + k phi = 0 (J = 0.5, k = 8, d = 0.2, phi(0) = 1): within 1e-6."""
    res = simulate(*MODELS["MassSpring"][:2], method="DOPRI5")
    w0, zeta = 4.0, 0.2 / (2 * math.sqrt(8 * 0.5))
    wd = w0 * math.sqrt(1 - zeta ** 2)
    t = res.time
    phi = np.exp(-zeta * w0 * t) * (np.cos(wd * t) + zeta * w0 / wd * np.sin(wd * t))
    assert res.stats.backend.startswith("C") and t[-1] == 5.0
    np.testing.assert_allclose(res["inertia1.phi"], phi, atol=1e-6)


def test_c_dopri5_relay_switches_at_its_crossing():
    """x = exp(-2 t) until x = 0.5 at t1 = ln(2)/2, then 0.5 exp(-(t - t1)/2): within 1e-7."""
    res = simulate(NATIVE, "Relay", tolerance=1e-9)
    t1 = math.log(2) / 2
    t = res.time
    x = np.where(t < t1, np.exp(-2 * t), 0.5 * np.exp(-(t - t1) / 2))
    assert res.stats.backend.startswith("C") and res.stats.state_events == 1
    np.testing.assert_allclose(res["x"], x, atol=1e-7)


def test_c_dopri5_decay_with_a_parameter_override_matches_exp():
    res = simulate(NATIVE, "Decay", tolerance=1e-8, params={"a": 3.0})
    assert res.stats.method == "DOPRI5" and res.stats.backend.startswith("C")
    np.testing.assert_allclose(res["x"], np.exp(-3 * res.time), rtol=1e-7, atol=0)


@pytest.mark.parametrize("name", ["First", "CoupledClutches", "Friction"])
def test_c_dopri5_passes_the_msl_reference(tmp_path, name):
    """The shared compare tool (2e-3 of each signal's range) on the MSL reference signals;
    the friction examples with the reference's event instants (as test_msl_friction.py)."""
    options = {} if name == "First" else dict(interval=5e-4, event_points=True)
    res = simulate(f"Examples.{name}", **options)
    assert res.stats.backend.startswith("C")
    out = tmp_path / f"{name}.csv"
    res.save(str(out))
    signals = f"{REFERENCE}/{name}.signals.txt"
    done = subprocess.run([sys.executable, COMPARE, str(out), f"{REFERENCE}/{name}.csv",
                           "--signals", signals, "--tol", "2e-3"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-2000:]


# 3. failures -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["RootOfNegative", "Pole", "ZeroOverZero"])
def test_c_non_finite_derivative_is_a_simulation_error_with_its_time(name):
    """sqrt(1 - t) (NaN after 1), 1/(1 - t) (inf at 1), sin(t)/t (NaN at 0)."""
    with pytest.raises(SimulationError) as info:
        simulate(NATIVE, name, method="DOPRI5")
    expected = 0.0 if name == "ZeroOverZero" else 1.0
    assert abs(failure_time(str(info.value)) - expected) < 0.05, str(info.value)


def test_c_singular_linear_system_names_system_and_time():
    with pytest.raises(SimulationError) as info:
        simulate(NATIVE, "SingularFromOne", method="DOPRI5")
    text = str(info.value)
    assert "linear system 1 (a) is singular" in text
    assert abs(failure_time(text) - 1.0) < 0.05, text


# 4. the choice of back end -----------------------------------------------------------------
def test_an_unknown_backend_is_a_usage_error(monkeypatch):
    monkeypatch.setenv("PSHEV_BACKEND", "fortran")
    with pytest.raises(UsageError) as info:
        load(NATIVE, "Decay").simulate(progress=False)
    assert "PSHEV_BACKEND='fortran'" in str(info.value)


def test_without_a_compiler_c_refuses_and_auto_takes_numba(monkeypatch):
    """CC names no program: `c` with DOPRI5 is a usage error saying why; `auto` runs numba
    (or LSODA without numba); the numbers stay exp(-2 t)."""
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(UsageError) as info:
        load(NATIVE, "Decay").simulate(progress=False, method="DOPRI5")
    assert "no C compiler was found" in str(info.value)
    monkeypatch.setenv("PSHEV_BACKEND", "auto")
    res = load(NATIVE, "Decay").simulate(progress=False, tolerance=1e-8)
    assert res.stats.backend == ("numba" if native.available() else "")
    np.testing.assert_allclose(res["x"], np.exp(-2 * res.time), rtol=1e-7)


def test_a_failing_compiler_is_reported_and_auto_notes_it(monkeypatch, tmp_path):
    """A compiler that fails (`false`) on a model not yet built: `c` says the compiler
    failed; `auto` runs it on numba with a note."""
    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "false")
    monkeypatch.setattr(cbackend, "_LOADED", {})
    with pytest.raises(UsageError) as info:
        load(NATIVE, "Decay").simulate(progress=False, method="DOPRI5")
    assert "the C compiler failed" in str(info.value)
    if native.available():
        monkeypatch.setenv("PSHEV_BACKEND", "auto")
        res = load(NATIVE, "Decay").simulate(progress=False)
        assert res.stats.backend == "numba"
        assert any("the C back end could not run the model" in n for n in res.stats.notes)


def test_the_library_is_built_once_and_loaded_from_the_cache(monkeypatch, tmp_path):
    """A second process-level load finds the library on disk (no new file, same file)."""
    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(cbackend, "_LOADED", {})
    c = load(NATIVE, "Decay").compiled()
    cbackend.model_functions(c)
    folder = tmp_path / "cache" / "c"
    files = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    assert sum(n.endswith(".so") for n in files) == 1 and any(n.endswith(".o") for n in files)
    monkeypatch.setattr(cbackend, "_LOADED", {})
    cbackend.model_functions(c)
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == files


def test_an_untrusted_c_folder_is_not_loaded(monkeypatch, tmp_path):
    """A world-writable <cache>/c: the library is built in a private folder, with a note."""
    from compiler.codegen import cache

    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(cbackend, "_LOADED", {})
    folder = tmp_path / "cache" / "c"
    folder.mkdir(parents=True)
    os.chmod(tmp_path / "cache", 0o700)
    os.chmod(folder, 0o777)
    res = load(NATIVE, "Decay").simulate(progress=False, tolerance=1e-8)
    notes = res.stats.notes + cache.take_notes()
    assert any("C code is not loaded from the cache" in n for n in notes), notes
    assert not list(folder.iterdir())
    np.testing.assert_allclose(res["x"], np.exp(-2 * res.time), rtol=1e-7)


def test_a_writable_library_in_a_trusted_c_folder_is_not_loaded(monkeypatch, tmp_path):
    """<cache>/c is private, but one built library in it became writable by others: the
    next process builds in a private folder, with a note naming that file."""
    from compiler.codegen import cache

    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(cbackend, "_LOADED", {})
    load(NATIVE, "Decay").simulate(progress=False, tolerance=1e-8)
    folder = tmp_path / "cache" / "c"
    lib = next(folder.glob("pshev_*.so"))
    os.chmod(lib, 0o666)
    cache.take_notes()
    monkeypatch.setattr(cbackend, "_LOADED", {})
    res = load(NATIVE, "Decay").simulate(progress=False, tolerance=1e-8)
    notes = res.stats.notes + cache.take_notes()
    assert any("C code is not loaded from the cache" in n and lib.name in n
               for n in notes), notes
    np.testing.assert_allclose(res["x"], np.exp(-2 * res.time), rtol=1e-7)


@pytest.mark.slow
def test_without_cc_on_path_ziglang_builds_the_same_numbers(monkeypatch, tmp_path):
    """No cc/gcc/clang on PATH, the ziglang package installed: `zig cc` builds the library
    (its first build sets up zig's own cache: ~20 s) and DOPRI5 gives the values of the
    system compiler's build (to 1e-12)."""
    pytest.importorskip("ziglang")
    reference = simulate(NATIVE, "Relay", tolerance=1e-9)
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PSHEV_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(cbackend, "_COMPILER", {})
    monkeypatch.setattr(cbackend, "_LOADED", {})
    res = simulate(NATIVE, "Relay", tolerance=1e-9)
    assert "ziglang" in res.stats.backend
    np.testing.assert_allclose(res["x"], reference["x"], rtol=1e-12, atol=0)


def test_a_warm_c_run_imports_neither_numba_nor_scipy(tmp_path):
    """A second process on a warm cache: `pshev simulate` on the C back end loads the cached
    model and library without numba, scipy, sympy, lark or networkx, and writes exp(-2 t)."""
    out = tmp_path / "d.csv"
    code = ("import sys; from pshev_dsl.cli import main; "
            f"main(['simulate', {NATIVE!r}, '--model', 'Decay', '--tolerance', '1e-8', "
            f"'--out', {str(out)!r}, '--quiet']); "
            "print(sorted(m for m in ('numba', 'scipy', 'sympy', 'lark', 'networkx') "
            "if m in sys.modules))")
    env = dict(os.environ, PSHEV_BACKEND="c", PYTHONPATH=str(PROJECT_ROOT))
    for _ in range(2):  # the first may compile
        done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                              text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout
    data = np.genfromtxt(out, delimiter=",", skip_header=1)
    np.testing.assert_allclose(data[:, 1], np.exp(-2 * data[:, 0]), rtol=1e-7)


def test_arrays_that_do_not_fit_the_model_are_refused_before_the_c_call():
    """The ctypes boundary checks sizes and types: a short state vector, a short knowns
    array, a float32 array or a work array of the wrong shape is an error, not a bad read."""
    c = load(NATIVE, "Relay").compiled()
    lib = cbackend.model_functions(c)
    k = np.array(c.bind(knowns_of(c))["native_knowns"](), dtype=float)
    n = c.n_states
    with pytest.raises(ValueError):
        lib.rhs(0.0, np.zeros(n - 1), k, np.zeros(n))
    with pytest.raises(ValueError):
        lib.crossings(0.0, np.zeros(n), k[:0], np.zeros(4))
    with pytest.raises(TypeError):
        lib.rhs(0.0, np.zeros(n, dtype=np.float32), k, np.zeros(n))
    with pytest.raises(ValueError):
        lib.locate(None, np.zeros((3, n)), 0.0, 0.1, k, np.zeros(4), np.zeros(n), 0, 0, 0,
                   0.0, 0.1)


def _test_model_classes():
    import glob

    out = []
    for path in sorted(glob.glob(model_path("*.pshev"))):
        with open(path) as f:
            out += [(path, m.group(2)) for m in re.finditer(r"^(model|block) (\w+)", f.read(),
                                                               re.M)]
    return out


@pytest.mark.slow
def test_c_rhs_equals_python_rhs_over_all_test_models():
    """Every top-level model of tests/models that compiles, has states and a native form:
    the C rhs and crossings equal the Python ones at random points (as above, 1e-12)."""
    from pshev_dsl.diagnostics import PshevError

    compared, skipped = [], []
    for path, name in _test_model_classes():
        try:
            c = load(path, name).compiled()
        except PshevError:
            skipped.append(name)
            continue
        if not c.native_source or not c.n_states:
            skipped.append(name)
            continue
        lib = cbackend.model_functions(c)
        rng = np.random.default_rng(3)
        for t, x, k in sample_points(c, rng, n=4):
            try:
                fns = c.bind(k)
                with np.errstate(all="ignore"):
                    expected = np.asarray(fns["rhs"](t, x), dtype=float)
                    expected_g = np.asarray(fns["crossings"](t, x), dtype=float)
            except (ArithmeticError, ValueError, PshevError):
                continue  # a random point outside the model's domain
            kn = np.array(fns["native_knowns"](), dtype=float)
            dx, g = np.zeros(c.n_states), np.zeros(max(1, len(c.relation_names)))
            assert lib.rhs(t, x, kn, dx) == 0, name
            lib.crossings(t, x, kn, g)
            for got, want in ((dx, expected), (g[:len(expected_g)], expected_g)):
                finite = np.isfinite(want)
                scale = 1e-12 * max(1.0, np.max(np.abs(want[finite]), initial=0.0))
                np.testing.assert_allclose(got[finite], want[finite], rtol=1e-12, atol=scale,
                                           err_msg=f"{path} {name}")
        compared.append(name)
    assert len(compared) >= 20, (compared, skipped)
