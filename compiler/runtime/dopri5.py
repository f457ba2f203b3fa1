"""The native explicit integrator: Dormand-Prince 5(4), dense output, relations, stiffness."""
# `integrate` runs whole integration segments in machine code. Its compiled body
# (`integrate_addresses`) is compiled once for all models, eagerly for one signature
# (`SIGNATURE`), and cached by numba under the pshev cache folder (native.py); the model's
# `rhs(t, x, k, dx) -> int` and `crossings(t, x, k, g) -> int` (numba functions compiled
# for native.signature()) come in as their machine addresses and are called as first-class
# functions of native.function_type(). The method and its step-size control follow Dormand & Prince
# (1980) and Hairer, Norsett & Wanner, Solving Ordinary Differential Equations I, sections
# II.4-II.6 (DOPRI5: PI control, dense output of order 4, stiffness detection).
#
# `info` entries 9 (the stiffness count) and, if present, 10 (the controller's last error) are
# also read on entry: a call that continues after status 2 then steps exactly as one call would.
# `work` rows: 0..4 the dense-output coefficients of the last accepted step, 5..11 the stages
# k1..k7, 12 the stage argument (after a step: the argument of stage 6), 13 the new state.
import math

import numpy as np

from compiler.runtime import native

native.configure_numba_cache()  # the loop's machine code goes under the pshev cache folder
from numba import njit, types  # noqa: E402
from numba.core import cgutils  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

WORK_ROWS = 14
_DP_K1, _DP_K2, _DP_K3, _DP_K4, _DP_K5, _DP_K6, _DP_K7 = 5, 6, 7, 8, 9, 10, 11
_DP_YS, _DP_Y1 = 12, 13

_DP_C2, _DP_C3, _DP_C4, _DP_C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_DP_A21 = 1.0 / 5.0
_DP_A31, _DP_A32 = 3.0 / 40.0, 9.0 / 40.0
_DP_A41, _DP_A42, _DP_A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_DP_A51, _DP_A52 = 19372.0 / 6561.0, -25360.0 / 2187.0
_DP_A53, _DP_A54 = 64448.0 / 6561.0, -212.0 / 729.0
_DP_A61, _DP_A62, _DP_A63 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0
_DP_A64, _DP_A65 = 49.0 / 176.0, -5103.0 / 18656.0
# fifth-order weights (= row 7 of A, first same as last)
_DP_B1, _DP_B3, _DP_B4 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0
_DP_B5, _DP_B6 = -2187.0 / 6784.0, 11.0 / 84.0
# fifth- minus fourth-order weights: the local error estimate
_DP_E1, _DP_E3, _DP_E4 = 71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0
_DP_E5, _DP_E6, _DP_E7 = -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0
# dense output (Hairer's contd5)
_DP_D1, _DP_D3 = -12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0
_DP_D4, _DP_D5 = -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0
_DP_D6, _DP_D7 = -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0

_DP_SAFE, _DP_FACMIN, _DP_FACMAX, _DP_BETA = 0.9, 0.2, 10.0, 0.04
_DP_EXPO1 = 0.2 - 0.75 * _DP_BETA
_DP_LOG_1EM4 = math.log(1e-4)
_DP_CONTINUE = -99  # internal: no reason to return after this step
# fractions of a step at which the relations are checked too (as events.INTERIOR)
INTERIOR = (0.25, 0.5, 0.75)


def _signature():
    """int64(rhs_c, rhs_jit, crossings_c, crossings_jit, t, x, t_bound, k, rtol, atol, h,
    hmax, times, j, out, frozen, watch, ops, eps, max_steps, stiff_check, work, info), the model
    functions as their two addresses (see function_addresses); x and k are passed to rhs, so
    C-contiguous (as is work); atol, times, frozen, watch, ops may be any (also read-only)."""
    f8, i8 = types.float64, types.int64
    c1, c2, a1, a2 = f8[::1], f8[:, ::1], f8[:], f8[:, :]
    r1, ri = types.Array(f8, 1, "A", readonly=True), types.Array(i8, 1, "A", readonly=True)
    return i8(i8, i8, i8, i8, f8, c1, f8, c1, f8, r1, f8, f8, r1, i8, a2, ri, ri, ri, f8, i8,
              i8, c2, a1)


SIGNATURE = _signature()
_DP_FUNCTION = native.function_type()


