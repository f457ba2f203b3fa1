/* pshev: SUNDIALS CVODE (BDF, Newton, dense LU) driven from C with a model's C functions.
 *
 * Built once per cache folder and linked against the SUNDIALS libraries that the
 * scikit-sundae wheel bundles (it ships no headers: the few declarations below are those of
 * SUNDIALS 7's cvode.h, cvode_ls.h, nvector_serial.h, sunmatrix_dense.h and
 * sunlinsol_dense.h, with sunindextype int and sunrealtype double as the wheel's
 * c_config.pxi says). The model's rhs and crossings come in as function pointers (the
 * model library's pshev_eval_rhs and pshev_eval_crossings).
 *
 * pshev_cv_run has the contract of pshev_integrate (dopri5.c): steps until t_bound, a
 * relation change (at a step's end or at its INTERIOR points, on CVODE's own interpolant),
 * a step budget or a failure, and fills the output points it passes with CVodeGetDky.
 * info: 0 t, 1 next step size, 2 t_old, 3 j, 4 steps, 5 rejected, 6 rhs calls (with those
 * of the difference-quotient Jacobian), 7 failure code, 8 failure time, 9 Jacobians,
 * 10 LU factorizations (the last three counted over the handle's life).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct _SUNContext *SUNContext;
typedef struct _generic_N_Vector *N_Vector;
typedef struct _generic_SUNMatrix *SUNMatrix;
typedef struct _generic_SUNLinearSolver *SUNLinearSolver;
typedef int (*CVRhsFn)(double t, N_Vector y, N_Vector ydot, void *user_data);

int SUNContext_Create(int comm, SUNContext *ctx);
int SUNContext_Free(SUNContext *ctx);
int SUNContext_ClearErrHandlers(SUNContext ctx);
N_Vector N_VNew_Serial(int length, SUNContext ctx);
double *N_VGetArrayPointer(N_Vector v);
void N_VDestroy(N_Vector v);
SUNMatrix SUNDenseMatrix(int m, int n, SUNContext ctx);
void SUNMatDestroy(SUNMatrix A);
SUNLinearSolver SUNLinSol_Dense(N_Vector y, SUNMatrix A, SUNContext ctx);
int SUNLinSolFree(SUNLinearSolver LS);
void *CVodeCreate(int lmm, SUNContext ctx);
int CVodeInit(void *mem, CVRhsFn f, double t0, N_Vector y0);
int CVodeReInit(void *mem, double t0, N_Vector y0);
int CVodeSVtolerances(void *mem, double rtol, N_Vector atol);
int CVodeSetUserData(void *mem, void *data);
int CVodeSetLinearSolver(void *mem, SUNLinearSolver LS, SUNMatrix A);
int CVodeSetMaxNumSteps(void *mem, long mxsteps);
int CVodeSetMaxStep(void *mem, double hmax);
int CVodeSetMaxHnilWarns(void *mem, int mxhnil);
int CVodeSetInitStep(void *mem, double hin);
int CVodeSetStopTime(void *mem, double tstop);
int CVode(void *mem, double tout, N_Vector yout, double *tret, int itask);
int CVodeGetDky(void *mem, double t, int k, N_Vector dky);
int CVodeGetLastStep(void *mem, double *h);
int CVodeGetCurrentStep(void *mem, double *h);
int CVodeGetNumSteps(void *mem, long *n);
int CVodeGetNumRhsEvals(void *mem, long *n);
int CVodeGetNumErrTestFails(void *mem, long *n);
int CVodeGetNumJacEvals(void *mem, long *n);
int CVodeGetNumLinRhsEvals(void *mem, long *n);
int CVodeGetNumLinSolvSetups(void *mem, long *n);
int CVodeGetNumNonlinSolvIters(void *mem, long *n);
int CVodeGetNumNonlinSolvConvFails(void *mem, long *n);
int CVodeGetLastOrder(void *mem, int *q);
void CVodeFree(void **mem);

#define CV_BDF 2
#define CV_ONE_STEP 2
#define CV_TSTOP_RETURN 1

typedef int64_t (*model_fn)(double t, const double *x, const double *k, double *out);

typedef struct {
    void *mem;
    SUNContext ctx;
    N_Vector y, tmp, atol;
    SUNMatrix A;
    SUNLinearSolver LS;
    model_fn rhs, crossings;
    const double *k;
    int n;
    int64_t code; /* a model function's failure code (a singular system) */
    double code_t;
    int nonfinite; /* the rhs gave NaN or inf since the last accepted step (at nonfinite_t) */
    double nonfinite_t;
    double *g, *yi;
    long nst, nfe, netf; /* counters at the start of the current run */
} pshev_cv;

