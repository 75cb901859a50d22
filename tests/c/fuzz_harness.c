/*
 * Fuzz harness for a generated synth package (tests/test_c_safety.py builds and runs it).
 *
 * It calls every agent's filter, control and step entry point and the network evaluation
 * with random and adversarial inputs from a seeded PRNG (NaN, +-Inf, huge, -0.0,
 * denormals, |zeta| exactly 1, just inside and outside the funnel) and checks the
 * contract of the generated header after every call:
 *   - the status is one of the four codes;
 *   - no output (and no advanced state) is NaN or Inf;
 *   - a non-finite input gives NONFINITE_INPUT, and only a non-finite input does;
 *   - |zeta| >= 1 gives PERFORMANCE_VIOLATED; |zeta| < 1 never does;
 *   - on any non-OK status u, ubar, chi_dot, theta_hat_dot, e, alpha, nu are 0 and
 *     step leaves the state bit for bit unchanged.
 * The first violation is printed with its inputs and the harness exits 1. At the end it
 * prints one line per entry point: "count <entry> <ok> <perf> <nonfinite_in> <nonfinite_out>".
 *
 * The package is described by harness_config.h, written by the test: H_* macros and the
 * table h_agents[] (see tests/test_c_safety.py).
 *
 * usage: fuzz_harness SEED ITERATIONS
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness_config.h"

#define H_NSTATUS 4
#ifndef H_LATER_FUNNELS
#define H_LATER_FUNNELS 0       /* every step has its own funnel (the low-complexity law) */
#endif
#ifndef H_HAS_FUNNEL
#define H_HAS_FUNNEL 1          /* the law's first error is the funnel transform (PPC) */
#endif
#ifndef H_FUZZ_FILTER_DIAG
#define H_FUZZ_FILTER_DIAG 1    /* also put NaN/Inf into filter->zbar and filter->zeta_filter */
#endif
#ifndef H_STEP_OVERFLOW_IS_OUTPUT
#define H_STEP_OVERFLOW_IS_OUTPUT 1 /* an RK4 stage that overflows is NONFINITE_OUTPUT */
#endif
#ifndef H_STEP_INPUTS_FIRST
#define H_STEP_INPUTS_FIRST 1   /* step reports NONFINITE_INPUT before any other status */
#endif

static uint64_t h_rng = 88172645463325252ULL;
static long h_counts[4][H_NSTATUS];     /* filter, control, step, network */
static const char *const h_entry_names[4] = {"filter", "control", "step", "network"};
static char h_case[160];

static uint64_t h_next(void)
{
    h_rng ^= h_rng << 13;
    h_rng ^= h_rng >> 7;
    h_rng ^= h_rng << 17;
    return h_rng;
}

static double h_unif(void)
{
    return (double)(h_next() >> 11) * (1.0 / 9007199254740992.0);
}