@intrinsic
def _dp_function(typingctx, c_addr, jit_addr):
    """The first-class model function (native.function_type()) at the given addresses.
    numba's own conversion of a dispatcher argument costs ~30 us per argument and call."""
    def codegen(context, builder, signature, args):
        fn = cgutils.create_struct_proxy(_DP_FUNCTION)(context, builder)
        voidptr = context.get_value_type(types.voidptr)
        fn.c_addr = builder.inttoptr(args[0], voidptr)
        fn.py_addr = voidptr(None)
        fn.jit_addr = builder.inttoptr(args[1], voidptr)
        return fn._getvalue()
    return _DP_FUNCTION(types.int64, types.int64), codegen


@njit(cache=True)
def _dp_call_rhs(rhs, t, y, k, dx, info):
    """dx := rhs(t, y); count the call; on a nonzero code note it and the time."""
    code = rhs(t, y, k, dx)
    info[6] += 1
    if code != 0:
        info[7] = code
        info[8] = t
    return code


@njit(cache=True)
def _dp_initial_step(rhs, t, x, k, rtol, atol, hmax, work, info):
    """Hairer's hinit for order 5 from f0 = work[k1] (one rhs call); 0.0 if rhs failed."""
    n = x.shape[0]
    k1, ys, f1 = work[_DP_K1], work[_DP_YS], work[_DP_K2]
    dnf = 0.0
    dny = 0.0
    for i in range(n):
        sk = atol[i] + rtol * abs(x[i])
        dnf += (k1[i] / sk) ** 2
        dny += (x[i] / sk) ** 2
    h = 1e-6 if (dnf <= 1e-10 or dny <= 1e-10) else 0.01 * math.sqrt(dny / dnf)
    h = min(h, hmax)
    for i in range(n):
        ys[i] = x[i] + h * k1[i]
    if _dp_call_rhs(rhs, t + h, ys, k, f1, info) != 0:
        return 0.0
    der2 = 0.0
    for i in range(n):
        sk = atol[i] + rtol * abs(x[i])
        der2 += ((f1[i] - k1[i]) / sk) ** 2
    der12 = max(math.sqrt(der2) / h, math.sqrt(dnf))
    if not math.isfinite(der12):
        return 1e-3 * h
    h1 = max(1e-6, 1e-3 * h) if der12 <= 1e-15 else (0.01 / der12) ** 0.2
    return min(100.0 * h, h1, hmax)


@njit(cache=True)
def _dp_start(rhs, t, x, k, rtol, atol, h, hmax, t_bound, work, info):
    """work[k1] := rhs(t, x) (first same as last within the call, recomputed per call); the
    first step size: h if positive, else Hairer's choice, at most t_bound - t. -1.0 if rhs
    failed or its derivative is not finite (noted in info)."""
    if _dp_call_rhs(rhs, t, x, k, work[_DP_K1], info) != 0:
        return -1.0
    if not _dp_all_finite(work[_DP_K1]):
        info[7] = -1.0
        info[8] = t
        return -1.0
    if not h > 0.0:  # also NaN
        h = _dp_initial_step(rhs, t, x, k, rtol, atol, min(hmax, t_bound - t), work, info)
        if info[7] != 0.0:
            return -1.0
    return min(h, hmax, t_bound - t)


@njit(cache=True)
def _dp_stage_argument(s, h, x, work, y):
    """y := the argument of stage s+1 (s = 1..5), or the new state (s = 6), from x and the
    stages k1..ks in work."""
    w = work
    for i in range(x.shape[0]):
        k1, k2 = w[_DP_K1, i], w[_DP_K2, i]
        if s == 1:
            d = _DP_A21 * k1
        elif s == 2:
            d = _DP_A31 * k1 + _DP_A32 * k2
        elif s == 3:
            d = _DP_A41 * k1 + _DP_A42 * k2 + _DP_A43 * w[_DP_K3, i]
        elif s == 4:
            d = (_DP_A51 * k1 + _DP_A52 * k2 + _DP_A53 * w[_DP_K3, i]
                 + _DP_A54 * w[_DP_K4, i])
        elif s == 5:
            d = (_DP_A61 * k1 + _DP_A62 * k2 + _DP_A63 * w[_DP_K3, i]
                 + _DP_A64 * w[_DP_K4, i] + _DP_A65 * w[_DP_K5, i])
        else:
            d = (_DP_B1 * k1 + _DP_B3 * w[_DP_K3, i] + _DP_B4 * w[_DP_K4, i]
                 + _DP_B5 * w[_DP_K5, i] + _DP_B6 * w[_DP_K6, i])
        y[i] = x[i] + h * d