static const double INTERIOR[3] = {0.25, 0.5, 0.75};

static int cv_rhs(double t, N_Vector y, N_Vector ydot, void *data)
{
    pshev_cv *s = (pshev_cv *)data;
    double *dx = N_VGetArrayPointer(ydot);
    int64_t code = s->rhs(t, N_VGetArrayPointer(y), s->k, dx);
    if (code != 0) {
        s->code = code;
        s->code_t = t;
        return -1; /* unrecoverable: the run fails and names the system */
    }
    for (int i = 0; i < s->n; i++)
        if (!isfinite(dx[i])) {
            s->nonfinite = 1;
            s->nonfinite_t = t;
            return 1; /* recoverable: CVODE tries a smaller step */
        }
    return 0;
}

void pshev_cv_free(void *p)
{
    pshev_cv *s = (pshev_cv *)p;
    if (!s) return;
    if (s->mem) CVodeFree(&s->mem);
    if (s->LS) SUNLinSolFree(s->LS);
    if (s->A) SUNMatDestroy(s->A);
    if (s->y) N_VDestroy(s->y);
    if (s->tmp) N_VDestroy(s->tmp);
    if (s->atol) N_VDestroy(s->atol);
    if (s->ctx) SUNContext_Free(&s->ctx);
    free(s->g);
    free(s->yi);
    free(s);
}

void *pshev_cv_new(int64_t n, int64_t nrel, model_fn rhs, model_fn crossings)
{
    if (n <= 0 || n > 2000000000) return NULL;
    pshev_cv *s = calloc(1, sizeof(pshev_cv));
    if (!s) return NULL;
    s->n = (int)n;
    s->rhs = rhs;
    s->crossings = crossings;
    s->g = calloc((size_t)(nrel > 0 ? nrel : 1), sizeof(double));
    s->yi = calloc((size_t)n, sizeof(double));
    if (!s->g || !s->yi || SUNContext_Create(0, &s->ctx) != 0) goto fail;
    SUNContext_ClearErrHandlers(s->ctx); /* failures are reported by the caller */
    s->y = N_VNew_Serial(s->n, s->ctx);
    s->tmp = N_VNew_Serial(s->n, s->ctx);
    s->atol = N_VNew_Serial(s->n, s->ctx);
    if (!s->y || !s->tmp || !s->atol) goto fail;
    memset(N_VGetArrayPointer(s->y), 0, sizeof(double) * (size_t)n);
    for (int i = 0; i < s->n; i++) N_VGetArrayPointer(s->atol)[i] = 1.0;
    s->mem = CVodeCreate(CV_BDF, s->ctx);
    if (!s->mem || CVodeInit(s->mem, cv_rhs, 0.0, s->y) != 0) goto fail;
    if (CVodeSetUserData(s->mem, s) != 0) goto fail;
    s->A = SUNDenseMatrix(s->n, s->n, s->ctx);
    s->LS = s->A ? SUNLinSol_Dense(s->y, s->A, s->ctx) : NULL;
    if (!s->LS || CVodeSetLinearSolver(s->mem, s->LS, s->A) != 0) goto fail;
    if (CVodeSetMaxNumSteps(s->mem, 100000000L) != 0) goto fail;
    if (CVodeSetMaxHnilWarns(s->mem, -1) != 0) goto fail; /* no "t + h = t" on stderr */
    return s;
fail:
    pshev_cv_free(s);
    return NULL;
}

/* Start again at (t, x): CVODE's history is dropped (order 1 again), as after an event. */
int64_t pshev_cv_reset(void *p, double t, const double *x, double rtol, const double *atol,
                       double h0, double hmax)
{
    pshev_cv *s = (pshev_cv *)p;
    memcpy(N_VGetArrayPointer(s->y), x, sizeof(double) * (size_t)s->n);
    memcpy(N_VGetArrayPointer(s->atol), atol, sizeof(double) * (size_t)s->n);
    if (CVodeReInit(s->mem, t, s->y) != 0) return -1;
    if (CVodeSVtolerances(s->mem, rtol, s->atol) != 0) return -2;
    if (CVodeSetInitStep(s->mem, h0 > 0.0 ? h0 : 0.0) != 0) return -3;
    if (CVodeSetMaxStep(s->mem, isfinite(hmax) && hmax > 0.0 ? hmax : 0.0) != 0) return -4;
    return 0;
}

