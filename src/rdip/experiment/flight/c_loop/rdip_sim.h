/* rdip_sim.h: what rdip_controller.c reads of its tables in the simulator's build (RDIP_SIM,
 * double): the phase table type, its lookups and the matrix-vector products, all at run time
 * (rdip_loop.c). The constants come before it, in the rdip_tables.h that
 * rdip.experiment.flight.compiled writes from the Python supervisor's. */
#ifndef RDIP_SIM_H
#define RDIP_SIM_H

#include <stdint.h>

/* A transition's adaptive tables (rdip.feedback.adaptive.AdaptiveTables), n = the phase's
 * rows: G (n, g_rows, n_dir) row-major, here always all RDIP_NX rows (g_row unused), K_c
 * (n, n_dir), L_c (n, n_dir, 3); bound: the radius c is projected into after each update
 * (0: none). */
typedef struct {
    int32_t n_dir, g_rows;
    const int32_t *g_row;
    const double *G, *K_c, *L_c;
    double bound;
} rdip_adaptive_t;

typedef struct {
    int32_t kind;       /* RDIP_HOLD or RDIP_TRANSITION */
    int32_t transition; /* catalogue number; 0 for a hold */
    int32_t ep;
    int32_t start, n;   /* tour steps [start, start + n) */
    int32_t rows;       /* table rows: n, or 1 for a hold (row min(j, rows - 1)) */
    double u_max, theta_max;
    const double (*x_ref)[RDIP_NX];
    const double *u_ref;
    const double (*K)[RDIP_NX];
    const double (*Ad)[RDIP_NX][RDIP_NX];
    const double (*Bd)[RDIP_NX];
    const double (*L)[RDIP_NE][3];
    const rdip_adaptive_t *adaptive; /* NULL: not adaptive (every hold) */
    int32_t has_friction;  /* 1: a hold that estimates and compensates joint 2's Coulomb
                              friction with ... */
    double friction[3];    /* ... these terms (rdip.feedback.friction.hold_friction_terms) */
} rdip_phase_t;

const rdip_phase_t *rdip_phase_table(int i);
int rdip_phase_at(int32_t k, int32_t *j);

/* y (rows) = A (rows x cols, row-major) x and a . b (n), as numpy computes A @ x and a @ b. */
void rdip_sim_gemv(int rows, int cols, const double *A, const double *x, double *y);
double rdip_sim_dot(int n, const double *a, const double *b);

#endif /* RDIP_SIM_H */
