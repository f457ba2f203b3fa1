/* pshev: the hybrid event loop in C, compiled once and linked into each model's library.
 *
 * pshev_hybrid_run integrates a hybrid model from event to event with the DOPRI5 loop of
 * dopri5.c and handles its events here: time events (sample clocks, relations linear in
 * time) and state events, with the event iteration of compiler/runtime/hybrid.py
 * (time_event, settle, consistent, one_pass, quiet, refresh, clocks_done) statement for
 * statement, on the model's generated event code (compiler/codegen/emit_c_events.py). It
 * returns to Python (cevents.py) for stiffness, a step or event budget, a failure, and an
 * event that needs more than the common path (a when-branch with assert or terminate, an
 * event iteration longer than MAX_PASSES, a singular system, a value that is not finite):
 * a time event is then undone here (BAIL), a state event never started (CROSSED), and
 * Python handles it from the same state.
 *
 * L (int64): the layout, see cbackend.EventLoop.layout for the order.
 * S (double, in/out): 0 t, 1 h, 2 stop, 3 j (next output point), 4 time events handled,
 * 5 accepted steps, 6 rejected steps, 7 rhs calls, 8 failure time, 9 events before this call
 * (state and time), 10 the most events (events.MAX_EVENTS), 11 state events handled,
 * 12 the output interval and 13 the stop time of the Zeno test (events.zeno_limit).
 *
 * State events follow Integration.step_part and Events.locate: the relations that changed
 * at the step end, or at the first INTERIOR point of the step where any did; each located
 * by pshev_locate (dopri5.c); those within SIMULTANEOUS of the first are one event at the
 * latest of their roots; then the event iteration (settle) there. A crossing that would
 * trip the Zeno test or the event limit, a failed search, or an event iteration Python must
 * take, hands the step back untouched (CROSSED): Python then does the same from there.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

int64_t pshev_integrate(double t, double *x, int64_t n, double t_bound, const double *k,
                        double rtol, const double *atol, double h, double hmax,
                        const double *times, int64_t ntimes, int64_t j, double *out,
                        const int64_t *frozen, int64_t nfrozen, const int64_t *watch,
                        int64_t nwatch, const int64_t *ops, double eps, int64_t max_steps,
                        int64_t stiff_check, double *work, double *info, int64_t ninfo);
double pshev_locate(const double *work, int64_t n, double t_old, double h, const double *k,
                    double *g, double *y, int64_t index, int64_t frozen, int64_t op, double a,
                    double b);
int64_t pshev_crossings(double t, const double *restrict x, const double *restrict k,
                        double *restrict g);
int64_t pshev_ev_bind(const double *restrict d, const double *restrict P, double *restrict B,
                      double *restrict K);
int64_t pshev_ev_conditions(double t, const double *restrict x, const double *restrict d,
                            const double *restrict B, const double *restrict P,
                            double *restrict out);
int64_t pshev_ev_discrete(double t, const double *restrict x, const double *restrict d,
                          const double *restrict B, const double *restrict P,
                          const double *restrict fire, double *restrict n, int64_t nd,
                          int64_t *restrict ri, double *restrict rv, int64_t *restrict mi,
                          int64_t *restrict counts);
int64_t pshev_ev_capture(double t, const double *restrict x, const double *restrict d,
                         const double *restrict B, const double *restrict P,
                         double *restrict out);
int64_t pshev_ev_outputs(double t, const double *restrict x, const double *restrict d,
                         const double *restrict B, const double *restrict P,
                         double *restrict out);
int64_t pshev_ev_time_events(const double *restrict d, const double *restrict B,
                             const double *restrict P, double *restrict out);

enum { NREL, NBOUND, NDISC, NPRE, NCAPT, NCLAUSE, NCOND, NCLOCK, NCLOCKSLOTS, ACYCLIC, NOUT,
       NB, NK, NREINIT, NACTION, HEADER };
#define ZENO_WINDOW 10
#define ZENO_KEEP (ZENO_WINDOW + 2)
#define ZENO_RATIO 0.97
#define ZENO_AGREE 0.05
#define CHATTER 1e-9 /* events.CHATTER: crossings this close (relative) are a sliding mode */
#define SIMULTANEOUS 1e-10
#define EVENTS_PER_CALL 1000 /* then back to Python (its progress bar), which calls again */
#define MAX_PASSES 8 /* passes of one event iteration step, and steps, before Python takes it */
#define DONE 0
#define BAIL 4
#define OUTPUT_FAILED (-4)