/* The state at t in the last step [t - h_last, t] (CVODE's Nordsieck interpolant). */
int64_t pshev_cv_dense(void *p, double t, double *y)
{
    pshev_cv *s = (pshev_cv *)p;
    int flag = CVodeGetDky(s->mem, t, 0, s->tmp);
    if (flag != 0) return flag;
    memcpy(y, N_VGetArrayPointer(s->tmp), sizeof(double) * (size_t)s->n);
    return 0;
}

/* truth() and relation_changed(): relations.c, put in front of this text */

/* 1 if a watched relation changed at the step end or inside the step, 0 if not, -code if
 * the crossing functions failed (at *where). */
static int64_t changed(pshev_cv *s, double t_old, double t, const int64_t *frozen,
                       const int64_t *watch, int64_t nwatch, const int64_t *ops, double eps,
                       double *where)
{
    double *y = N_VGetArrayPointer(s->y);
    int64_t code = s->crossings(t, y, s->k, s->g);
    *where = t;
    if (code != 0) return -code;
    if (relation_changed(s->g, frozen, watch, nwatch, ops, eps)) return 1;
    for (int f = 0; f < 3; f++) {
        double tm = t_old + INTERIOR[f] * (t - t_old);
        if (pshev_cv_dense(s, tm, s->yi) != 0) return 0;
        *where = tm;
        code = s->crossings(tm, s->yi, s->k, s->g);
        if (code != 0) return -code;
        if (relation_changed(s->g, frozen, watch, nwatch, ops, eps)) return 1;
    }
    return 0;
}

static void counters(pshev_cv *s, long *nst, long *nfe, long *netf, long *nje, long *nlu)
{
    long lin = 0;
    CVodeGetNumSteps(s->mem, nst);
    CVodeGetNumRhsEvals(s->mem, nfe);
    CVodeGetNumLinRhsEvals(s->mem, &lin);
    *nfe += lin;
    CVodeGetNumErrTestFails(s->mem, netf);
    CVodeGetNumJacEvals(s->mem, nje);
    CVodeGetNumLinSolvSetups(s->mem, nlu);
}

static int64_t finish(pshev_cv *s, int64_t status, double t, double t_old, int64_t j,
                      long nst0, long nfe0, long netf0, double *x, double *info)
{
    long nst = 0, nfe = 0, netf = 0, nje = 0, nlu = 0;
    double h = 0.0;
    counters(s, &nst, &nfe, &netf, &nje, &nlu);
    CVodeGetCurrentStep(s->mem, &h);
    memcpy(x, N_VGetArrayPointer(s->y), sizeof(double) * (size_t)s->n);
    info[0] = t;
    info[1] = h;
    info[2] = t_old;
    info[3] = (double)j;
    info[4] = (double)(nst - nst0);
    info[5] = (double)(netf - netf0);
    info[6] = (double)(nfe - nfe0);
    info[9] = (double)nje;
    info[10] = (double)nlu;
    return status;
}

/* Counters since the last reset (CVodeReInit), for benchmarks: 0 steps, 1 rhs calls (without
 * the Jacobian's), 2 rhs calls of the difference-quotient Jacobian, 3 Jacobians, 4 LU setups,
 * 5 error-test failures, 6 Newton iterations, 7 Newton convergence failures, 8 last order. */
void pshev_cv_counters(void *p, double *out)
{
    pshev_cv *s = (pshev_cv *)p;
    long v[8] = {0};
    int q = 0;
    CVodeGetNumSteps(s->mem, &v[0]);
    CVodeGetNumRhsEvals(s->mem, &v[1]);
    CVodeGetNumLinRhsEvals(s->mem, &v[2]);
    CVodeGetNumJacEvals(s->mem, &v[3]);
    CVodeGetNumLinSolvSetups(s->mem, &v[4]);
    CVodeGetNumErrTestFails(s->mem, &v[5]);
    CVodeGetNumNonlinSolvIters(s->mem, &v[6]);
    CVodeGetNumNonlinSolvConvFails(s->mem, &v[7]);
    CVodeGetLastOrder(s->mem, &q);
    for (int i = 0; i < 8; i++) out[i] = (double)v[i];
    out[8] = (double)q;
}

/* status: 0 t_bound reached, 1 a relation changed in the last step, 2 the step budget;
 * -1 a model function failed (info[7] its code, 0 for a derivative that is not finite;
 * info[8] the time), -2 CVODE failed (info[7] its flag), -3 the step size became too small
 * (below 1e-14 relative to |t|). x: the state at info[0] on return. */
