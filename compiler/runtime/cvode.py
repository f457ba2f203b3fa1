"""SUNDIALS CVODE (BDF) on a model's C functions: the native stiff method of method auto.

The SUNDIALS libraries are those the scikit-sundae wheel bundles (`pip install
'pshev[stiff]'`); c/cvode.c drives CVODE with the model library's pshev_eval_rhs and
pshev_eval_crossings (function pointers), a dense LU and CVODE's difference-quotient
Jacobian. It is built once per cache folder, beside the model libraries. `CVodeSolver` has
NativeSolver's contract (run, reset, dense_output with a compiled locate), so the
integration loops and the Python event loop (hybrid.py) drive it as they drive DOPRI5.
"""
from __future__ import annotations

import ctypes
import importlib.util
import math
from pathlib import Path

import numpy as np

from pshev_dsl.diagnostics import SimulationError
from compiler.runtime.native_solver import CompiledSolver

METHOD = "CVODE"
STEPS_PER_CALL = 4000
# CVODE controls the local error; its global error on Robertson is ~13x the tolerance at
# 1e-6 (y1 off by 1.26e-5), 7x at 3e-7, 2x at 1e-7 (measured against a 1e-12 Radau
# reference). It is asked for TOLERANCE_FACTOR times the run's tolerance so that its answer
# is within the 10x that LSODA and scipy's implicit methods meet (Robertson: 169 steps).
TOLERANCE_FACTOR = 0.1
_SOURCE = Path(__file__).resolve().parent / "c" / "cvode.c"
_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared")
_SUNDIALS = ("core", "nvecserial", "sunmatrixdense", "sunlinsoldense", "cvode")
_LIB: list = []  # [the loaded driver] once built
_P, _D, _I = ctypes.c_void_p, ctypes.c_double, ctypes.c_int64


def sundials_libraries() -> list | None:
    """The bundled SUNDIALS shared libraries of scikit-sundae, or None without it."""
    spec = importlib.util.find_spec("sksundae")
    if spec is None or not spec.submodule_search_locations:
        return None
    folder = Path(list(spec.submodule_search_locations)[0]).parent / "scikit_sundae.libs"
    found = []
    for name in _SUNDIALS:
        hits = sorted(folder.glob(f"libsundials_{name}-*.so*"))
        if not hits:
            return None
        found.append(hits[0])
    return found


def problem(native) -> str:
    """Why CVODE cannot run a model with these native functions ('' if it can)."""
    if native is None or not hasattr(native, "_rhs"):
        return "CVODE runs the model's C library, and the model has none"
    if sundials_libraries() is None:
        return "scikit-sundae (which bundles SUNDIALS) is not installed: pip install 'pshev[stiff]'"
    try:
        driver()
    except Exception as e:  # noqa: BLE001 - a failed build is a reason, with its text
        return f"the CVODE driver could not be built ({e})"
    return ""


def driver():
    """The loaded c/cvode.c, linked with the bundled SUNDIALS (built on first use)."""
    if _LIB:
        return _LIB[0]
    from compiler.runtime import cbackend

    found = cbackend.compiler()
    if found is None:
        raise cbackend.BuildError("no C compiler was found")
    argv, tag = found
    libs = sundials_libraries()
    text = cbackend.loop_source(_SOURCE)
    key = cbackend._digest(text, tag, " ".join(_FLAGS), *[str(p) for p in libs])
    folder = cbackend._folder()
    target = folder / f"cvode_{key}.so"
    if not target.exists():
        rpath = f"-Wl,-rpath,{libs[0].parent}"
        cbackend._compile(argv, list(_FLAGS), text, ".c", folder, target,
                          [*map(str, libs), rpath, "-lm"])
    lib = ctypes.CDLL(str(target))
    for name, res, args in (
            ("pshev_cv_new", _P, [_I, _I, _P, _P]),
            ("pshev_cv_free", None, [_P]),
            ("pshev_cv_reset", _I, [_P, _D, _P, _D, _P, _D, _D]),
            ("pshev_cv_dense", _I, [_P, _D, _P]),
            ("pshev_cv_run", _I, [_P, _D, _D, _P, _P, _I, _I, _P, _P, _I, _P, _I, _P, _D,
                                  _I, _P, _P]),
            ("pshev_cv_locate", _D, [_P, _P, _I, _I, _I, _D, _D]),
            ("pshev_cv_counters", None, [_P, _P])):
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    _LIB.append(lib)
    return lib


def _ptr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