typedef struct {
    int64_t n, nd, nrel, nbound, ndisc, npre, ncapt, nclause, ncond, nclock, acyclic, nout;
    int64_t nb, nk, nreinit, naction;
    const int64_t *rel_slot, *rel_op, *rel_time, *bound, *disc, *pre_p, *pre_v, *capt;
    const int64_t *branches, *clock_first, *clock_slots, *sensitive, *is_relation, *pre_reader;
    const double *P, *clock_start, *clock_interval;
    double *d, *B, *K, *cond_pre, *cond, *bound_values;
    int64_t *clock_k;
    /* scratch */
    double *g, *g2, *fire, *nv, *cond2, *tmp, *rv, *acc_v;
    int64_t *ri, *mi, *acc_i, *changes, *due;
    int64_t nacc;
    int time_event; /* relations linear in time take their value from just after t */
    double *zt;     /* Zeno history: per (relation, new truth) the last ZENO_KEEP crossing times */
    int64_t *zc;    /* ... and how many there are */
    double *dbl_;   /* the scratch run_open allocated */
    int64_t *ints_;
} Run;

static int rel_truth(double v, int64_t op)
{
    if (op == 0) return v < 0.0;
    if (op == 1) return v <= 0.0;
    if (op == 2) return v > 0.0;
    return v >= 0.0;
}