int64_t pshev_cv_run(void *p, double t, double t_bound, const double *k, const double *times,
                     int64_t ntimes, int64_t j, double *out, const int64_t *frozen,
                     int64_t nfrozen, const int64_t *watch, int64_t nwatch, const int64_t *ops,
                     double eps, int64_t max_steps, double *x, double *info)
{
    pshev_cv *s = (pshev_cv *)p;
    long nst0 = 0, nfe0 = 0, netf0 = 0, nje = 0, nlu = 0;
    int n = s->n;
    s->k = k;
    s->code = 0;
    info[7] = info[8] = 0.0;
    counters(s, &nst0, &nfe0, &netf0, &nje, &nlu);
    if (t >= t_bound) return finish(s, 0, t, t, j, nst0, nfe0, netf0, x, info);
    if (CVodeSetStopTime(s->mem, t_bound) != 0) {
        info[7] = -99.0;
        info[8] = t;
        return finish(s, -2, t, t, j, nst0, nfe0, netf0, x, info);
    }
    int check = nfrozen > 0 && nwatch > 0;
    double *y = N_VGetArrayPointer(s->y);
    for (int64_t steps = 1;; steps++) {
        double tret = t, hu = 0.0, where = t;
        s->nonfinite = 0;
        int flag = CVode(s->mem, t_bound, s->y, &tret, CV_ONE_STEP);
        if (flag < 0) {
            int own = s->code != 0 || s->nonfinite;
            info[7] = s->code != 0 ? (double)s->code : own ? 0.0 : (double)flag;
            info[8] = s->code != 0 ? s->code_t : own ? s->nonfinite_t : tret;
            return finish(s, own ? -1 : -2, tret, t, j, nst0, nfe0, netf0, x, info);
        }
        CVodeGetLastStep(s->mem, &hu);
        /* a stall: the step is below the resolution of t (t + h == t soon); relative to
         * |t| only, since near t = 0 CVODE's first steps may be far below 1e-14 s
         * (Electrical.Analog.Examples.Rectifier starts with 6e-15 s) and then grow */
        if (!(hu >= 1e-14 * fabs(tret)) && tret < t_bound) {
            int own = s->nonfinite;
            info[7] = own ? 0.0 : -3.0;
            info[8] = own ? s->nonfinite_t : tret;
            return finish(s, own ? -1 : -3, tret, t, j, nst0, nfe0, netf0, x, info);
        }
        double t_old = tret - hu;
        if (check) {
            int64_t c = changed(s, t_old, tret, frozen, watch, nwatch, ops, eps, &where);
            if (c < 0) {
                info[7] = (double)(-c);
                info[8] = where;
                return finish(s, -1, tret, t_old, j, nst0, nfe0, netf0, x, info);
            }
            if (c > 0) return finish(s, 1, tret, t_old, j, nst0, nfe0, netf0, x, info);
        }
        while (j < ntimes && times[j] <= tret) {
            if (times[j] == tret || pshev_cv_dense(s, times[j], &out[j * n]) != 0)
                memcpy(&out[j * n], y, sizeof(double) * (size_t)n);
            j++;
        }
        t = tret;
        if (flag == CV_TSTOP_RETURN || tret >= t_bound)
            return finish(s, 0, tret, t_old, j, nst0, nfe0, netf0, x, info);
        if (max_steps > 0 && steps >= max_steps)
            return finish(s, 2, tret, t_old, j, nst0, nfe0, netf0, x, info);
    }
}

/* One crossing function on CVODE's interpolant of the last step (relations.c's illinois). */
typedef struct {
    pshev_cv *s;
    int64_t index;
} cv_step;

static int cv_crossing_at(void *ctx, double t, double *value)
{
    cv_step *c = (cv_step *)ctx;
    pshev_cv *s = c->s;
    if (pshev_cv_dense(s, t, s->yi) != 0) return 1;
    if (s->crossings(t, s->yi, s->k, s->g) != 0) return 1;
    *value = s->g[c->index];
    return 0;
}

/* The earliest time in (a, b] at which relation `index` leaves its frozen truth, on the
 * last step's interpolant: relations.c's illinois, as dopri5.c's pshev_locate. NaN if the
 * crossing functions or the interpolation failed. */
double pshev_cv_locate(void *p, const double *k, int64_t index, int64_t frozen, int64_t op,
                       double a, double b)
{
    pshev_cv *s = (pshev_cv *)p;
    s->k = k;
    cv_step c = {s, index};
    return illinois(cv_crossing_at, &c, frozen, op, a, b);
}