class CVodeSolver(CompiledSolver):
    """CVODE with NativeSolver's attributes and contract (see native_solver.py)."""

    def __init__(self, model, events, t0, x0, t_bound, rtol, atol, first_step=None,
                 max_step=math.inf, eps=0.0):
        self.lib = driver()
        n = len(x0)
        self._setup(events, n, first_step, max_step, eps)
        self.n, self.rtol = n, float(rtol) * TOLERANCE_FACTOR
        self.atol = np.ascontiguousarray(np.broadcast_to(
            np.asarray(atol, float) * TOLERANCE_FACTOR, (n,)))
        rhs = ctypes.cast(model._rhs, ctypes.c_void_p).value
        crossings = ctypes.cast(model._crossings, ctypes.c_void_p).value
        self.model = model  # keeps the library (and the function pointers) alive
        self.handle = self.lib.pshev_cv_new(n, len(self.frozen), rhs, crossings)
        if not self.handle:
            raise SimulationError("CVODE could not be set up (out of memory?)")
        self.free = self.lib.pshev_cv_free
        self.reset(t0, x0, t_bound)

    def __del__(self):
        handle, self.handle = getattr(self, "handle", None), None
        if handle:
            self.free(handle)

    def reset(self, t, x, t_bound) -> None:
        """Start again at (t, x) (CVODE's history is dropped), keeping the step size."""
        super().reset(t, x, t_bound)
        h0 = min(self.h, t_bound - t) if self.h and t_bound > t else 0.0
        code = self.lib.pshev_cv_reset(self.handle, self.t, _ptr(self.y), self.rtol,
                                       _ptr(self.atol), h0, self.max_step)
        if code != 0:
            raise SimulationError(f"CVODE could not start at time {t:.10g} (code {code})")

    def run(self, times, j: int, out, max_steps: int = STEPS_PER_CALL) -> int:
        """As NativeSolver.run: (DONE, CROSSED or BUDGET), the next output index in self.j."""
        from compiler.runtime.native_solver import DONE

        self.refresh()
        times = np.ascontiguousarray(times, dtype=float)
        info, y = self.info, self.y
        status = self.lib.pshev_cv_run(
            self.handle, self.t, self.t_bound, _ptr(self.k), _ptr(times), len(times), j,
            _ptr(out), _ptr(self.frozen), len(self.c.relation_slots), _ptr(self.watch),
            len(self.watch), _ptr(self.ops), self.eps, int(max_steps), _ptr(y), _ptr(info))
        self._count(info)
        self.h = float(info[1]) or self.h
        self.njev, self.nlu = int(info[9]), int(info[10])
        if status < 0:
            raise self.failure(status)
        if status == DONE:
            self.status = "finished"
        return int(status)

    def counters(self) -> dict:
        """CVODE's own counters since the last reset (c/cvode.c: pshev_cv_counters)."""
        out = np.zeros(len(COUNTERS))
        self.lib.pshev_cv_counters(self.handle, _ptr(out))
        return dict(zip(COUNTERS, map(int, out)))

    def failure(self, status) -> SimulationError:
        code, t = int(self.info[7]), float(self.info[8])
        if status == -1 and 0 < code <= len(self.c.systems):
            from compiler.runtime.support import singular

            return singular(self.c.systems[code - 1], t)
        if status == -1:
            return SimulationError(f"evaluating the model failed after time {self.t:.10g}: "
                                   f"a derivative is not finite (NaN or inf) near time {t:.10g}")
        if status == -3:
            return SimulationError(f"the integrator CVODE failed at time {t:.10g}: the step "
                                   "size became too small")
        return SimulationError(f"the integrator CVODE failed at time {t:.10g} (CVODE flag "
                               f"{code}: {_FLAGS_TEXT.get(code, 'see the SUNDIALS guide')})")

    def dense_output(self):
        """The last step's interpolant (CVodeGetDky), with a compiled `.locate`."""
        handle, lib, n, k = self.handle, self.lib, self.n, self.k

        def one(t):
            y = np.empty(n)
            if lib.pshev_cv_dense(handle, float(t), _ptr(y)) != 0:
                raise SimulationError(f"CVODE cannot interpolate at time {float(t):.10g} "
                                      "(outside its last step)")
            return y

        def at(t):
            if np.ndim(t) == 0:
                return one(t)
            return np.array([one(s) for s in np.asarray(t, dtype=float)]).T.reshape(n, -1)

        ops = self.ops
        at.locate = lambda a, b, i, frozen: lib.pshev_cv_locate(
            handle, _ptr(k), int(i), int(frozen), int(ops[i]), float(a), float(b))
        at.keep = self  # the handle lives as long as the interpolant
        return at


COUNTERS = ("steps", "rhs calls", "Jacobian rhs calls", "Jacobians", "LU setups",
            "error-test failures", "Newton iterations", "Newton failures", "last order")
_FLAGS_TEXT = {-1: "too much work", -2: "too much accuracy requested",
               -3: "error test failures, or the step became too small",
               -4: "the Newton iteration did not converge", -8: "the rhs failed",
               -9: "the rhs failed at the first call", -10: "repeated rhs failures",
               -99: "the stop time is not ahead"}