@njit(cache=True)
def _dp_error_norm(h, x, rtol, atol, work):
    """RMS of the scaled local error estimate; NaN when the new state is not finite."""
    n = x.shape[0]
    if n == 0:
        return 0.0
    w = work
    s = 0.0
    for i in range(n):
        e = h * (_DP_E1 * w[_DP_K1, i] + _DP_E3 * w[_DP_K3, i] + _DP_E4 * w[_DP_K4, i]
                 + _DP_E5 * w[_DP_K5, i] + _DP_E6 * w[_DP_K6, i] + _DP_E7 * w[_DP_K7, i])
        y1 = w[_DP_Y1, i]
        sk = atol[i] + rtol * max(abs(x[i]), abs(y1))
        s += (e / sk) ** 2 + 0.0 * y1  # 0*inf and 0*nan are nan
    return math.sqrt(s / n)


@njit(cache=True)
def _dp_dense_coefficients(h, x, work):
    """Rows 0..4 := the dense-output coefficients of the step of size h from x to work[y1]."""
    w = work
    for i in range(x.shape[0]):
        dy = w[_DP_Y1, i] - x[i]
        bspl = h * w[_DP_K1, i] - dy
        w[0, i] = x[i]
        w[1, i] = dy
        w[2, i] = bspl
        w[3, i] = dy - h * w[_DP_K7, i] - bspl
        w[4, i] = h * (_DP_D1 * w[_DP_K1, i] + _DP_D3 * w[_DP_K3, i] + _DP_D4 * w[_DP_K4, i]
                       + _DP_D5 * w[_DP_K5, i] + _DP_D6 * w[_DP_K6, i] + _DP_D7 * w[_DP_K7, i])


@njit(cache=True)
def _dp_record(t_old, t_new, work, times, j, out):
    """Fill out[i] for times[j..] <= t_new from the dense rows; returns the next j."""
    n = work.shape[1]
    h = t_new - t_old
    while j < times.shape[0] and times[j] <= t_new:
        if times[j] == t_new:
            for c in range(n):
                out[j, c] = work[_DP_Y1, c]
        else:
            th = (times[j] - t_old) / h
            th1 = 1.0 - th
            for c in range(n):
                out[j, c] = work[0, c] + th * (work[1, c] + th1 * (
                    work[2, c] + th * (work[3, c] + th1 * work[4, c])))
        j += 1
    return j


@njit(cache=True)
def _dp_relation_changed(g, frozen, watch, ops, eps):
    """1 if the truth of a watched relation (g_i op 0) differs from frozen, beyond eps."""
    for w in range(watch.shape[0]):
        i = watch[w]
        v = g[i]
        op = ops[i]
        if op == 0:
            truth = v < 0.0
        elif op == 1:
            truth = v <= 0.0
        elif op == 2:
            truth = v > 0.0
        else:
            truth = v >= 0.0
        if (1 if truth else 0) != frozen[i] and abs(v) > eps:
            return 1
    return 0


@njit(cache=True)
def _dp_dense_at(work, t_old, h, t, y):
    """y := the last step's dense output at t."""
    theta = (t - t_old) / h
    theta1 = 1.0 - theta
    for i in range(y.shape[0]):
        y[i] = work[0, i] + theta * (work[1, i] + theta1 * (
            work[2, i] + theta * (work[3, i] + theta1 * work[4, i])))


@njit(cache=True)
def _dp_changed_inside(crossings, t, h, k, g, frozen, watch, ops, eps, work, y):
    """1 if a watched relation differs from frozen at one of the INTERIOR points of the
    step (on its dense output, rows 0..4 of work: computed), -code if crossings failed, else
    0. A relation true only inside a step (a narrow pulse) would otherwise go unseen."""
    for f in INTERIOR:
        tm = t + f * h
        _dp_dense_at(work, t, h, tm, y)
        code = crossings(tm, y, k, g)
        if code != 0:
            return -code
        if _dp_relation_changed(g, frozen, watch, ops, eps) != 0:
            return 1
    return 0


