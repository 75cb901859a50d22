/* The hand-written n = 2 law of agent 1 of specs/paper.yaml (see hand_law.c). */
#ifndef HAND_LAW_H
#define HAND_LAW_H

#define HAND_OK 0
#define HAND_PERFORMANCE_VIOLATED 1
#define HAND_NONFINITE_INPUT 2
#define HAND_NONFINITE_OUTPUT 3

int hand_control(double t, const double x[2], const double yhat[2],
                 const double theta_hat[1], double chi, double nu,
                 double *u, double *ubar, double *chi_dot, double theta_hat_dot[1],
                 double e[2], double alpha[1], double *zeta_track);

#endif