static int all_finite_(const double *v, int64_t n)
{
    for (int64_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* a rebind: B and K from d (0: failed, Python reports it) */
static int bind(Run *r)
{
    if (pshev_ev_bind(r->d, r->P, r->B, r->K) != 0) return 0;
    for (int64_t i = 0; i < r->nbound; i++) r->bound_values[i] = r->d[r->bound[i]];
    return all_finite_(r->B, r->nb);
}

static int refresh(Run *r)
{
    for (int64_t i = 0; i < r->nbound; i++)
        if (r->d[r->bound[i]] != r->bound_values[i]) return bind(r);
    return 1;
}

/* the relation values at a time event (time relations from just after t); 0 on failure */
static int evaluate(Run *r, double t, const double *x, double *values)
{
    if (pshev_crossings(t, x, r->K, r->g) != 0) return 0;
    if (!r->time_event) {
        for (int64_t k = 0; k < r->nrel; k++) values[k] = rel_truth(r->g[k], r->rel_op[k]);
        return 1;
    }
    double later = t + 1e-13 * fmax(1.0, fabs(t));
    if (pshev_crossings(later, x, r->K, r->g2) != 0) return 0;
    for (int64_t k = 0; k < r->nrel; k++)
        values[k] = rel_truth(r->rel_time[k] ? r->g2[k] : r->g[k], r->rel_op[k]);
    return 1;
}

static void add_reinit(Run *r, int64_t state, double value)
{
    for (int64_t a = 0; a < r->nacc; a++)
        if (r->acc_i[a] == state) {
            r->acc_v[a] = value;
            return;
        }
    r->acc_i[r->nacc] = state;
    r->acc_v[r->nacc] = value;
    r->nacc++;
}

/* one pass: relations, firing branches, discrete equations. Returns the number of changed
 * slots (in r->changes), or -1 when Python must take the event. */
static int64_t one_pass(Run *r, double t, const double *x)
{
    int64_t nch = 0;
    if (r->nrel) {
        if (!evaluate(r, t, x, r->tmp)) return -1;
        for (int64_t k = 0; k < r->nrel; k++) {
            int64_t s = r->rel_slot[k];
            if ((r->d[s] != 0.0) != (r->tmp[k] != 0.0)) {
                r->d[s] = r->tmp[k] != 0.0 ? 1.0 : 0.0;
                r->changes[nch++] = s;
            }
        }
    }
    if (pshev_ev_conditions(t, x, r->d, r->B, r->P, r->cond) != 0) return -1;
    for (int64_t c = 0, b0 = 0; c < r->nclause; c++) {
        double f = -1.0;
        for (int64_t b = b0; b < b0 + r->branches[c]; b++)
            if (r->cond[b] != 0.0 && r->cond_pre[b] == 0.0) {
                f = (double)(b - b0);
                break;
            }
        r->fire[c] = f;
        b0 += r->branches[c];
    }
    int64_t counts[2] = {0, 0};
    if (pshev_ev_discrete(t, x, r->d, r->B, r->P, r->fire, r->nv, r->nd, r->ri, r->rv, r->mi,
                          counts) != 0)
        return -1;
    if (counts[1] > 0) return -1; /* assert or terminate in a when-branch: Python's */
    for (int64_t a = 0; a < counts[0]; a++) {
        if (!isfinite(r->rv[a])) return -1;
        add_reinit(r, r->ri[a], r->rv[a]);
    }
    int64_t moved = 0;
    for (int64_t i = 0; i < r->ndisc; i++) {
        int64_t s = r->disc[i];
        if (r->nv[s] != r->d[s]) {
            if (!isfinite(r->nv[s])) return -1;
            r->d[s] = r->nv[s];
            r->changes[nch++] = s;
            moved++;
        }
    }
    if ((nch > 0) && !refresh(r)) return -1;
    return nch;
}

/* after a pass of an acyclic iteration: no relation and no when-condition changed */
static int quiet(Run *r, double t, const double *x)
{
    if (r->nrel) {
        if (!evaluate(r, t, x, r->tmp)) return -1;
        for (int64_t k = 0; k < r->nrel; k++)
            if ((r->d[r->rel_slot[k]] != 0.0) != (r->tmp[k] != 0.0)) return 0;
    }
    if (pshev_ev_conditions(t, x, r->d, r->B, r->P, r->cond2) != 0) return -1;
    for (int64_t b = 0; b < r->ncond; b++)
        if ((r->cond2[b] != 0.0) != (r->cond[b] != 0.0)) return 0;
    return 1;
}

/* step 2 of the event iteration (hybrid.py consistent); 0: Python takes the event */
static int consistent(Run *r, double t, const double *x)
{
    for (int it = 0; it < MAX_PASSES; it++) {
        int64_t nch = one_pass(r, t, x);
        if (nch < 0) return 0;
        if (nch == 0) return 1;
        if (r->acyclic) {
            int sensitive = 0;
            for (int64_t c = 0; c < nch && !sensitive; c++) {
                int64_t s = r->changes[c];
                sensitive = !r->is_relation[s] && r->sensitive[s];
            }
            if (!sensitive) return 1;
            int q = quiet(r, t, x);
            if (q < 0) return 0;
            if (q) return 1;
        }
    }
    return 0;
}

/* the event iteration at a time event (hybrid.py settle); 0: Python takes the event */
static int settle(Run *r, double t, double *x)
{
    double *d = r->d;
    for (int64_t i = 0; i < r->npre; i++) d[r->pre_p[i]] = d[r->pre_v[i]];
    if (r->ncapt) {
        if (pshev_ev_capture(t, x, d, r->B, r->P, r->tmp) != 0) return 0;
        for (int64_t i = 0; i < r->ncapt; i++) d[r->capt[i]] = r->tmp[i];
    }
    for (int step = 0; step < MAX_PASSES; step++) {
        r->nacc = 0;
        if (!consistent(r, t, x)) return 0;
        for (int64_t a = 0; a < r->nacc; a++) x[r->acc_i[a]] = r->acc_v[a];
        int moved_reader = 0;
        for (int64_t i = 0; i < r->npre; i++) {
            int64_t p = r->pre_p[i], v = r->pre_v[i];
            if (d[p] != d[v]) moved_reader |= (int)r->pre_reader[p];
            d[p] = d[v];
        }
        memcpy(r->cond_pre, r->cond, sizeof(double) * (size_t)r->ncond);
        if (!refresh(r)) return 0;
        if (r->nacc == 0 && !moved_reader) return 1;
    }
    return 0;
}


/* events.zeno_limit over the times of one (relation, truth) with `next` appended: 1 when the
 * crossings accumulate before `stop` (Python raises the error), else 0 */
static int zeno_trips(const double *kept, int64_t count, double next, double interval,
                      double stop)
{
    double times[ZENO_KEEP], d[ZENO_KEEP - 1], q[ZENO_KEEP - 2];
    int64_t m = 0;
    for (int64_t i = (count + 1 > ZENO_KEEP ? count + 1 - ZENO_KEEP : 0); i < count; i++)
        times[m++] = kept[i];
    times[m++] = next;
    if (m < ZENO_KEEP) return 0;
    double dmin = INFINITY, qmax = -INFINITY;
    for (int64_t i = 0; i + 1 < m; i++) {
        d[i] = times[i + 1] - times[i];
        dmin = fmin(dmin, d[i]);
    }
    int64_t nd = m - 1;
    int fast = 1; /* chattering: every interval below the resolution (events.chattering) */
    for (int64_t i = 0; i < nd; i++)
        if (!(d[i] >= 0 && d[i] < CHATTER * fmax(1.0, fabs(next)))) fast = 0;
    if (fast) return 1;
    if (!(0 < d[nd - 1] && d[nd - 1] < interval) || dmin <= 0) return 0;
    for (int64_t i = 0; i + 1 < nd; i++) {
        q[i] = d[i + 1] / d[i];
        qmax = fmax(qmax, q[i]);
    }
    int64_t nq = nd - 1, half = nq / 2;
    if (qmax >= ZENO_RATIO) return 0;
    double s1 = 0.0, s2 = 0.0;
    for (int64_t i = 0; i < half; i++) s1 += q[i];
    for (int64_t i = half; i < nq; i++) s2 += q[i];
    double q1 = s1 / (double)half, q2 = s2 / (double)(nq - half);
    double first = times[half + 1] + d[half] * q1 / (1 - q1);
    double last = times[m - 1] + d[nd - 1] * q2 / (1 - q2);
    if (fabs(first - last) > ZENO_AGREE * (last - times[0])) return 0;
    return last < stop;
}

static void zeno_add(Run *r, int64_t index, double t)
{
    double *kept = r->zt + index * ZENO_KEEP;
    int64_t c = r->zc[index];
    if (c == ZENO_KEEP) {
        memmove(kept, kept + 1, sizeof(double) * (ZENO_KEEP - 1));
        c--;
    }
    kept[c] = t;
    r->zc[index] = c + 1;
}

/* the state relations (watch) whose truth at (t, y) differs from the frozen one beyond eps */
static int64_t changed_at(Run *r, double t, const double *y, const int64_t *watch,
                          int64_t nwatch, double eps, int64_t *ks)
{
    int64_t m = 0;
    if (pshev_crossings(t, y, r->K, r->g) != 0) return -1;
    for (int64_t w = 0; w < nwatch; w++) {
        int64_t k = watch[w];
        double v = r->g[k];
        if (rel_truth(v, r->rel_op[k]) != (r->d[r->rel_slot[k]] != 0.0) && fabs(v) > eps)
            ks[m++] = k;
    }
    return m;
}

static void dense_y(const double *work, int64_t n, double t_old, double h, double t, double *y)
{
    double theta = (t - t_old) / h, theta1 = 1.0 - theta;
    for (int64_t i = 0; i < n; i++) {
        const double *w = work + i;
        y[i] = w[0] + theta * (w[n] + theta1 * (w[2 * n] + theta * (w[3 * n] + theta1 * w[4 * n])));
    }
}

static double clock_time(const Run *r, int64_t i)
{
    return r->clock_start[i] + (double)r->clock_k[i] * r->clock_interval[i];
}

/* the state an event may change, kept to undo it when Python must take the event */
static void snapshot(const Run *r, const double *x, double *save)
{
    double *sd = save, *sx = save + r->nd, *scp = sx + r->n, *sc = scp + r->ncond;
    int64_t *sk = (int64_t *)(sc + r->ncond);
    memcpy(sd, r->d, sizeof(double) * (size_t)r->nd);
    memcpy(sx, x, sizeof(double) * (size_t)r->n);
    memcpy(scp, r->cond_pre, sizeof(double) * (size_t)r->ncond);
    memcpy(sc, r->cond, sizeof(double) * (size_t)r->ncond);
    memcpy(sk, r->clock_k, sizeof(int64_t) * (size_t)r->nclock);
}

static void restore(Run *r, double *x, const double *save)
{
    const double *sd = save, *sx = save + r->nd, *scp = sx + r->n, *sc = scp + r->ncond;
    const int64_t *sk = (const int64_t *)(sc + r->ncond);
    memcpy(r->d, sd, sizeof(double) * (size_t)r->nd);
    memcpy(x, sx, sizeof(double) * (size_t)r->n);
    memcpy(r->cond_pre, scp, sizeof(double) * (size_t)r->ncond);
    memcpy(r->cond, sc, sizeof(double) * (size_t)r->ncond);
    memcpy(r->clock_k, sk, sizeof(int64_t) * (size_t)r->nclock);
    bind(r);
}

/* Hybrid.time_event: clocks_due, settle, clocks_done; undone when Python must take it */
static int time_event(Run *r, double t, double *x, double *save)
{
    snapshot(r, x, save);
    for (int64_t i = 0; i < r->nclock; i++) {
        double start = r->clock_start[i], interval = r->clock_interval[i];
        r->due[i] = 0;
        if (clock_time(r, i) < t) {
            double k = ceil((t - start) / interval - 1e-9);
            r->clock_k[i] = k > 0.0 ? (int64_t)k : 0;
        }
        if (fabs(clock_time(r, i) - t) <= 1e-12 * fmax(1.0, fabs(t))) {
            r->due[i] = 1;
            for (int64_t s = r->clock_first[i]; s < r->clock_first[i + 1]; s++)
                r->d[r->clock_slots[s]] = 1.0;
        }
    }
    r->time_event = 1;
    int ok = settle(r, t, x);
    int any_due = 0;
    for (int64_t i = 0; ok && i < r->nclock; i++) {
        if (!r->due[i]) continue;
        any_due = 1;
        for (int64_t s = r->clock_first[i]; s < r->clock_first[i + 1]; s++)
            r->d[r->clock_slots[s]] = 0.0;
        r->clock_k[i] += 1;
    }
    if (ok && any_due) {
        for (int64_t i = 0; i < r->npre; i++) r->d[r->pre_p[i]] = r->d[r->pre_v[i]];
        ok = pshev_ev_conditions(t, x, r->d, r->B, r->P, r->cond_pre) == 0 && refresh(r);
    }
    if (ok) return 1;
    restore(r, x, save);
    return 0;
}

static int output_row(Run *r, double t, const double *x, double *values, int64_t ntimes,
                      int64_t j);

typedef struct {
    double *work, *states, *values, *save, *S, *y;
    const double *times;
    const int64_t *watch;
    int64_t n, ntimes, nwatch, upto, j;
    int64_t *ks, *ks2;
    double *roots, eps;
} Step;

/* the output points of the last step up to time `until` (upto at most), on its dense output */
static int dense_outputs(Run *r, Step *s, double t_old, double h, double until)
{
    while (s->j < s->upto && s->times[s->j] <= until) {
        double *row = s->states + s->j * s->n;
        dense_y(s->work, s->n, t_old, h, s->times[s->j], row);
        if (!output_row(r, s->times[s->j], row, s->values, s->ntimes, s->j)) return 0;
        s->j++;
    }
    return 1;
}

/* after a step in which a state relation changed (x: its end at t): 1 an event handled at
 * *te (x: the state after it), 2 no crossing after all, 0 Python takes the step, -1 the
 * outputs failed at output point s->j */
static int state_event(Run *r, Step *s, double *x, double t_old, double t, double *te)
{
    static const double INTERIOR_[3] = {0.25, 0.5, 0.75};
    double h = t - t_old, b = t;
    int64_t m = changed_at(r, t, x, s->watch, s->nwatch, s->eps, s->ks);
    if (m < 0) return 0;
    int64_t *ks = s->ks;
    if (s->nwatch && t > t_old) {
        for (int f = 0; f < 3; f++) {
            double tm = t_old + INTERIOR_[f] * (t - t_old);
            dense_y(s->work, s->n, t_old, h, tm, s->y);
            int64_t mi = changed_at(r, tm, s->y, s->watch, s->nwatch, s->eps, s->ks2);
            if (mi < 0) return 0;
            if (mi > 0) {
                m = mi, ks = s->ks2, b = tm;
                break;
            }
        }
    }
    if (m == 0) return dense_outputs(r, s, t_old, h, t) ? 2 : -1;
    double first = INFINITY;
    for (int64_t i = 0; i < m; i++) {
        int64_t k = ks[i];
        s->roots[i] = pshev_locate(s->work, s->n, t_old, h, r->K, r->g, s->y, k,
                                   r->d[r->rel_slot[k]] != 0.0, r->rel_op[k], t_old, b);
        if (s->roots[i] != s->roots[i]) return 0;
        first = fmin(first, s->roots[i]);
    }
    double window = first + SIMULTANEOUS * fmax(1.0, fabs(first)), best = -INFINITY;
    for (int64_t i = 0; i < m; i++)
        if (s->roots[i] <= window) best = fmax(best, s->roots[i]);
    if (s->S[9] + s->S[4] + s->S[11] + 1 > s->S[10]) return 0;
    for (int64_t i = 0; i < m; i++) {
        int64_t k = ks[i], index = 2 * k + (r->d[r->rel_slot[k]] == 0.0);
        if (s->roots[i] <= window &&
            zeno_trips(r->zt + index * ZENO_KEEP, r->zc[index], best, s->S[12], s->S[13]))
            return 0;
    }
    int64_t j0 = s->j;
    if (!dense_outputs(r, s, t_old, h, best)) return -1;
    dense_y(s->work, s->n, t_old, h, best, s->y);
    snapshot(r, s->y, s->save);
    r->time_event = 0;
    if (!settle(r, best, s->y)) {
        restore(r, s->y, s->save);
        s->j = j0;
        return 0;
    }
    for (int64_t i = 0; i < m; i++) {
        int64_t k = ks[i], index = 2 * k + (s->save[r->rel_slot[k]] == 0.0);
        if (s->roots[i] <= window) zeno_add(r, index, best);
    }
    s->S[11] += 1.0;
    memcpy(x, s->y, sizeof(double) * (size_t)s->n);
    if (s->j > 0 && s->times[s->j - 1] == best) {
        if (!output_row(r, best, x, s->values, s->ntimes, s->j - 1)) {
            s->j--;
            return -1;
        }
    } else if (s->j < s->ntimes && s->times[s->j] == best) {
        if (!output_row(r, best, x, s->values, s->ntimes, s->j)) return -1;
        s->j++;
    }
    *te = best;
    return 1;
}

static double next_time_event(Run *r, double t)
{
    double best = INFINITY;
    if (r->nrel && pshev_ev_time_events(r->d, r->B, r->P, r->tmp) == 0) {
        for (int64_t k = 0; k < r->nrel; k++) {
            double T = r->tmp[k];
            if (T == T && T > t && T < best) best = T;
        }
    }
    for (int64_t i = 0; i < r->nclock; i++) best = fmin(best, clock_time(r, i));
    return best;
}

/* the outputs at output point j (column-major values: ntimes rows) */
static int output_row(Run *r, double t, const double *x, double *values, int64_t ntimes,
                      int64_t j)
{
    if (pshev_ev_outputs(t, x, r->d, r->B, r->P, r->tmp) != 0) return 0;
    for (int64_t c = 0; c < r->nout; c++) values[j + c * ntimes] = r->tmp[c];
    for (int64_t i = 0; i < r->ndisc; i++)
        values[j + (r->nout + i) * ntimes] = r->d[r->disc[i]];
    return 1;
}

static int64_t lower_bound(const double *times, int64_t ntimes, double t)
{
    int64_t lo = 0, hi = ntimes;
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (times[mid] < t) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

/* the Run (and the Step's scratch) over the layout L and the caller's arrays; its scratch
 * is allocated here (0: out of memory), freed by run_close */
static int run_open(Run *r, Step *step, const int64_t *L, int64_t n, int64_t nd,
                    const double *P, double *B, double *K, double *cond_pre, double *cond,
                    double *bound_values, const double *clock_start,
                    const double *clock_interval, int64_t *clock_k, double *zt, int64_t *zc,
                    double *d)
{
    r->n = n, r->nd = nd, r->nrel = L[NREL], r->nbound = L[NBOUND], r->ndisc = L[NDISC];
    r->npre = L[NPRE], r->ncapt = L[NCAPT], r->nclause = L[NCLAUSE], r->ncond = L[NCOND];
    r->nclock = L[NCLOCK], r->acyclic = L[ACYCLIC], r->nout = L[NOUT], r->nb = L[NB];
    r->nk = L[NK], r->nreinit = L[NREINIT], r->naction = L[NACTION];
    const int64_t *p = L + HEADER;
    r->rel_slot = p, p += r->nrel;
    r->rel_op = p, p += r->nrel;
    r->rel_time = p, p += r->nrel;
    r->bound = p, p += r->nbound;
    r->disc = p, p += r->ndisc;
    r->pre_p = p, p += r->npre;
    r->pre_v = p, p += r->npre;
    r->capt = p, p += r->ncapt;
    r->branches = p, p += r->nclause;
    r->clock_first = p, p += r->nclock + 1;
    r->clock_slots = p, p += L[NCLOCKSLOTS];
    r->sensitive = p, p += nd;
    r->is_relation = p, p += nd;
    r->pre_reader = p;
    r->P = P, r->clock_start = clock_start, r->clock_interval = clock_interval;
    r->d = d, r->B = B, r->K = K, r->cond_pre = cond_pre, r->cond = cond;
    r->bound_values = bound_values, r->clock_k = clock_k, r->zt = zt, r->zc = zc;
    r->time_event = 0;
    int64_t nscratch = 2 * (r->nrel + 1) + r->nclause + 1 + nd + 2 * (r->ncond + 1) +
                       (r->nout + r->ncapt + r->nrel + 1) + 2 * (r->nreinit + 1);
    int64_t nsave = nd + n + 2 * (r->ncond + 1) + r->nclock + 1;
    nscratch += n + 1 + r->nrel + 1;
    double *dbl = malloc(sizeof(double) * (size_t)(nscratch + nsave));
    int64_t *ints = malloc(sizeof(int64_t) * (size_t)(2 * (r->nreinit + 1) + r->naction + 1 +
                                                        r->nrel + r->ndisc + 1 + r->nclock + 1 +
                                                        2 * (r->nrel + 1)));
    r->dbl_ = dbl, r->ints_ = ints;
    if (!dbl || !ints) {
        free(dbl);
        free(ints);
        return 0;
    }
    double *q = dbl;
    r->g = q, q += r->nrel + 1;
    r->g2 = q, q += r->nrel + 1;
    r->fire = q, q += r->nclause + 1;
    r->nv = q, q += nd;
    r->cond2 = q, q += r->ncond + 1;
    r->tmp = q, q += r->nout + r->ncapt + r->nrel + 1;
    r->rv = q, q += r->nreinit + 1;
    r->acc_v = q, q += r->nreinit + 1;
    q += r->ncond + 1;
    step->y = q, q += n + 1;
    step->roots = q, q += r->nrel + 1;
    step->save = q;
    int64_t *w = ints;
    r->ri = w, w += r->nreinit + 1;
    r->acc_i = w, w += r->nreinit + 1;
    r->mi = w, w += r->naction + 1;
    r->changes = w, w += r->nrel + r->ndisc + 1;
    r->due = w, w += r->nclock + 1;
    step->ks = w, w += r->nrel + 1;
    step->ks2 = w;
    return 1;
}

static void run_close(Run *r)
{
    free(r->dbl_);
    free(r->ints_);
    r->dbl_ = NULL, r->ints_ = NULL;
}

int64_t pshev_hybrid_run(const int64_t *L, double *x, int64_t n, double *d, int64_t nd,
                         const double *P, double *B, double *K, double *cond_pre,
                         double *cond, double *bound_values, const double *clock_start,
                         const double *clock_interval, int64_t *clock_k, const double *times,
                         int64_t ntimes, double *states, double *values, double rtol,
                         const double *atol, double hmax, double eps, int64_t max_steps,
                         int64_t stiff_check, double *work, double *info, int64_t *frozen,
                         int64_t nfrozen, const int64_t *watch, int64_t nwatch,
                         const int64_t *ops, double *zt, int64_t *zc, double *S)
{
    Run r;
    Step step;
    if (!run_open(&r, &step, L, n, nd, P, B, K, cond_pre, cond, bound_values, clock_start,
                  clock_interval, clock_k, zt, zc, d)) {
        S[8] = S[0];
        return -3;
    }
    double *save = step.save;
    step.work = work, step.states = states, step.values = values;
    step.S = S, step.times = times, step.watch = watch, step.n = n, step.ntimes = ntimes;
    step.nwatch = nwatch, step.eps = eps;

    double t = S[0], h = S[1], stop = S[2];
    int64_t j = (int64_t)S[3], status = DONE, events = 0;
    if (!bind(&r)) {
        status = BAIL;
        goto out;
    }
    while (t < stop) {
        double te = next_time_event(&r, t);
        if (fabs(te - stop) <= 1e-12 * fmax(1.0, fabs(stop))) te = stop;
        double t_end = fmin(stop, te);
        int64_t upto = t_end == te ? lower_bound(times, ntimes, t_end) : ntimes;
        for (int64_t k = 0; k < r.nrel; k++) frozen[k] = d[r.rel_slot[k]] != 0.0;
        int64_t j0 = j;
        int64_t st = pshev_integrate(t, x, n, t_end, K, rtol, atol, h, hmax, times, upto, j,
                                     states, frozen, nfrozen, watch, nwatch, ops, eps,
                                     max_steps, stiff_check, work, info, 11);
        t = info[0], h = info[1], j = (int64_t)info[3];
        S[5] += info[4], S[6] += info[5], S[7] += info[6];
        for (int64_t jj = j0; jj < j; jj++)
            if (!output_row(&r, times[jj], states + jj * n, values, ntimes, jj)) {
                S[8] = times[jj];
                j = jj;
                status = OUTPUT_FAILED;
                goto out;
            }
        if (st == 1) { /* a relation changed in the last step */
            double te_state = t;
            step.upto = upto, step.j = j;
            int se = state_event(&r, &step, x, info[2], t, &te_state);
            j = step.j;
            if (se < 0) {
                S[8] = times[j];
                status = OUTPUT_FAILED;
                goto out;
            }
            if (se == 0) {
                status = st;
                goto out;
            }
            t = te_state;
            if (se == 1 && ++events >= EVENTS_PER_CALL) {
                status = 2;
                goto out;
            }
            continue;
        }
        if (st != DONE) {
            status = st;
            goto out;
        }
        if (t_end < te) break; /* the stop time, no event there */
        if (!time_event(&r, t, x, save)) {
            status = BAIL;
            goto out;
        }
        S[4] += 1.0;
        if (j < ntimes && times[j] == t) {
            if (!output_row(&r, t, x, values, ntimes, j)) {
                S[8] = t;
                status = OUTPUT_FAILED;
                goto out;
            }
            j++;
        }
        if (++events >= EVENTS_PER_CALL) {
            status = 2;
            goto out;
        }
    }
out:
    S[0] = t, S[1] = h, S[3] = (double)j;
    run_close(&r);
    return status;
}
