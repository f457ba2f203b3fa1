/* pshev: the DOPRI5 loop in C, compiled once and linked into each model's shared library.
 *
 * The same method, step-size control, dense output, relation checks and stiffness test as
 * compiler/runtime/dopri5.py (the numba loop), statement for statement, with the model's
 * pshev_rhs and pshev_crossings (the generated C above this file) called directly. Dormand &
 * Prince (1980); Hairer, Norsett & Wanner, Solving ODEs I, II.4-II.6 (PI control, dense
 * output of order 4, stiffness detection).
 *
 * work: WORK_ROWS x n, row-major. Rows 0..4 the dense-output coefficients of the last
 * accepted step, 5..11 the stages k1..k7, 12 the stage argument, 13 the new state.
 * info (ninfo >= 11): 0 t, 1 h, 2 t_old, 3 j, 4 accepted, 5 rejected, 6 rhs calls, 7 failure
 * code, 8 failure time, 9 stiffness count (read on entry too), 10 the controller's last error
 * (read on entry too).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

/* the model functions (the generated C, compiled on its own and linked with this loop) */
int64_t pshev_rhs(double t, const double *restrict x, const double *restrict k,
                  double *restrict dx);
int64_t pshev_crossings(double t, const double *restrict x, const double *restrict k,
                        double *restrict g);

#define K1 5
#define K2 6
#define K3 7
#define K4 8
#define K5 9
#define K6 10
#define K7 11
#define YS 12
#define Y1 13
#define W(r, i) work[(r) * n + (i)]

static const double C2 = 1.0 / 5.0, C3 = 3.0 / 10.0, C4 = 4.0 / 5.0, C5 = 8.0 / 9.0;
static const double A21 = 1.0 / 5.0;
static const double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
static const double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
static const double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0;
static const double A53 = 64448.0 / 6561.0, A54 = -212.0 / 729.0;
static const double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0;
static const double A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0;
static const double B1 = 35.0 / 384.0, B3 = 500.0 / 1113.0, B4 = 125.0 / 192.0;
static const double B5 = -2187.0 / 6784.0, B6 = 11.0 / 84.0;
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0;
static const double E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0;
static const double D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0;
static const double D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;
static const double SAFE = 0.9, FACMIN = 0.2, FACMAX = 10.0, BETA = 0.04;
#define EXPO1 (0.2 - 0.75 * BETA)
#define CONTINUE_ (-99)
static const double INTERIOR[3] = {0.25, 0.5, 0.75};

static int64_t call_rhs(double t, const double *y, const double *k, double *dx, double *info)
{
    int64_t code = pshev_rhs(t, y, k, dx);
    info[6] += 1;
    if (code != 0) {
        info[7] = (double)code;
        info[8] = t;
    }
    return code;
}