@njit(cache=True)
def _dp_stiffness_ratio(h, work):
    """Hairer's estimate h*|lambda| = h*|k7 - k6| / |y1 - y(stage 6)|; 0 if undefined."""
    num = 0.0
    den = 0.0
    for i in range(work.shape[1]):
        num += (work[_DP_K7, i] - work[_DP_K6, i]) ** 2
        den += (work[_DP_Y1, i] - work[_DP_YS, i]) ** 2
    return h * math.sqrt(num / den) if den > 0.0 else 0.0


@njit(cache=True)
def _dp_stiffness_count(h, work, iasti, nonsti):
    """Hairer's counters after a step: iasti steps with h*lambda > 3.25 (reset after 6
    steps below it in a row), nonsti such steps below it."""
    if _dp_stiffness_ratio(h, work) > 3.25:
        return iasti + 1, 0
    if nonsti + 1 == 6:
        return 0, 6
    return iasti, nonsti + 1


@njit(cache=True)
def _dp_accepted_step_size(h, log_err, log_facold, after_reject):
    """The next step size after an accepted step (PI control): h / fac with fac =
    err^expo1 / facold^beta / safe within [1/facmax, 1/facmin]; no growth after a rejection."""
    fac = math.exp(_DP_EXPO1 * log_err - _DP_BETA * log_facold) / _DP_SAFE
    h_new = h / max(1.0 / _DP_FACMAX, min(1.0 / _DP_FACMIN, fac))
    return min(h_new, h) if after_reject else h_new


@njit(cache=True)
def _dp_status(changed, last, stiff, budget_spent):
    """Why to return after an accepted step, by priority, or _DP_CONTINUE."""
    if changed:
        return 1
    if last:
        return 0
    if stiff:
        return 3
    if budget_spent:
        return 2
    return _DP_CONTINUE


@njit(cache=True)
def _dp_all_finite(v):
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


@njit(cache=True)
def _dp_finish(status, t, h, t_old, j, accepted, rejected, iasti, info):
    info[0] = t
    info[1] = h
    info[2] = t_old
    info[3] = j
    info[4] = accepted
    info[5] = rejected
    info[9] = iasti
    return status


@njit(cache=True)
def _dp_carried_facold(info):
    """The PI controller's previous error from info[10] (if info has it and it is sane), so
    that a call continuing after status 2 steps exactly as one call would; else 1e-4."""
    if info.shape[0] > 10 and 1e-4 <= info[10] <= 1.0:
        return info[10]
    return 1e-4


