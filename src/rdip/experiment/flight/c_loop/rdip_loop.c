/* rdip_loop.c: the closed loop of rdip.experiment.flight.loop.run_experiment in one native call:
 * per 1 kHz step the encoders (zero offsets and noise drawn beforehand, then quantisation), the
 * controller (rdip_controller.c, RDIP_SIM), the loop's delay ring buffer and drive cut-off, the
 * actuator gain and saturation, the plant step (CasADi's generated C of
 * rdip.rig.simulated._step_function, plant_step.c) and the pushes, logged into the caller's
 * arrays. rdip.experiment.flight.compiled drives it. */
#include <math.h>
#include <stddef.h>
#include <time.h>

#include "rdip_loop.h"

int plant_step(const double **arg, double **res, casadi_int *iw, double *w, int mem);

static _Thread_local const rdip_loop_t *cur; /* the run's tables (one run per thread) */

const rdip_phase_t *rdip_phase_table(int i)
{
    return i >= 0 && i < cur->n_phases ? &cur->phases[i] : 0;
}

int rdip_phase_at(int32_t k, int32_t *j) /* Schedule.at: clamped, the last phase at or before k */
{
    int lo = 0, hi = cur->n_phases - 1;
    k = k >= cur->n_steps ? cur->n_steps - 1 : (k < 0 ? 0 : k);
    while (lo < hi) {
        int mid = (lo + hi + 1) / 2;
        if (cur->phases[mid].start <= k) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    *j = k - cur->phases[lo].start;
    return lo;
}

/* numpy calls cblas_dgemv(ColMajor, Trans, cols, rows, 1, A, cols, x, 1, 0, y, 1) for a
 * C-contiguous A @ x, and cblas_ddot for a @ b. Without the library: what OpenBLAS 0.3's
 * Haswell / SkylakeX dgemv_t computes (measured against numpy for cols 1 .. 24): the columns
 * in blocks of 4, then a tail of cols % 4; rows in groups of 4 (4 lanes, fma), then a pair
 * (2 lanes, multiply and add), then a single row (4 lanes, multiply and add); the 4 lanes
 * summed (p0 + p2) + (p1 + p3). The tail: fma(a0, x0, y) (1 column), y + fma(a0, x0, a1 x1)
 * (2), y + fma(a2, x2, fma(a0, x0, a1 x1)) (3). ddot: s = fma(a_i, b_i, s) for n < 16. */
static double gemv_row(const double *a, const double *x, int cols, int group)
{
    int b, l, m3 = cols % 4, m1 = cols - m3;
    double y = 0.0, p[4] = {0.0, 0.0, 0.0, 0.0};
    const double *at = a + m1, *xt = x + m1;
    for (b = 0; b < m1; b += 4) {
        if (group == 4) { /* dgemv_kernel_4x4: one ymm per row, vfmadd231pd */
            for (l = 0; l < 4; ++l) {
                p[l] = fma(a[b + l], x[b + l], p[l]);
            }
        } else if (group == 2) { /* dgemv_kernel_4x2: 2 lanes, mulpd + addpd */
            p[0] = p[0] + a[b] * x[b];
            p[1] = p[1] + a[b + 1] * x[b + 1];
            p[0] = p[0] + a[b + 2] * x[b + 2];
            p[1] = p[1] + a[b + 3] * x[b + 3];
        } else { /* dgemv_kernel_4x1: 4 lanes, multiply and add */
            for (l = 0; l < 4; ++l) {
                p[l] = p[l] + a[b + l] * x[b + l];
            }
        }
    }
    if (m1) {
        y = 0.0 + (group == 2 ? p[0] + p[1] : (p[0] + p[2]) + (p[1] + p[3]));
    }
    if (m3 == 1) {
        y = fma(at[0], xt[0], y);
    } else if (m3 == 2) {
        y = y + fma(at[0], xt[0], at[1] * xt[1]);
    } else if (m3 == 3) {
        y = y + fma(at[2], xt[2], fma(at[0], xt[0], at[1] * xt[1]));
    }
    return y;
}

void rdip_sim_gemv(int rows, int cols, const double *A, const double *x, double *y)
{
    int i, n4 = rows - rows % 4;
    if (cur->dgemv) {
        cur->dgemv(102, 112, cols, rows, 1.0, A, cols, x, 1, 0.0, y, 1);
        return;
    }
    for (i = 0; i < rows; ++i) {
        int group = i < n4 ? 4 : ((rows & 2) && i < n4 + 2 ? 2 : 1);
        y[i] = gemv_row(A + (ptrdiff_t)i * cols, x, cols, group);
    }
}

double rdip_sim_dot(int n, const double *a, const double *b)
{
    double s = 0.0;
    int i;
    if (cur->ddot) {
        return cur->ddot(n, a, 1, b, 1);
    }
    for (i = 0; i < n; ++i) {
        s = fma(a[i], b[i], s);
    }
    return s;
}

/* The run's tables current, c at step 0 with the run's settings. */
static void start(const rdip_loop_t *L, rdip_ctrl_t *c)
{
    cur = L;
    rdip_ctrl_init(c);
    c->delay_steps = L->delay_steps;
    c->encoder_checks = L->encoder_checks;
    c->theta_margin = L->theta_margin;
    c->neighbourhood = L->neighbourhood;
    c->encoder_gate = L->encoder_gate;
    c->brake_tau = L->brake_tau;
    c->rest_rate = L->rest_rate;
    c->latency_max = L->latency_max;
    c->latency_offset = L->latency_offset;
}

/* The pushes of sample k on the state (SimulatedRig's apply_pushes); ip: the next push. */
static int32_t push(rdip_loop_t *L, int32_t k, int32_t ip)
{
    for (; ip < L->n_push && L->push_step[ip] <= k; ++ip) {
        if (L->push_step[ip] == k) {
            L->z[L->push_index[ip]] = L->z[L->push_index[ip]] + L->push_dv[ip];
        }
    }
    return ip;
}

/* Fly steps 0 .. n_steps - 1 from c (rdip_ctrl_init'ed here); the fault record stays in c. */
int rdip_loop_run(rdip_loop_t *L, rdip_ctrl_t *c)
{
    int32_t k, i, ip;
    int mode;
    double z_next[8], u_cmd;
    const double *arg[4];
    double *res[1];
    start(L, c);
    arg[0] = L->z;
    arg[1] = &u_cmd;
    arg[2] = L->p;
    arg[3] = &L->tau;
    res[0] = z_next;
    ip = push(L, 0, 0);
    for (k = 0; k < L->n_steps; ++k) {
        double *y = L->y + 3 * (ptrdiff_t)k, u, applied;
        for (i = 0; i < 3; ++i) { /* read_encoders: offsets, noise, then quantisation */
            y[i] = L->offset ? L->z[i] + L->offset[i] : L->z[i];
            if (L->noise) {
                y[i] = y[i] + L->noise[3 * (ptrdiff_t)k + i];
            }
            if (L->quantise) {
                y[i] = nearbyint(y[i] / L->res[i]) * L->res[i]; /* np.round: half to even */
            }
        }
        for (i = 0; i < RDIP_NX; ++i) {
            L->x_true[RDIP_NX * (ptrdiff_t)k + i] = L->z[i];
        }
        L->u_actual[k] = L->z[RDIP_NX];
        u = rdip_ctrl_step(c, k, y, &mode);
        for (i = 0; i < RDIP_NX; ++i) {
            L->x_est[RDIP_NX * (ptrdiff_t)k + i] = c->x_est[i];
            L->x_ref[RDIP_NX * (ptrdiff_t)k + i] = c->x_ref[i];
        }
        L->u[k] = u;
        L->mode[k] = (int8_t)mode;
        if (L->loop_delay) { /* the ring buffer: the command of step k - loop_delay */
            applied = L->ring[k % L->loop_delay];
            L->ring[k % L->loop_delay] = u;
        } else {
            applied = u;
        }
        if (!c->drive_enabled) {
            applied = 0.0; /* the drive is off */
        }
        /* SimulatedRig.step: gain, saturation, then the sample (the lag inside, or u_actual = u) */
        u_cmd = L->gain * applied;
        u_cmd = u_cmd < -L->accel_limit ? -L->accel_limit
                                        : (u_cmd > L->accel_limit ? L->accel_limit : u_cmd);
        if (plant_step(arg, res, L->iw, L->w, 0)) {
            return -1;
        }
        for (i = 0; i < 8; ++i) {
            L->z[i] = z_next[i];
        }
        if (!L->with_lag) {
            L->z[RDIP_NX] = u_cmd;
        }
        ip = push(L, k + 1, ip);
    }
    return 0;
}

/* The controller alone on logged readings y (n_steps, 3): u (n_steps) and, per step, the
 * nanoseconds rdip_ctrl_step took (ns, or NULL); for the benchmark. */
void rdip_loop_replay(rdip_loop_t *L, rdip_ctrl_t *c, const double *y, double *u, int64_t *ns)
{
    int32_t k;
    struct timespec t0, t1;
    start(L, c);
    for (k = 0; k < L->n_steps; ++k) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        u[k] = rdip_ctrl_step(c, k, y + 3 * (ptrdiff_t)k, NULL);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        if (ns) {
            ns[k] = (int64_t)(t1.tv_sec - t0.tv_sec) * 1000000000 + (t1.tv_nsec - t0.tv_nsec);
        }
    }
}

size_t rdip_loop_ctrl_size(void) { return sizeof(rdip_ctrl_t); }