static int all_finite(const double *v, int64_t n)
{
    for (int64_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static double initial_step(double t, const double *x, int64_t n, const double *k, double rtol,
                           const double *atol, double hmax, double *work, double *info)
{
    double *k1 = &W(K1, 0), *ys = &W(YS, 0), *f1 = &W(K2, 0);
    double dnf = 0.0, dny = 0.0;
    for (int64_t i = 0; i < n; i++) {
        double sk = atol[i] + rtol * fabs(x[i]);
        dnf += (k1[i] / sk) * (k1[i] / sk);
        dny += (x[i] / sk) * (x[i] / sk);
    }
    double h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : 0.01 * sqrt(dny / dnf);
    h = fmin(h, hmax);
    for (int64_t i = 0; i < n; i++) ys[i] = x[i] + h * k1[i];
    if (call_rhs(t + h, ys, k, f1, info) != 0) return 0.0;
    double der2 = 0.0;
    for (int64_t i = 0; i < n; i++) {
        double sk = atol[i] + rtol * fabs(x[i]);
        der2 += ((f1[i] - k1[i]) / sk) * ((f1[i] - k1[i]) / sk);
    }
    double der12 = fmax(sqrt(der2) / h, sqrt(dnf));
    if (!isfinite(der12)) return 1e-3 * h;
    double h1 = der12 <= 1e-15 ? fmax(1e-6, 1e-3 * h) : pow(0.01 / der12, 0.2);
    return fmin(fmin(100.0 * h, h1), hmax);
}

static double start(double t, const double *x, int64_t n, const double *k, double rtol,
                    const double *atol, double h, double hmax, double t_bound, double *work,
                    double *info)
{
    if (call_rhs(t, x, k, &W(K1, 0), info) != 0) return -1.0;
    if (!all_finite(&W(K1, 0), n)) {
        info[7] = -1.0;
        info[8] = t;
        return -1.0;
    }
    if (!(h > 0.0)) {
        h = initial_step(t, x, n, k, rtol, atol, fmin(hmax, t_bound - t), work, info);
        if (info[7] != 0.0) return -1.0;
    }
    return fmin(fmin(h, hmax), t_bound - t);
}

static void stage_argument(int s, double h, const double *x, int64_t n, const double *work,
                           double *y)
{
    for (int64_t i = 0; i < n; i++) {
        double k1 = W(K1, i), k2 = W(K2, i), d;
        if (s == 1) d = A21 * k1;
        else if (s == 2) d = A31 * k1 + A32 * k2;
        else if (s == 3) d = A41 * k1 + A42 * k2 + A43 * W(K3, i);
        else if (s == 4) d = (A51 * k1 + A52 * k2 + A53 * W(K3, i) + A54 * W(K4, i));
        else if (s == 5)
            d = (A61 * k1 + A62 * k2 + A63 * W(K3, i) + A64 * W(K4, i) + A65 * W(K5, i));
        else
            d = (B1 * k1 + B3 * W(K3, i) + B4 * W(K4, i) + B5 * W(K5, i) + B6 * W(K6, i));
        y[i] = x[i] + h * d;
    }
}

static double error_norm(double h, const double *x, int64_t n, double rtol, const double *atol,
                         const double *work)
{
    if (n == 0) return 0.0;
    double s = 0.0;
    for (int64_t i = 0; i < n; i++) {
        double e = h * (E1 * W(K1, i) + E3 * W(K3, i) + E4 * W(K4, i) + E5 * W(K5, i)
                        + E6 * W(K6, i) + E7 * W(K7, i));
        double y1 = W(Y1, i);
        double sk = atol[i] + rtol * fmax(fabs(x[i]), fabs(y1));
        s += (e / sk) * (e / sk) + 0.0 * y1; /* 0*inf and 0*nan are nan */
    }
    return sqrt(s / (double)n);
}

static void dense_coefficients(double h, const double *x, int64_t n, double *work)
{
    for (int64_t i = 0; i < n; i++) {
        double dy = W(Y1, i) - x[i];
        double bspl = h * W(K1, i) - dy;
        W(0, i) = x[i];
        W(1, i) = dy;
        W(2, i) = bspl;
        W(3, i) = dy - h * W(K7, i) - bspl;
        W(4, i) = h * (D1 * W(K1, i) + D3 * W(K3, i) + D4 * W(K4, i) + D5 * W(K5, i)
                       + D6 * W(K6, i) + D7 * W(K7, i));
    }
}

static int64_t record(double t_old, double t_new, const double *work, int64_t n,
                      const double *times, int64_t ntimes, int64_t j, double *out)
{
    double h = t_new - t_old;
    while (j < ntimes && times[j] <= t_new) {
        if (times[j] == t_new) {
            for (int64_t c = 0; c < n; c++) out[j * n + c] = W(Y1, c);
        } else {
            double th = (times[j] - t_old) / h, th1 = 1.0 - th;
            for (int64_t c = 0; c < n; c++)
                out[j * n + c] = W(0, c) + th * (W(1, c) + th1 * (
                    W(2, c) + th * (W(3, c) + th1 * W(4, c))));
        }
        j++;
    }
    return j;
}

/* truth() and relation_changed(): relations.c, put in front of this text */

static void dense_at(const double *work, int64_t n, double t_old, double h, double t, double *y)
{
    double theta = (t - t_old) / h, theta1 = 1.0 - theta;
    for (int64_t i = 0; i < n; i++)
        y[i] = W(0, i) + theta * (W(1, i) + theta1 * (W(2, i) + theta * (W(3, i) + theta1 * W(4, i))));
}

static int64_t changed_inside(double t, double h, const double *k, double *g,
                              const int64_t *frozen, const int64_t *watch, int64_t nwatch,
                              const int64_t *ops, double eps, const double *work, int64_t n,
                              double *y)
{
    for (int f = 0; f < 3; f++) {
        double tm = t + INTERIOR[f] * h;
        dense_at(work, n, t, h, tm, y);
        int64_t code = pshev_crossings(tm, y, k, g);
        if (code != 0) return -code;
        if (relation_changed(g, frozen, watch, nwatch, ops, eps)) return 1;
    }
    return 0;
}

static double stiffness_ratio(double h, const double *work, int64_t n)
{
    double num = 0.0, den = 0.0;
    for (int64_t i = 0; i < n; i++) {
        double a = W(K7, i) - W(K6, i), b = W(Y1, i) - W(YS, i);
        num += a * a;
        den += b * b;
    }
    return den > 0.0 ? h * sqrt(num / den) : 0.0;
}

static int64_t finish(int64_t status, double t, double h, double t_old, int64_t j,
                      int64_t accepted, int64_t rejected, int64_t iasti, double *info)
{
    info[0] = t;
    info[1] = h;
    info[2] = t_old;
    info[3] = (double)j;
    info[4] = (double)accepted;
    info[5] = (double)rejected;
    info[9] = (double)iasti;
    return status;
}

int64_t pshev_integrate(double t, double *x, int64_t n, double t_bound, const double *k,
                        double rtol, const double *atol, double h, double hmax,
                        const double *times, int64_t ntimes, int64_t j, double *out,
                        const int64_t *frozen, int64_t nfrozen, const int64_t *watch,
                        int64_t nwatch, const int64_t *ops, double eps, int64_t max_steps,
                        int64_t stiff_check, double *work, double *info, int64_t ninfo)
{
    int64_t iasti = 0;
    if (stiff_check > 0 && isfinite(info[9]) && 0.0 <= info[9] && info[9] < 1e9)
        iasti = (int64_t)info[9];
    for (int c = 6; c < 9; c++) info[c] = 0.0;
    if (t >= t_bound) return finish(0, t, h, t, j, 0, 0, iasti, info);
    int check_relations = nfrozen > 0 && nwatch > 0;
    double *g = malloc(sizeof(double) * (size_t)(nfrozen > 0 ? nfrozen : 1));
    double *yi = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    if (!g || !yi) {
        free(g);
        free(yi);
        info[7] = -3.0;
        info[8] = t;
        return finish(-1, t, h, t, j, 0, 0, iasti, info);
    }
    double *k2 = &W(K2, 0), *k3 = &W(K3, 0), *k4 = &W(K4, 0), *k5 = &W(K5, 0);
    double *k6 = &W(K6, 0), *k7 = &W(K7, 0), *ys = &W(YS, 0), *y1 = &W(Y1, 0);
    double *k1 = &W(K1, 0);
    int64_t status;
    h = start(t, x, n, k, rtol, atol, h, hmax, t_bound, work, info);
    if (h < 0.0) {
        status = finish(-1, t, 0.0, t, j, 0, 0, iasti, info);
        goto done;
    }
    int64_t accepted = 0, rejected = 0, nonsti = 0;
    double facold = (ninfo > 10 && 1e-4 <= info[10] && info[10] <= 1.0) ? info[10] : 1e-4;
    double log_facold = log(facold);
    int reject = 0, nonfinite = 0;
    double t_old = t;
    for (;;) {
        if (!(h >= 1e-14 * fmax(1.0, fabs(t)))) {
            if (nonfinite) {
                info[7] = -1.0;
                info[8] = t;
                status = finish(-1, t, h, t_old, j, accepted, rejected, iasti, info);
                goto done;
            }
            info[8] = t;
            status = finish(-2, t, h, t_old, j, accepted, rejected, iasti, info);
            goto done;
        }
        double h_proposed = h, t_new, ts;
        int last = t + 1.01 * h >= t_bound;
        if (last) {
            h = t_bound - t;
            t_new = t_bound;
        } else {
            t_new = t + h;
        }
        int64_t code, calls;
        stage_argument(1, h, x, n, work, ys);
        ts = t + C2 * h, calls = 1;
        code = pshev_rhs(ts, ys, k, k2);
        if (code == 0) {
            stage_argument(2, h, x, n, work, ys);
            ts = t + C3 * h, calls = 2;
            code = pshev_rhs(ts, ys, k, k3);
        }
        if (code == 0) {
            stage_argument(3, h, x, n, work, ys);
            ts = t + C4 * h, calls = 3;
            code = pshev_rhs(ts, ys, k, k4);
        }
        if (code == 0) {
            stage_argument(4, h, x, n, work, ys);
            ts = t + C5 * h, calls = 4;
            code = pshev_rhs(ts, ys, k, k5);
        }
        if (code == 0) {
            stage_argument(5, h, x, n, work, ys);
            ts = t_new, calls = 5;
            code = pshev_rhs(ts, ys, k, k6);
        }
        if (code == 0) {
            stage_argument(6, h, x, n, work, y1);
            calls = 6;
            code = pshev_rhs(ts, y1, k, k7);
        }
        info[6] += (double)calls;
        if (code != 0) {
            info[7] = (double)code;
            info[8] = ts;
            status = finish(-1, t, h_proposed, t_old, j, accepted, rejected, iasti, info);
            goto done;
        }
        double err = error_norm(h, x, n, rtol, atol, work);
        if (!isfinite(err)) {
            nonfinite = 1;
            reject = 1;
            rejected++;
            h = FACMIN * h;
            continue;
        }
        nonfinite = 0;
        double log_err = err > 0.0 ? log(err) : -1e300;
        if (err > 1.0) {
            h = h / fmin(1.0 / FACMIN, exp(EXPO1 * log_err) / SAFE);
            reject = 1;
            rejected++;
            continue;
        }
        double fac = exp(EXPO1 * log_err - BETA * log_facold) / SAFE;
        double h_new = h / fmax(1.0 / FACMAX, fmin(1.0 / FACMIN, fac));
        if (reject) h_new = fmin(h_new, h);
        reject = 0;
        log_facold = fmax(log_err, log(1e-4));
        if (ninfo > 10) info[10] = fmax(err, 1e-4);
        if (last) h_new = fmax(h_new, h_proposed);
        h_new = fmin(h_new, hmax);
        accepted++;
        int64_t changed = 0;
        if (check_relations) {
            code = pshev_crossings(t_new, y1, k, g);
            if (code != 0) {
                info[7] = (double)code;
                info[8] = t_new;
                status = finish(-1, t, h_new, t_old, j, accepted - 1, rejected, iasti, info);
                goto done;
            }
            changed = relation_changed(g, frozen, watch, nwatch, ops, eps);
            if (changed == 0) {
                dense_coefficients(h, x, n, work);
                changed = changed_inside(t, h, k, g, frozen, watch, nwatch, ops, eps, work, n, yi);
                if (changed < 0) {
                    info[7] = (double)(-changed);
                    info[8] = t + 0.5 * h;
                    status = finish(-1, t, h_new, t_old, j, accepted - 1, rejected, iasti, info);
                    goto done;
                }
            }
        }
        int stiff = 0;
        if (stiff_check > 0 && (accepted % stiff_check == 0 || iasti > 0)) {
            if (stiffness_ratio(h, work, n) > 3.25) {
                iasti += 1;
                nonsti = 0;
            } else if (nonsti + 1 == 6) {
                iasti = 0;
                nonsti = 6;
            } else {
                nonsti += 1;
            }
            stiff = iasti >= 15;
        }
        int64_t st;
        if (changed) st = 1;
        else if (last) st = 0;
        else if (stiff) st = 3;
        else if (max_steps > 0 && accepted >= max_steps) st = 2;
        else st = CONTINUE_;
        int outputs = changed == 0 && j < ntimes && times[j] <= t_new;
        if (outputs || st != CONTINUE_) dense_coefficients(h, x, n, work);
        if (outputs) j = record(t, t_new, work, n, times, ntimes, j, out);
        for (int64_t i = 0; i < n; i++) {
            x[i] = y1[i];
            k1[i] = k7[i];
        }
        t_old = t;
        t = t_new;
        h = h_new;
        if (st != CONTINUE_) {
            status = finish(st, t, h, t_old, j, accepted, rejected, iasti, info);
            goto done;
        }
    }
done:
    free(g);
    free(yi);
    return status;
}

/* The dense output of the last step, as relations.c's illinois reads it. */
typedef struct {
    const double *work, *k;
    double *g, *y, t_old, h;
    int64_t n, index;
} dp_step;

static int dp_crossing_at(void *ctx, double t, double *value)
{
    dp_step *s = (dp_step *)ctx;
    dense_at(s->work, s->n, s->t_old, s->h, t, s->y);
    if (pshev_crossings(t, s->y, s->k, s->g) != 0) return 1;
    *value = s->g[s->index];
    return 0;
}

/* The earliest time in (a, b] at which relation `index` (g op 0) leaves its frozen truth, on
 * the last step's dense output (relations.c's illinois). NaN if crossings failed. g (one
 * entry per relation) and y (one per state) are scratch. */
double pshev_locate(const double *work, int64_t n, double t_old, double h, const double *k,
                    double *g, double *y, int64_t index, int64_t frozen, int64_t op, double a,
                    double b)
{
    dp_step s = {work, k, g, y, t_old, h, n, index};
    return illinois(dp_crossing_at, &s, frozen, op, a, b);
}

/* One evaluation of each model function, for checks against the Python ones. */
int64_t pshev_eval_rhs(double t, const double *x, const double *k, double *dx)
{
    return pshev_rhs(t, x, k, dx);
}

int64_t pshev_eval_crossings(double t, const double *x, const double *k, double *g)
{
    return pshev_crossings(t, x, k, g);
}