@njit(SIGNATURE, cache=True)
def integrate_addresses(rhs_c, rhs_jit, crossings_c, crossings_jit, t, x, t_bound, k, rtol,
                        atol, h, hmax, times, j, out, frozen, watch, ops, eps, max_steps,
                        stiff_check, work, info):
    """Integrate from (t, x) towards t_bound; see the module and native.py for the contract.
    Returns 0 t_bound reached, 1 a watched relation changed in the last step (its outputs not
    recorded), 2 max_steps accepted steps (max_steps <= 0: no limit), 3 stiff, -1 rhs or
    crossings failed or the solution is not finite, -2 step size underflow."""
    rhs = _dp_function(rhs_c, rhs_jit)
    crossings = _dp_function(crossings_c, crossings_jit)
    n = x.shape[0]
    iasti = 0
    if stiff_check > 0 and math.isfinite(info[9]) and 0.0 <= info[9] < 1e9:
        iasti = int(info[9])  # a stiffness count carried over from the previous call
    for c in range(6, 9):
        info[c] = 0.0
    if t >= t_bound:
        return _dp_finish(0, t, h, t, j, 0, 0, iasti, info)
    check_relations = frozen.shape[0] > 0 and watch.shape[0] > 0
    g = np.empty(frozen.shape[0])
    yi = np.empty(x.shape[0])  # a state inside the step (the relations' interior check)
    k1, k2, k3, k4 = work[_DP_K1], work[_DP_K2], work[_DP_K3], work[_DP_K4]
    k5, k6, k7 = work[_DP_K5], work[_DP_K6], work[_DP_K7]
    ys, y1 = work[_DP_YS], work[_DP_Y1]
    h = _dp_start(rhs, t, x, k, rtol, atol, h, hmax, t_bound, work, info)
    if h < 0.0:
        return _dp_finish(-1, t, 0.0, t, j, 0, 0, iasti, info)
    accepted = 0
    rejected = 0
    nonsti = 0
    log_facold = math.log(_dp_carried_facold(info))
    reject = False
    nonfinite = False
    t_old = t
    while True:
        if not h >= 1e-14 * max(1.0, abs(t)):
            if nonfinite:
                info[7] = -1.0
                info[8] = t
                return _dp_finish(-1, t, h, t_old, j, accepted, rejected, iasti, info)
            info[8] = t
            return _dp_finish(-2, t, h, t_old, j, accepted, rejected, iasti, info)
        h_proposed = h
        last = t + 1.01 * h >= t_bound
        if last:
            h = t_bound - t
            t_new = t_bound
        else:
            t_new = t + h
        # the stages, written out with rhs called here: a first-class function called from
        # a helper, or from a loop over the stages, costs several times the call itself
        _dp_stage_argument(1, h, x, work, ys)
        ts, calls = t + _DP_C2 * h, 1
        code = rhs(ts, ys, k, k2)
        if code == 0:
            _dp_stage_argument(2, h, x, work, ys)
            ts, calls = t + _DP_C3 * h, 2
            code = rhs(ts, ys, k, k3)
        if code == 0:
            _dp_stage_argument(3, h, x, work, ys)
            ts, calls = t + _DP_C4 * h, 3
            code = rhs(ts, ys, k, k4)
        if code == 0:
            _dp_stage_argument(4, h, x, work, ys)
            ts, calls = t + _DP_C5 * h, 4
            code = rhs(ts, ys, k, k5)
        if code == 0:
            _dp_stage_argument(5, h, x, work, ys)
            ts, calls = t_new, 5
            code = rhs(ts, ys, k, k6)
        if code == 0:
            _dp_stage_argument(6, h, x, work, y1)
            calls = 6
            code = rhs(ts, y1, k, k7)
        info[6] += calls
        if code != 0:
            info[7] = code
            info[8] = ts
            return _dp_finish(-1, t, h_proposed, t_old, j, accepted, rejected, iasti, info)
        err = _dp_error_norm(h, x, rtol, atol, work)
        if not math.isfinite(err):
            nonfinite = True
            reject = True
            rejected += 1
            h = _DP_FACMIN * h
            continue
        nonfinite = False
        log_err = math.log(err) if err > 0.0 else -1e300
        if err > 1.0:  # h / min(1/facmin, err^expo1 / safe)
            h = h / min(1.0 / _DP_FACMIN, math.exp(_DP_EXPO1 * log_err) / _DP_SAFE)
            reject = True
            rejected += 1
            continue
        h_new = _dp_accepted_step_size(h, log_err, log_facold, reject)
        reject = False
        log_facold = max(log_err, _DP_LOG_1EM4)
        if info.shape[0] > 10:
            info[10] = max(err, 1e-4)
        if last:
            h_new = max(h_new, h_proposed)
        h_new = min(h_new, hmax)
        accepted += 1
        changed = 0
        if check_relations:
            code = crossings(t_new, y1, k, g)
            if code != 0:
                info[7] = code
                info[8] = t_new
                return _dp_finish(-1, t, h_new, t_old, j, accepted - 1, rejected, iasti, info)
            changed = _dp_relation_changed(g, frozen, watch, ops, eps)
            if changed == 0:
                _dp_dense_coefficients(h, x, work)
                changed = _dp_changed_inside(crossings, t, h, k, g, frozen, watch, ops, eps,
                                             work, yi)
                if changed < 0:
                    info[7] = -changed
                    info[8] = t + 0.5 * h
                    return _dp_finish(-1, t, h_new, t_old, j, accepted - 1, rejected, iasti,
                                      info)
        stiff = False
        if stiff_check > 0 and (accepted % stiff_check == 0 or iasti > 0):
            iasti, nonsti = _dp_stiffness_count(h, work, iasti, nonsti)
            stiff = iasti >= 15
        status = _dp_status(changed, last, stiff, max_steps > 0 and accepted >= max_steps)
        outputs = changed == 0 and j < times.shape[0] and times[j] <= t_new
        if outputs or status != _DP_CONTINUE:
            _dp_dense_coefficients(h, x, work)
        if outputs:
            j = _dp_record(t, t_new, work, times, j, out)
        for i in range(n):
            x[i] = y1[i]
            k1[i] = k7[i]
        t_old = t
        t = t_new
        h = h_new
        if status != _DP_CONTINUE:
            return _dp_finish(status, t, h, t_old, j, accepted, rejected, iasti, info)


