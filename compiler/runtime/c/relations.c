/* pshev: the relation checks shared by the C integration loops (dopri5.c, cvode.c).
 *
 * Not compiled on its own: the builders put this text in front of each loop's source
 * (cbackend.loop_source), so both loops and the FMU's single C file carry one copy.
 * op: 0 <, 1 <=, 2 >, 3 >= against 0; frozen[i] the relation's value at the last event;
 * a relation counts as changed only where its crossing function is beyond eps. */
#include <math.h>
#include <stdint.h>

static int truth(double v, int64_t op)
{
    if (op == 0) return v < 0.0;
    if (op == 1) return v <= 0.0;
    if (op == 2) return v > 0.0;
    return v >= 0.0;
}

static int relation_changed(const double *g, const int64_t *frozen, const int64_t *watch,
                            int64_t nwatch, const int64_t *ops, double eps)
{
    for (int64_t w = 0; w < nwatch; w++) {
        int64_t i = watch[w];
        double v = g[i];
        if ((truth(v, ops[i]) ? 1 : 0) != frozen[i] && fabs(v) > eps) return 1;
    }
    return 0;
}

/* The value of one crossing function at t on a step's interpolant (nonzero: it failed). */
typedef int (*crossing_at)(void *ctx, double t, double *value);

/* The earliest time in (a, b] at which a relation (g op 0, g from `at`) leaves its frozen
 * truth: Illinois false position down to 1e-12 relative, as compiler/runtime/events.py does
 * in Python. NaN if `at` failed. The search of both loops (dopri5.c, cvode.c). */
static double illinois(crossing_at at, void *ctx, int64_t frozen, int64_t op, double a,
                       double b)
{
    double ga, gb;
    if (at(ctx, a, &ga) != 0 || at(ctx, b, &gb) != 0) return NAN;
    int side = 0;
    double tol = 1e-12 * fmax(1.0, fabs(b));
    for (int it = 0; it < 200; it++) {
        if (b - a <= tol) break;
        double m = gb != ga ? b - gb * (b - a) / (gb - ga) : 0.5 * (a + b);
        if (!(a < m && m < b)) m = 0.5 * (a + b);
        double gm;
        if (at(ctx, m, &gm) != 0) return NAN;
        if (truth(gm, op) == (frozen != 0)) {
            a = m, ga = gm;
            if (side == -1) gb *= 0.5;
            side = -1;
        } else {
            b = m, gb = gm;
            if (side == 1) ga *= 0.5;
            side = 1;
        }
    }
    return b;
}
