/*
 * Hand-written C for the n = 2 control law of agent 1 of specs/paper.yaml: the baseline that
 * benchmarks/codegen.py times the generated control function against.
 *
 * Agent 1: phi_1 = sin x1, phi_2 = x2, c_1 = c_2 = 1, Gamma = 0.5,
 * beta_2(t) = 2.37 e^-t + 0.03 (iota = 1), N(chi) = exp(chi^2) sin(pi chi / 2).
 * The law is the one of docs/paper-corrections.md (Table I with the misprints corrected), with every
 * partial of alpha_1 written out by hand:
 *
 *   zeta = (x1 - yhat)/beta,  e1 = ln((1+zeta)/(1-zeta)),  mu = 2/(beta (1-zeta^2))
 *   alpha1 = -c1 e1/mu - thhat sin x1 + zeta beta'
 *   A      = d alpha1/d zeta = -c1 beta (1 - zeta e1) + beta'
 *   d alpha1/dx1 = A/beta - thhat cos x1,  d alpha1/dyhat = -A/beta,
 *   d alpha1/dbeta = -A zeta/beta - c1 e1 (1-zeta^2)/2,  d alpha1/dbeta' = zeta,
 *   d alpha1/dthhat = -sin x1
 *   e2 = x2 - alpha1 - yhat',  omega2 = x2 - (d alpha1/dx1) sin x1,  tau2 = mu e1 sin x1 + omega2 e2
 *   known2 = (da/dx1) x2 + (da/dyhat) yhat' + (da/dbeta) beta' + (da/dbeta') beta''
 *   ubar = c2 e2 + mu e1 + thhat omega2 - known2 + sin(x1) Gamma tau2 - nu
 *   u = N(chi) ubar,  chi' = e2 ubar,  thhat' = Gamma tau2
 *
 * The contract is the generated one's: non-finite input -> NONFINITE_INPUT, |zeta| >= 1 ->
 * PERFORMANCE_VIOLATED, non-finite result -> NONFINITE_OUTPUT; on any of them every output is 0.
 * It is written to be fast: one exp(-t), one log, one division by beta and one by (1-zeta^2).
 */
#include <math.h>

#include "hand_law.h"

static void hand_zero(double *u, double *ubar, double *chi_dot, double theta_hat_dot[1],
                      double e[2], double alpha[1], double *zeta_track)
{
    *u = 0.0; *ubar = 0.0; *chi_dot = 0.0; theta_hat_dot[0] = 0.0;
    e[0] = 0.0; e[1] = 0.0; alpha[0] = 0.0; *zeta_track = 0.0;
}

int hand_control(double t, const double x[2], const double yhat[2],
                 const double theta_hat[1], double chi, double nu,
                 double *u, double *ubar, double *chi_dot, double theta_hat_dot[1],
                 double e[2], double alpha[1], double *zeta_track)
{
    const double c1 = 1.0, c2 = 1.0, gamma = 0.5;
    const double x1 = x[0], x2 = x[1], y0 = yhat[0], y1 = yhat[1], th = theta_hat[0];
    double decay, beta, beta1, beta2, ib, z, omz2, e1, mu, s1, c1x, alpha1, A, dx1, dy0, db0;
    double e2, omega2, tau2, known2, ub, nchi, cd, thd;

    if (!(isfinite(t) && isfinite(x1) && isfinite(x2) && isfinite(y0) && isfinite(y1)
          && isfinite(th) && isfinite(chi) && isfinite(nu))) {
        hand_zero(u, ubar, chi_dot, theta_hat_dot, e, alpha, zeta_track);
        return HAND_NONFINITE_INPUT;
    }
    decay = 2.37 * exp(-t);
    beta = decay + 0.03;            /* beta_2 */
    beta1 = -decay;                 /* beta_2' */
    beta2 = decay;                  /* beta_2'' */
    ib = 1.0 / beta;
    z = (x1 - y0) * ib;
    if (!(fabs(z) < 1.0)) {
        hand_zero(u, ubar, chi_dot, theta_hat_dot, e, alpha, zeta_track);
        return HAND_PERFORMANCE_VIOLATED;
    }
    omz2 = 1.0 - z * z;
    e1 = log((1.0 + z) / (1.0 - z));
    mu = 2.0 * ib / omz2;
    s1 = sin(x1);
    c1x = cos(x1);

    alpha1 = -c1 * e1 * beta * omz2 * 0.5 - th * s1 + z * beta1;
    A = -c1 * beta * (1.0 - z * e1) + beta1;
    dx1 = A * ib - th * c1x;
    dy0 = -A * ib;
    db0 = dy0 * z - c1 * e1 * omz2 * 0.5;

    e2 = x2 - alpha1 - y1;
    omega2 = x2 - dx1 * s1;
    tau2 = mu * e1 * s1 + omega2 * e2;
    known2 = dx1 * x2 + dy0 * y1 + db0 * beta1 + z * beta2;
    thd = gamma * tau2;
    ub = c2 * e2 + mu * e1 + th * omega2 - known2 + s1 * thd - nu;
    nchi = exp(chi * chi) * sin(1.5707963267948966 * chi);
    cd = e2 * ub;

    *u = nchi * ub;
    *ubar = ub;
    *chi_dot = cd;
    theta_hat_dot[0] = thd;
    e[0] = e1;
    e[1] = e2;
    alpha[0] = alpha1;
    *zeta_track = z;
    if (!(isfinite(*u) && isfinite(ub) && isfinite(cd) && isfinite(thd) && isfinite(e2)
          && isfinite(alpha1))) {
        hand_zero(u, ubar, chi_dot, theta_hat_dot, e, alpha, zeta_track);
        return HAND_NONFINITE_OUTPUT;
    }
    return HAND_OK;
}