def _locate_signature():
    """float64(crossings_c, crossings_jit, work, t_old, h, k, g, y, index, frozen, op, a, b):
    g (one entry per relation) and y (one per state) are scratch."""
    f8, i8, c1 = types.float64, types.int64, types.float64[::1]
    return f8(i8, i8, f8[:, ::1], f8, f8, c1, c1, c1, i8, i8, i8, f8, f8)


@njit(cache=True)
def _dp_truth(v, op):
    if op == 0:
        return v < 0.0
    if op == 1:
        return v <= 0.0
    if op == 2:
        return v > 0.0
    return v >= 0.0


@njit(_locate_signature(), cache=True)
def locate_addresses(crossings_c, crossings_jit, work, t_old, h, k, g, y, index, frozen, op,
                     a, b):
    """Earliest time in (a, b] at which relation `index` (g op 0) leaves its frozen truth,
    on the last step's dense output: Illinois false position down to 1e-12 relative, as
    compiler.runtime.events.Events._locate_one does in Python. NaN if crossings failed."""
    crossings = _dp_function(crossings_c, crossings_jit)
    values = np.empty(2)
    for end in range(2):
        _dp_dense_at(work, t_old, h, a if end == 0 else b, y)
        if crossings(a if end == 0 else b, y, k, g) != 0:
            return math.nan
        values[end] = g[index]
    ga, gb = values[0], values[1]
    side = 0
    tol = 1e-12 * max(1.0, abs(b))
    for _ in range(200):
        if b - a <= tol:
            break
        m = b - gb * (b - a) / (gb - ga) if gb != ga else 0.5 * (a + b)
        if not (a < m < b):
            m = 0.5 * (a + b)
        _dp_dense_at(work, t_old, h, m, y)
        if crossings(m, y, k, g) != 0:
            return math.nan
        gm = g[index]
        if _dp_truth(gm, op) == (frozen != 0):
            a, ga = m, gm
            if side == -1:
                gb *= 0.5  # Illinois: keep the stale end from stalling the iteration
            side = -1
        else:
            b, gb = m, gm
            if side == 1:
                ga *= 0.5
            side = 1
    return b


def locate(crossings, work, t_old, h, k, g, y, index, frozen, op, a, b) -> float:
    """locate_addresses with the model's crossings function itself."""
    c_addr, jit_addr = function_addresses(crossings)
    return locate_addresses(c_addr, jit_addr, work, t_old, h, k, g, y, int(index),
                            int(frozen), int(op), float(a), float(b))


_ADDRESSES: dict = {}  # id(model function) -> (function, cfunc wrapper address, jit address)


def function_addresses(fn):
    """(cfunc wrapper address, jit address) of a numba function compiled for
    native.signature(); looked up once per function and process."""
    hit = _ADDRESSES.get(id(fn))
    if hit is None or hit[0] is not fn:
        from numba.experimental.function_type import _get_jit_address, _get_wrapper_address

        sig = native.signature()
        hit = (fn, _get_wrapper_address(fn, sig), _get_jit_address(fn, sig))
        _ADDRESSES[id(fn)] = hit
    return hit[1], hit[2]


def integrate(rhs, crossings, t, x, t_bound, k, rtol, atol, h, hmax, times, j, out, frozen,
              watch, ops, eps, max_steps, stiff_check, work, info) -> int:
    """integrate_addresses with the model functions rhs and crossings themselves (numba
    dispatchers compiled for native.signature()); see the module for the contract."""
    rhs_c, rhs_jit = function_addresses(rhs)
    crossings_c, crossings_jit = function_addresses(crossings)
    return integrate_addresses(rhs_c, rhs_jit, crossings_c, crossings_jit, t, x, t_bound, k,
                               rtol, atol, h, hmax, times, j, out, frozen, watch, ops, eps,
                               max_steps, stiff_check, work, info)


def dense_eval(work, t_old, h, ts):
    """States at the times ts (within [t_old, t_old + h]) from the dense rows 0..4 of work,
    for the last accepted step [t_old, t_old + h] (h = info[0] - info[2]); shape (len(ts), n)."""
    theta = ((np.asarray(ts, dtype=float).reshape(-1) - t_old) / h)[:, None]
    theta1 = 1.0 - theta
    r = np.asarray(work)[:5]
    return r[0] + theta * (r[1] + theta1 * (r[2] + theta * (r[3] + theta1 * r[4])))