static double h_normal(void)
{
    double u1 = h_unif(), u2 = h_unif();
    if (u1 < 1e-300) u1 = 1e-300;
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

static int h_chance(double p)
{
    return h_unif() < p;
}

/* The adversarial values, in the package's precision. */
static real h_adversarial(void)
{
    switch (h_next() % 11) {
    case 0: return (real)NAN;
    case 1: return (real)INFINITY;
    case 2: return -(real)INFINITY;
    case 3: return H_HUGE;
    case 4: return -H_HUGE;
    case 5: return (real)-0.0;
    case 6: return H_DENORMAL;
    case 7: return -H_DENORMAL;
    case 8: return (real)1e-30;
    case 9: return (real)1e6;
    default: return (real)0.0;
    }
}

static int h_finite(real v)
{
    return isfinite(v) != 0;
}

static int h_all_finite(const real *v, int len)
{
    int k;
    for (k = 0; k < len; ++k) {
        if (!h_finite(v[k])) return 0;
    }
    return 1;
}

static int h_all_zero(const real *v, int len)
{
    int k;
    for (k = 0; k < len; ++k) {
        if (v[k] != (real)0.0) return 0;
    }
    return 1;
}

static void h_print(const char *what, const real *v, int len)
{
    int k;
    fprintf(stderr, "  %s =", what);
    for (k = 0; k < len; ++k) fprintf(stderr, " %.17g", (double)v[k]);
    fprintf(stderr, "\n");
}

static void h_fail(const char *agent, const char *entry, const char *why, int status)
{
    fprintf(stderr, "FAIL %s %s: %s (status %d, case %s)\n", agent, entry, why, status, h_case);
}

static double h_beta(double t)
{
    return (H_BETA_P0 - H_BETA_PINF) * exp(-H_IOTA * t) + H_BETA_PINF;
}

/* ---------------------------------------------------------------------------- inputs */

typedef struct {
    real t;
    real dt;
    real x[H_N];
    state_t state;
    filter_out_t filter;
    real y_nbr[H_Y_NBR_MAX + 1];
    int nonfinite;      /* some input read by the entry point is not finite */
    int zeta_class;     /* -1 unknown, 0 |zeta| < 1, 1 |zeta| >= 1 (control) */
} h_inputs;

static real h_value(double typical, double p_adv)
{
    return h_chance(p_adv) ? h_adversarial() : (real)typical;
}

/* A random point; ``p_adv`` is the chance of each value being adversarial. */
static void h_random_inputs(const h_agent *a, h_inputs *in, double p_adv)
{
    int k;
    double beta, zeta;
    memset(in, 0, sizeof *in);
    /* Early times too, where the funnels are wide and most filter points lie inside. */
    in->t = h_value(h_unif() * (h_chance(0.5) ? 1.0 : 8.0), p_adv);
    in->dt = h_value(h_unif() * 0.01, p_adv);
    for (k = 0; k < H_N; ++k) {
        in->state.yhat[k] = h_value(0.5 * h_normal(), p_adv);
        in->x[k] = h_value(0.5 * h_normal(), p_adv);
    }
    /* Put x_1 inside, on, or outside the funnel around yhat. */
    beta = h_beta((double)in->t);
    zeta = h_chance(0.8) ? (2.0 * h_unif() - 1.0) * 0.95 : (2.0 * h_unif() - 1.0) * 3.0;
    if (h_finite(in->x[0]) && h_chance(0.9)) {
        in->x[0] = (real)((double)in->state.yhat[0] + zeta * beta);
    }
    for (k = 0; k < H_D_MAX; ++k) {
        in->state.theta_hat[k] = k < a->d ? h_value(h_normal(), p_adv) : (real)0.0;
    }
    H_CHI(in->state) = h_value(h_normal(), p_adv);
    for (k = 0; k < H_NW; ++k) {           /* the law's own states (command filters), where it has them */
        H_W(in->state)[k] = h_value(h_normal(), p_adv);
    }
    in->filter.nu = h_value(h_normal(), p_adv);
    /* zbar and zeta_filter of the filter result are copied into the control result */
    in->filter.zbar = H_FUZZ_FILTER_DIAG ? h_value(0.1 * h_normal(), p_adv) : (real)0.0;
    in->filter.zeta_filter = H_FUZZ_FILTER_DIAG ? h_value(0.1 * h_normal(), p_adv) : (real)0.0;
    if (a->pinned && h_chance(0.5)) {      /* near the leader: inside the filter funnel */
        int j = (int)(h_next() % H_LEADER_K);
        in->t = h_value(h_leader_t[j], p_adv);
        for (k = 0; k < H_N; ++k) {
            in->state.yhat[k] = h_value(h_leader[j][k] + 0.05 * h_normal(), p_adv);
        }
    }
    for (k = 0; k < a->y_nbr_len; ++k) {   /* neighbours near the own filter states */
        in->y_nbr[k] = h_value((double)in->state.yhat[k % H_N] * (h_finite(in->state.yhat[k % H_N]) ? 1.0 : 0.0)
                               + 0.1 * h_normal(), p_adv);
    }
    in->zeta_class = -1;
}

/* The control funnel class as the harness sees it, where it is unambiguous. */
static void h_classify(h_inputs *in)
{
    double num, beta, z;
    in->zeta_class = -1;
    if (!(h_finite(in->t) && h_finite(in->x[0]) && h_finite(in->state.yhat[0]))) return;
    num = (double)in->x[0] - (double)in->state.yhat[0];
    beta = h_beta((double)in->t);
    if (!(isfinite(num) && isfinite(beta) && beta > 0)) return;
    z = fabs(num / beta);
    if (z < 1.0 - 1e-4) in->zeta_class = 0;
    else if (z > 1.0 + 1e-4 && z < 1e30) in->zeta_class = 1;
}

static int h_inputs_finite_control(const h_agent *a, const h_inputs *in)
{
    return h_finite(in->t) && h_all_finite(in->x, H_N) && h_all_finite(in->state.yhat, H_N)
        && h_all_finite(in->state.theta_hat, a->d) && h_finite(H_CHI(in->state))
        && h_all_finite(H_W(in->state), H_NW) && h_finite(in->filter.nu);
}

static int h_inputs_finite_filter(const h_agent *a, const h_inputs *in)
{
    return h_finite(in->t) && h_all_finite(in->state.yhat, H_N)
        && h_all_finite(in->y_nbr, a->y_nbr_len);
}

static void h_dump(const h_agent *a, const h_inputs *in)
{
    h_print("t", &in->t, 1);
    h_print("dt", &in->dt, 1);
    h_print("x", in->x, H_N);
    h_print("yhat", in->state.yhat, H_N);
    h_print("theta_hat", in->state.theta_hat, a->d);
    h_print("chi", &H_CHI(in->state), 1);
    h_print("w", H_W(in->state), H_NW);
    h_print("filter.nu/zbar/zeta_filter", &in->filter.nu, 1);
    h_print("filter.zbar", &in->filter.zbar, 1);
    h_print("filter.zeta_filter", &in->filter.zeta_filter, 1);
    h_print("y_nbr", in->y_nbr, a->y_nbr_len);
}

/* ---------------------------------------------------------------------------- checks */

static int h_status_valid(int s)
{
    return s == H_OK || s == H_PERF || s == H_NFI || s == H_NFO;
}

static int h_check_filter_out(const h_agent *a, const h_inputs *in, int s, const filter_out_t *o)
{
    const char *why = NULL;
    int finite_in = h_inputs_finite_filter(a, in);
    if (!h_status_valid(s)) why = "unknown status";
    else if (!(h_finite(o->nu) && h_finite(o->zbar) && h_finite(o->zeta_filter)))
        why = "non-finite output";
    else if (!finite_in && s != H_NFI) why = "non-finite input not reported as NONFINITE_INPUT";
    else if (finite_in && s == H_NFI) why = "finite input reported as NONFINITE_INPUT";
    else if (s != H_OK && o->nu != (real)0.0) why = "nu != 0 on a non-OK status";
    else if (s == H_OK && !(fabs((double)o->zeta_filter) < 1.0)) why = "OK with |zeta_filter| >= 1";
    else if (s == H_PERF && o->zeta_filter != (real)0.0 && fabs((double)o->zeta_filter) < 1.0)
        why = "PERFORMANCE_VIOLATED with |zeta_filter| < 1";
    if (why) {
        h_fail(a->name, "filter", why, s);
        h_dump(a, in);
        h_print("out nu, zbar, zeta_filter", &o->nu, 1);
        h_print("out zbar", &o->zbar, 1);
        h_print("out zeta_filter", &o->zeta_filter, 1);
        return 0;
    }
    return 1;
}

static int h_control_out_finite(const control_out_t *o)
{
    return h_finite(o->u) && h_finite(o->ubar) && h_finite(H_CHI_DOT(*o))
        && h_all_finite(o->theta_hat_dot, H_D_MAX) && h_all_finite(o->e, H_N)
        && h_all_finite(o->alpha, H_ALPHA_LEN) && h_finite(o->zbar) && h_finite(o->zeta_filter)
        && h_finite(o->zeta_track) && h_all_finite(H_W_DOT(*o), H_NW);
}

static int h_control_out_zero(const control_out_t *o)
{
    return o->u == (real)0.0 && o->ubar == (real)0.0 && H_CHI_DOT(*o) == (real)0.0
        && h_all_zero(o->theta_hat_dot, H_D_MAX) && h_all_zero(o->e, H_N)
        && h_all_zero(o->alpha, H_ALPHA_LEN) && h_all_zero(H_W_DOT(*o), H_NW);
}

static void h_dump_control_out(const control_out_t *o)
{
    h_print("out u", &o->u, 1);
    h_print("out ubar", &o->ubar, 1);
    h_print("out chi_dot", &H_CHI_DOT(*o), 1);
    h_print("out theta_hat_dot", o->theta_hat_dot, H_D_MAX);
    h_print("out e", o->e, H_N);
    h_print("out alpha", o->alpha, H_ALPHA_LEN);
    h_print("out zbar", &o->zbar, 1);
    h_print("out zeta_filter", &o->zeta_filter, 1);
    h_print("out zeta_track", &o->zeta_track, 1);
}

/* Checks shared by control and step: the control result and its status. */
static const char *h_control_problem(const h_agent *a, int finite_in, const h_inputs *in, int s,
                                     const control_out_t *o)
{
    if (!h_status_valid(s)) return "unknown status";
    if (!h_control_out_finite(o)) return "non-finite output";
    if (!finite_in && s != H_NFI) return "non-finite input not reported as NONFINITE_INPUT";
    if (finite_in && s == H_NFI) return "finite input reported as NONFINITE_INPUT";
    if (s != H_OK && !h_control_out_zero(o)) return "u/ubar/chi_dot/theta_hat_dot/e/alpha != 0 on a non-OK status";
    if (s == H_OK && !(fabs((double)o->zeta_track) < 1.0)) return "OK with |zeta_track| >= 1";
    if (finite_in && in->zeta_class == 0 && s == H_PERF) return "PERFORMANCE_VIOLATED with |zeta| < 1";
    if (finite_in && in->zeta_class == 1 && s != H_PERF) return "|zeta| >= 1 not reported as PERFORMANCE_VIOLATED";
    if (a->limited && !(fabs((double)o->u) <= (double)a->u_max)) return "|u| > u_max";
    if (!h_finite(H_U_COMMAND(*o))) return "non-finite u_command";
    if (s != H_OK && H_U_COMMAND(*o) != 0) return "u_command != 0 on a non-OK status";
    /* u is the command, clipped to the agent's limit where it has one */
    if (s == H_OK && !(a->limited && !(fabs((double)H_U_COMMAND(*o)) <= (double)a->u_max))
        && o->u != H_U_COMMAND(*o)) return "u != u_command within the limit";
    if (s == H_OK && a->limited && fabs((double)H_U_COMMAND(*o)) > (double)a->u_max
        && fabs((double)o->u) != (double)a->u_max) return "a command past the limit not saturated to it";
    return NULL;
}

static int h_check_control(const h_agent *a, const h_inputs *in, int s, const control_out_t *o)
{
    const char *why = h_control_problem(a, h_inputs_finite_control(a, in), in, s, o);
    /* A non-finite filter->zbar or zeta_filter (copied into the result) may be refused as
     * NONFINITE_INPUT or replaced; either way nothing non-finite may come out. */
    if (why && s == H_NFI && h_inputs_finite_control(a, in)
        && !(h_finite(in->filter.zbar) && h_finite(in->filter.zeta_filter))
        && h_control_out_finite(o) && h_control_out_zero(o)) why = NULL;
    if (why) {
        h_fail(a->name, "control", why, s);
        h_dump(a, in);
        h_dump_control_out(o);
        return 0;
    }
    return 1;
}

static int h_check_step(const h_agent *a, const h_inputs *in, int s, const state_t *after,
                        const control_out_t *o)
{
    int finite_in = h_finite(in->t) && h_finite(in->dt) && h_all_finite(in->x, H_N)
        && h_all_finite(in->state.yhat, H_N) && h_all_finite(in->state.theta_hat, a->d)
        && h_finite(H_CHI(in->state)) && h_all_finite(H_W(in->state), H_NW)
        && h_all_finite(in->y_nbr, a->y_nbr_len);
    /* step evaluates its own filter first, whose status may come first: only "outside the
     * tracking funnel is never OK" carries over from the control point. */
    h_inputs loose = *in;
    const char *why;
    loose.zeta_class = -1;
    why = h_control_problem(a, finite_in, &loose, s, o);
    if (!H_STEP_INPUTS_FIRST && why && !finite_in && s != H_NFI && s != H_OK) why = NULL;
    if (!H_STEP_OVERFLOW_IS_OUTPUT && why && finite_in && s == H_NFI) why = NULL;
    if (!why && in->zeta_class == 1 && s == H_OK) why = "OK step with |zeta_track| >= 1";
    if (!why && s != H_OK && memcmp(after, &in->state, sizeof *after) != 0)
        why = "state changed on a non-OK status";
    if (!why && s == H_OK && !(h_all_finite(after->yhat, H_N)
                               && h_all_finite(after->theta_hat, H_D_MAX) && h_finite(H_CHI(*after))
                               && h_all_finite(H_W(*after), H_NW)))
        why = "non-finite state after an OK step";
    if (why) {
        h_fail(a->name, "step", why, s);
        h_dump(a, in);
        h_dump_control_out(o);
        h_print("state.yhat after", after->yhat, H_N);
        return 0;
    }
    return 1;
}

/* ---------------------------------------------------------------------------- cases */

/* Kinds of control points: 0 random, 1 random with adversarial values, 2 zeta exactly +-1,
 * 3 just inside, 4 huge finite values, 5 outside the funnel. */
static void h_control_case(const h_agent *a, h_inputs *in, int kind)
{
    real edge = (real)H_BETA_PINF;      /* beta(1000) = pinf exactly: exp(-1000) = 0 */
    real sign = h_chance(0.5) ? (real)1.0 : (real)-1.0;
    int k;
    h_random_inputs(a, in, kind == 1 ? 0.2 : 0.0);
    switch (kind) {
    case 2:
        in->t = (real)1000.0;
        in->state.yhat[0] = (real)0.0;
        in->x[0] = sign * edge;
        snprintf(h_case, sizeof h_case, "zeta exactly %+d", (int)sign);
        break;
    case 3:
        in->t = (real)1000.0;
        in->state.yhat[0] = (real)0.0;
        in->x[0] = sign * H_NEXTAFTER(edge, (real)0.0);
        snprintf(h_case, sizeof h_case, "zeta just inside (%+d)", (int)sign);
        break;
    case 4:
        for (k = 0; k < H_N; ++k) {
            if (h_chance(0.5)) in->x[k] = h_chance(0.5) ? H_HUGE : -H_HUGE;
            if (h_chance(0.5)) in->state.yhat[k] = h_chance(0.5) ? H_HUGE : -H_HUGE;
        }
        if (h_chance(0.5)) H_CHI(in->state) = h_chance(0.5) ? (real)30.0 : H_HUGE;
        for (k = 0; k < H_NW; ++k) {
            if (h_chance(0.3)) H_W(in->state)[k] = h_chance(0.5) ? H_HUGE : -H_HUGE;
        }
        if (h_chance(0.5)) in->filter.nu = -H_HUGE;
        if (h_chance(0.3)) in->t = h_chance(0.5) ? H_HUGE : -H_HUGE;
        snprintf(h_case, sizeof h_case, "huge finite values");
        break;
    case 5:
        in->x[0] = (real)((double)in->state.yhat[0]
                          + (double)sign * (1.0 + 1e-3 + 10.0 * h_unif()) * h_beta((double)in->t));
        snprintf(h_case, sizeof h_case, "outside the funnel");
        break;
    default:
        snprintf(h_case, sizeof h_case, kind == 1 ? "random with adversarial values" : "random");
        break;
    }
    h_classify(in);
    if (kind == 2) in->zeta_class = 1;
    if (kind == 3) in->zeta_class = 0;
    if (!H_HAS_FUNNEL) in->zeta_class = 0;  /* e_1 = x_1 - yhat: no tracking funnel, never PERF */
    /* low-complexity: inside the first funnel a later one may still be left (PERF is right) */
    if (H_LATER_FUNNELS && in->zeta_class == 0) in->zeta_class = -1;
}

static int h_fuzz_agent(const h_agent *a, long iterations)
{
    long it;
    for (it = 0; it < iterations; ++it) {
        h_inputs in;
        filter_out_t fo;
        control_out_t co;
        state_t st;
        int s, kind = (int)(h_next() % 6);
        const real *y_nbr;

        /* filter: random, adversarial, and (unpinned agents with unit in-weight) the funnel edge */
        h_random_inputs(a, &in, (it % 3 == 1) ? 0.2 : 0.0);
        snprintf(h_case, sizeof h_case, "filter random");
        if (a->unit_unpinned && kind >= 2 && kind <= 3) {
            int k;
            real v = (real)H_RHO_PINF;
            in.t = (real)1000.0;
            for (k = 0; k < H_N; ++k) in.state.yhat[k] = (real)0.0;
            for (k = 0; k < a->y_nbr_len; ++k) in.y_nbr[k] = (real)0.0;
            in.state.yhat[H_N - 1] = kind == 2 ? v : H_NEXTAFTER(v, (real)0.0);
            snprintf(h_case, sizeof h_case, "filter zeta %s", kind == 2 ? "exactly 1" : "just inside");
        }
        memset(&fo, 0xff, sizeof fo);    /* NaN bytes in the outputs: all must be written */
        y_nbr = a->y_nbr_len ? in.y_nbr : NULL;
        s = a->filter(in.t, in.state.yhat, y_nbr, &fo);
        if (!h_check_filter_out(a, &in, s, &fo)) return 0;
        if (a->unit_unpinned && kind == 2 && s != H_PERF) {
            h_fail(a->name, "filter", "zeta_filter exactly 1 not PERFORMANCE_VIOLATED", s);
            return 0;
        }
        if (a->unit_unpinned && kind == 3 && (s == H_PERF || s == H_NFI)) {
            h_fail(a->name, "filter", "zeta_filter just inside 1 reported as outside", s);
            return 0;
        }
        h_counts[0][s]++;

        /* control */
        h_control_case(a, &in, kind);
        memset(&co, 0xff, sizeof co);
        s = a->control(in.t, in.x, &in.state, &in.filter, &co);
        if (!h_check_control(a, &in, s, &co)) return 0;
        h_counts[1][s]++;

        /* step: the same point, with a sample period and the neighbours' states */
        st = in.state;
        memset(&co, 0xff, sizeof co);
        s = a->step(in.t, in.dt, in.x, y_nbr, &st, &co);
        if (!h_check_step(a, &in, s, &st, &co)) return 0;
        h_counts[2][s]++;
    }
    return 1;
}

static int h_fuzz_network(long iterations)
{
    long it;
    for (it = 0; it < iterations; ++it) {
        real x[H_N_AGENTS * H_N];
        state_t states[H_N_AGENTS];
        filter_out_t fo[H_N_AGENTS];
        control_out_t co[H_N_AGENTS];
        status_t status[H_N_AGENTS];
        int i, s, first = H_OK, any_nonfinite = 0;
        for (i = 0; i < H_N_AGENTS; ++i) {
            h_inputs in;
            h_random_inputs(&h_agents[i], &in, (it % 2) ? 0.05 : 0.0);
            memcpy(x + i * H_N, in.x, sizeof in.x);
            states[i] = in.state;
            if (!(h_all_finite(in.x, H_N) && h_all_finite(in.state.yhat, H_N)
                  && h_all_finite(in.state.theta_hat, h_agents[i].d)
                  && h_finite(H_CHI(in.state)) && h_all_finite(H_W(in.state), H_NW))) any_nonfinite = 1;
        }
        snprintf(h_case, sizeof h_case, "network random");
        memset(fo, 0xff, sizeof fo);
        memset(co, 0xff, sizeof co);
        s = H_NETWORK((real)(h_unif() * 8.0), x, states, fo, co, status);
        for (i = 0; i < H_N_AGENTS; ++i) {
            const char *why = NULL;
            if (!h_status_valid(status[i])) why = "unknown status";
            else if (!(h_finite(fo[i].nu) && h_finite(fo[i].zbar) && h_finite(fo[i].zeta_filter)
                       && h_control_out_finite(&co[i]))) why = "non-finite output";
            else if (status[i] != H_OK && !(h_control_out_zero(&co[i]))) why = "u != 0 on non-OK";
            if (why) {
                h_fail(h_agents[i].name, "network", why, status[i]);
                return 0;
            }
            if (first == H_OK && status[i] != H_OK) first = status[i];
        }
        if (s != first) {
            h_fail("network", "network", "return value is not the first non-OK status", s);
            return 0;
        }
        if (!any_nonfinite && s == H_NFI) {
            h_fail("network", "network", "finite inputs reported as NONFINITE_INPUT", s);
            return 0;
        }
        h_counts[3][s]++;
    }
    return 1;
}

int main(int argc, char **argv)
{
    long iterations;
    int i, e;
    if (argc != 3) {
        fprintf(stderr, "usage: %s SEED ITERATIONS\n", argv[0]);
        return 2;
    }
    h_rng ^= (uint64_t)strtoull(argv[1], NULL, 10) * 0x9E3779B97F4A7C15ULL;
    if (h_rng == 0) h_rng = 1;
    iterations = atol(argv[2]);
    for (i = 0; i < H_N_AGENTS; ++i) {
        if (!h_fuzz_agent(&h_agents[i], iterations)) return 1;
    }
    if (!h_fuzz_network(iterations)) return 1;
    for (e = 0; e < 4; ++e) {
        printf("count %s %ld %ld %ld %ld\n", h_entry_names[e], h_counts[e][0], h_counts[e][1],
               h_counts[e][2], h_counts[e][3]);
    }
    return 0;
}
