/* rdip_sim.h: what the simulator's build (RDIP_SIM, double) adds to the controller's tables: the
 * matrix-vector products rdip_controller.c calls (rdip_loop.c computes them as numpy does) and
 * the types of the hooks into numpy's OpenBLAS. The constants and the table types come before
 * it, in the rdip_tables.h that rdip.experiment.flight.compiled writes from their one
 * description (rdip.export.c_interface); the tables themselves come at run time (rdip_loop.h). */
#ifndef RDIP_SIM_H
#define RDIP_SIM_H

/* CasADi's integer (plant_step.c is generated with casadi_int = long long). */
typedef long long casadi_int;

/* numpy's OpenBLAS (cblas, 64-bit integers), or NULL: then the order its kernels use. */
typedef double (*ddot_fn)(casadi_int n, const double *x, casadi_int incx, const double *y,
                          casadi_int incy);
typedef void (*dgemv_fn)(int order, int trans, casadi_int m, casadi_int n, double alpha,
                         const double *a, casadi_int lda, const double *x, casadi_int incx,
                         double beta, double *y, casadi_int incy);

/* y (rows) = A (rows x cols, row-major) x and a . b (n), as numpy computes A @ x and a @ b. */
void rdip_sim_gemv(int rows, int cols, const double *A, const double *x, double *y);
double rdip_sim_dot(int n, const double *a, const double *b);

#endif /* RDIP_SIM_H */
