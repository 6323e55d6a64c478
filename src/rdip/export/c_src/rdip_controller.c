/* rdip_controller.c: the transition controller (rdip_controller.h says what it does). Each
 * function follows its namesake in rdip.feedback.controller / rdip.feedback.supervisor line
 * by line, in float, so that the C and Python controllers agree to float precision; built with
 * RDIP_SIM (double), in the Python's own order of operations, so that they agree bit for bit. */
#include "rdip_controller.h"
#ifdef RDIP_SIM
#include <math.h>
#endif

#define DT RDIP_DT
#define PI_F 3.14159265358979f
#define TWO_PI_F 6.28318530717959f

static const rdip_real enc_res[3] = {RDIP_ENC_RES_THETA, RDIP_ENC_RES_ALPHA, RDIP_ENC_RES_BETA};

static rdip_real absf(rdip_real v) { return v < 0.0f ? -v : v; }

static rdip_real clipf(rdip_real u, rdip_real limit)
{
    return u < -limit ? -limit : (u > limit ? limit : u);
}

/* An angle error into [-pi, pi) (inf / nan / absurd values are left to the supervisor). */
static rdip_real wrap(rdip_real e)
{
#ifdef RDIP_SIM
    /* Python's (e + pi) % (2 pi) - pi on float64 (numpy's npy_divmod: fmod, then the sign). */
    const double pi = 3.141592653589793, two_pi = 2.0 * 3.141592653589793;
    double m = fmod(e + pi, two_pi);
    if (m != 0.0) {
        if (m < 0.0) {
            m += two_pi;
        }
    } else {
        m = copysign(0.0, two_pi);
    }
    return m - pi;
#endif
    if (!(e > -1e4f && e < 1e4f)) {
        return e;
    }
    while (e >= PI_F) {
        e -= TWO_PI_F;
    }
    while (e < -PI_F) {
        e += TWO_PI_F;
    }
    return e;
}

/* ---- the supervisor's view of the arm (rdip.feedback.supervisor.ArmMonitor) ------------- */

/* Reading i of the history, 0 = the oldest kept. */
static rdip_real arm_theta(const rdip_arm_t *a, int32_t i)
{
    return a->theta[(a->theta_head - (a->theta_len - 1 - i) + RDIP_HISTORY) % RDIP_HISTORY];
}

/* The command applied over [j, j + 1) (returned at j - delay); 0 before the history. */
static rdip_real arm_applied(const rdip_arm_t *a, int32_t delay, int32_t j)
{
    int32_t i = a->u_len - 1 - (a->k_u - (j - delay));
    if (i < 0 || i >= a->u_len) {
        return 0.0f;
    }
    return a->u[(a->u_head - (a->u_len - 1 - i) + RDIP_HISTORY) % RDIP_HISTORY];
}

/* Position of step s's reading in the history (< 0: before it). */
static int32_t arm_index(const rdip_arm_t *a, int32_t s) { return a->theta_len - 1 - (a->k - s); }

/* The arm rate at step `end` from the readings over RATE_WINDOW samples and the commands
 * applied in between (exact for theta_ddot = u). */
static rdip_real arm_encoder_rate(const rdip_arm_t *a, int32_t delay, int32_t end)
{
    int32_t ie = arm_index(a, end), m = ie < RDIP_RATE_WINDOW ? ie : RDIP_RATE_WINDOW, j;
    rdip_real acc = 0.0f;
    if (m <= 0) {
        return 0.0f;
    }
    for (j = end - m; j < end; ++j) {
        acc += arm_applied(a, delay, j) * ((rdip_real)(j - end + m) + 0.5f);
    }
    return (arm_theta(a, ie) - arm_theta(a, ie - m) + DT * DT * acc) / ((rdip_real)m * DT);
}

/* (rate, angle) at step k from the encoder at `start` and the commands applied since. */
static void arm_reckon(const rdip_arm_t *a, int32_t delay, int32_t start, int32_t k, rdip_real *w,
                       rdip_real *theta)
{
    int32_t i = arm_index(a, start), j;
    rdip_real ww = arm_encoder_rate(a, delay, start), th = arm_theta(a, i > 0 ? i : 0);
    for (j = start; j < k; ++j) {
        rdip_real acc = arm_applied(a, delay, j);
        th += ww * DT + 0.5f * acc * DT * DT;
        ww += acc * DT;
    }
    *w = ww;
    *theta = th;
}

/* The step of the first reading of the run of identical readings ending at `before`. */
static int32_t arm_last_moving(const rdip_arm_t *a, int32_t before)
{
    int32_t i = arm_index(a, before);
    if (i < 0) {
        i = 0;
    }
    while (i > 0 && arm_theta(a, i - 1) == arm_theta(a, i)) {
        --i;
    }
    return a->k - (a->theta_len - 1 - i);
}

static void arm_observe(rdip_arm_t *a, int32_t delay, int32_t k, rdip_real theta)
{
    rdip_real acc = arm_applied(a, delay, k - 1), s1 = 0.0f, sum = 0.0f;
    if (a->theta_len > 0) {
        int32_t m, j;
        if (theta == arm_theta(a, a->theta_len - 1)) {
            a->run += 1;
        } else {
            a->run = 0;
            a->reckoned = 0;
        }
#ifdef RDIP_SIM
        /* The Python's running sums, updated as it does (the window's oldest command is the
         * one applied RATE_WINDOW steps ago, still in the history). */
        if (a->win == RDIP_RATE_WINDOW) {
            rdip_real old = arm_applied(a, delay, k - 1 - RDIP_RATE_WINDOW);
            a->s1 += 0.5 * old - a->s0;
            a->s0 -= old;
        } else {
            a->win += 1;
        }
        a->s1 += acc * ((rdip_real)a->win - 0.5);
        a->s0 += acc;
        if (a->drive == RDIP_DRIVE_WINDOW) {
            a->drive_sum -= arm_applied(a, delay, k - 1 - RDIP_DRIVE_WINDOW);
        } else {
            a->drive += 1;
        }
        a->drive_sum += acc;
        s1 = a->s1;
        sum = a->drive_sum;
        (void)j;
#else
        /* The windows gain the interval [k-1, k); their sums are recomputed (no drift). */
        if (a->win < RDIP_RATE_WINDOW) {
            a->win += 1;
        }
        if (a->drive < RDIP_DRIVE_WINDOW) {
            a->drive += 1;
        }
#endif
        a->theta_head = (a->theta_head + 1) % RDIP_HISTORY;
        a->theta[a->theta_head] = theta;
        if (a->theta_len < RDIP_HISTORY) {
            a->theta_len += 1;
        }
        m = a->win;
#ifndef RDIP_SIM
        for (j = 0; j < m; ++j) { /* oldest first, weights 1/2 .. m - 1/2 */
            s1 += arm_applied(a, delay, k - m + j) * ((rdip_real)j + 0.5f);
        }
        for (j = k - a->drive; j < k; ++j) {
            sum += arm_applied(a, delay, j);
        }
#endif
        a->rate = (theta - arm_theta(a, a->theta_len - 1 - m) + DT * DT * s1) / ((rdip_real)m * DT);
    } else {
        a->theta_head = 0;
        a->theta[0] = theta;
        a->theta_len = 1;
        a->rate = 0.0f;
    }
    a->k = k;
    a->steps += 1;
    a->ring_head = (a->ring_head + 1) % RDIP_DRIVE_RING;
    a->s1s[a->ring_head] = s1;
    a->sums[a->ring_head] = sum;
    if (a->run >= RDIP_FROZEN_SAMPLES) {
        if (!a->reckoned) {
            arm_reckon(a, delay, k - a->run, k, &a->reck_w, &a->reck_theta);
            a->reckoned = 1;
        } else {
            a->reck_theta += a->reck_w * DT + 0.5f * acc * DT * DT;
            a->reck_w += acc * DT;
        }
    }
}

static void arm_command(rdip_arm_t *a, int32_t k, rdip_real u)
{
    a->u_head = (a->u_head + 1) % RDIP_HISTORY;
    a->u[a->u_head] = u;
    if (a->u_len < RDIP_HISTORY) {
        a->u_len += 1;
    }
    a->k_u = k;
}

/* Ring entry `back` steps before the newest. */
static rdip_real ring_at(const rdip_arm_t *a, const rdip_real *ring, int32_t back)
{
    return ring[(a->ring_head - back + RDIP_DRIVE_RING) % RDIP_DRIVE_RING];
}

/* (measured, commanded) change of the arm rate over the last DRIVE_WINDOW samples if the drive
 * applies every command `lat` samples late (ArmMonitor.rate_change). */
static void arm_rate_change(const rdip_arm_t *a, int32_t lat, rdip_real *got, rdip_real *asked)
{
    const int32_t n = a->theta_len - 1, m = RDIP_RATE_WINDOW, w = RDIP_DRIVE_WINDOW;
    const rdip_real md = (rdip_real)m * DT;
    rdip_real now, then;
    now = (arm_theta(a, n) - arm_theta(a, n - m) + DT * DT * ring_at(a, a->s1s, lat)) / md;
    then = (arm_theta(a, n - w) - arm_theta(a, n - w - m) + DT * DT * ring_at(a, a->s1s, w + lat)) /
           md;
    *got = now - then;
    *asked = ring_at(a, a->sums, lat) * DT;
}

/* 0 when for some latency 0 .. DRIVE_LATENCY the rate change is within the gate (gate2
 * squared) of the commanded one, else 1 with the closest latency's figures
 * (ArmMonitor.drive_mismatch). */
static int arm_drive_mismatch(const rdip_arm_t *a, rdip_real gate2, rdip_real *got,
                              rdip_real *asked, int32_t *lat)
{
    rdip_real best = 0.0f, g, q, d, e;
    int32_t l;
    for (l = 0; l <= RDIP_DRIVE_LATENCY; ++l) {
        arm_rate_change(a, l, &g, &q);
        d = g - q;
        e = d * d;
        if (e <= gate2) {
            return 0;
        }
        if (l == 0 || e < best) {
            best = e;
            *got = g;
            *asked = q;
            *lat = l;
        }
    }
    return 1;
}

/* How far the arm turning at w and accelerating at accel goes before the brake has it at
 * rest (rdip.feedback.supervisor.brake_distance). */
static rdip_real brake_distance(rdip_real w, rdip_real u_max, rdip_real tau, rdip_real latency, rdip_real accel)
{
    rdip_real w_b = w + accel * latency, a = absf(w_b), knee = u_max * tau, d;
    d = a <= knee ? a * tau : a * a / (2.0f * u_max) + knee * tau / 2.0f;
    return w * latency + 0.5f * accel * latency * latency + (w_b >= 0.0f ? d : -d);
}

/* ---- the controller ------------------------------------------------------------------- */

static int32_t row_of(const rdip_phase_t *ph, int32_t j) { return j < ph->rows ? j : ph->rows - 1; }

void rdip_ctrl_init(rdip_ctrl_t *c)
{
    int i;
    rdip_arm_t *a = &c->arm;
    c->mode = RDIP_MODE_HOLD;
    c->phase = 0;
    c->drive_enabled = 1;
    for (i = 0; i < RDIP_NX; ++i) {
        c->x_est[i] = 0.0f;
        c->x_ref[i] = 0.0f;
    }
    c->fault.reason = RDIP_FAULT_NONE;
    c->fault.step = c->fault.phase = c->fault.brake_start = c->fault.at_rest = -1;
    c->fault.detail = c->fault.samples = c->fault.rate_source = c->fault.rate_switches = 0;
    c->fault.u_max = c->fault.theta_limit = c->fault.rate_at_fault = 0.0f;
    c->fault.value[0] = c->fault.value[1] = c->fault.value[2] = 0.0f;
    c->delay_steps = RDIP_DELAY_STEPS;
    c->encoder_checks = RDIP_ENCODER_CHECKS;
    c->theta_margin = RDIP_THETA_MARGIN;
    c->neighbourhood = RDIP_NEIGHBOURHOOD;
    c->encoder_gate = RDIP_ENCODER_GATE;
    c->brake_tau = RDIP_BRAKE_TAU;
    c->rest_rate = RDIP_REST_RATE;
    for (i = 0; i < RDIP_NE; ++i) {
        c->dx_pred[i] = 0.0f;
    }
    c->dx7 = c->w = c->theta = 0.0f;
    for (i = 0; i < 3; ++i) {
        c->gate[i] = c->ms[i] = c->gate2[i] = 0.0f;
        c->over[i] = c->first_over[i] = c->n_noise[i] = 0;
    }
    c->drive_gate2 = 0.0f;
    for (i = 0; i < RDIP_MAX_DIR; ++i) {
        c->c_dir[i] = 0.0f;
    }
    c->latency_max = RDIP_LATENCY_MAX;
    c->latency_offset = RDIP_LATENCY_OFFSET;
    c->latency = c->sent_head = 0;
    for (i = 0; i < RDIP_LATENCY_RING; ++i) {
        c->lat_score[i] = c->sent[i] = 0.0f;
    }
    c->friction = 0.0f;
    c->cur = -1;
    c->reckoning = c->rest = 0;
    c->retrust_from = -1;
    for (i = 0; i < RDIP_HISTORY; ++i) {
        a->theta[i] = a->u[i] = 0.0f;
    }
    for (i = 0; i < RDIP_DRIVE_RING; ++i) {
        a->s1s[i] = a->sums[i] = 0.0f;
    }
    a->theta_len = a->theta_head = a->u_len = a->u_head = a->ring_head = 0;
    a->k = a->k_u = -1;
    a->steps = a->run = a->win = a->drive = a->reckoned = 0;
    a->rate = a->reck_w = a->reck_theta = 0.0f;
#ifdef RDIP_SIM
    a->s0 = a->s1 = a->drive_sum = 0.0;
#endif
}

/* Is this theta reading itself a glitch (far from the filter's prediction)? */
static int implausible(const rdip_ctrl_t *c, const rdip_real innov[3])
{
    return c->encoder_checks && c->arm.steps > RDIP_GATE_WARMUP &&
           innov[0] * innov[0] > c->gate2[0];
}

/* The encoder check: the encoder over the gate on GATE_SAMPLES samples running, else -1. */
static int encoder_check(rdip_ctrl_t *c, int32_t k, const rdip_real innov[3])
{
    int i;
    for (i = 0; i < 3; ++i) {
        if (innov[i] * innov[i] > c->gate2[i]) {
            if (c->over[i] == 0) {
                c->first_over[i] = k;
            }
            c->over[i] += 1;
            if (c->over[i] >= RDIP_GATE_SAMPLES) {
                return i;
            }
        } else {
            c->over[i] = 0;
        }
    }
    return -1;
}

#define NONE_SINCE (-2147483647 - 1)

/* The fault rules; fills f (reason, figures) and the step since which the theta encoder is at
 * fault (NONE_SINCE: it is not) and whether it froze. */
static int supervise(rdip_ctrl_t *c, int32_t k, const rdip_real y[3], const rdip_phase_t *ph,
                     rdip_real d1, rdip_real d2, const rdip_real innov[3], rdip_fault_t *f,
                     int32_t *bad_since, int *frozen)
{
    rdip_arm_t *a = &c->arm;
    rdip_real lim = ph->theta_max + c->theta_margin, w, a_now, stop;
    int i;
    *bad_since = NONE_SINCE;
    *frozen = 0;
    if (absf(y[0]) > lim) {
        f->value[0] = absf(y[0]);
        *bad_since = implausible(c, innov) ? k : NONE_SINCE;
        return f->reason = RDIP_FAULT_THETA;
    }
    w = a->rate;
    a_now = arm_applied(a, c->delay_steps, c->delay_steps ? k : k - 1);
    stop = y[0] + brake_distance(w, ph->u_max, c->brake_tau, RDIP_STOP_LATENCY, a_now);
    if (absf(stop) > lim) {
        f->value[0] = y[0];
        f->value[1] = w;
        f->value[2] = absf(stop);
        *bad_since = implausible(c, innov) ? k : NONE_SINCE;
        return f->reason = RDIP_FAULT_THETA_STOP;
    }
    if (absf(d1) > c->neighbourhood || absf(d2) > c->neighbourhood) {
        f->detail = absf(d1) >= absf(d2) ? 1 : 2;
        f->value[0] = absf(d1) >= absf(d2) ? absf(d1) : absf(d2);
        *bad_since = implausible(c, innov) ? k : NONE_SINCE;
        return f->reason = RDIP_FAULT_PENDULUM;
    }
    if (!c->encoder_checks || a->steps <= RDIP_GATE_WARMUP) {
        return RDIP_FAULT_NONE;
    }
    i = encoder_check(c, k, innov);
    if (i >= 0) {
        f->detail = i;
        f->value[0] = absf(innov[i]) / enc_res[i];
        f->value[1] = c->gate2[i] / (enc_res[i] * enc_res[i]);
        f->samples = k - c->first_over[i] + 1;
        *bad_since = i == 0 ? c->first_over[i] : NONE_SINCE;
        return f->reason = RDIP_FAULT_ENCODER;
    }
    if (a->run >= RDIP_FROZEN_SAMPLES) {
        rdip_real moved = absf(a->reck_theta - y[0]);
        if (absf(a->reck_w) > RDIP_FROZEN_RATE ||
            moved > RDIP_FROZEN_ANGLE + RDIP_FROZEN_DRIFT * (rdip_real)a->run * DT) {
            f->detail = a->run;
            f->value[0] = a->reck_theta - y[0];
            f->value[1] = a->reck_w;
            *bad_since = k - a->run;
            *frozen = 1;
            return f->reason = RDIP_FAULT_FROZEN;
        }
    }
    if (a->steps > RDIP_DRIVE_WINDOW + RDIP_RATE_WINDOW + RDIP_DRIVE_LATENCY && c->over[0] == 0) {
        rdip_real got = 0.0f, asked = 0.0f;
        int32_t lat = 0;
        if (arm_drive_mismatch(a, c->drive_gate2, &got, &asked, &lat)) {
            f->detail = lat;
            f->value[0] = got;
            f->value[1] = asked;
            f->value[2] = c->drive_gate2;
            return f->reason = RDIP_FAULT_DRIVE;
        }
    }
    return RDIP_FAULT_NONE;
}

/* u = -clip(w / tau, -u_max, u_max), w predicted to the step the command applies at; at rest
 * on REST_SAMPLES samples running: stopped, u = 0. */
static rdip_real brake_command(rdip_ctrl_t *c, int32_t k)
{
    rdip_real w;
    c->x_est[0] = c->theta;
    c->x_est[3] = c->w;
    c->rest = absf(c->w) < c->rest_rate ? c->rest + 1 : 0;
    if (c->rest >= RDIP_REST_SAMPLES) {
        c->mode = RDIP_MODE_STOPPED;
        c->drive_enabled = 0;
        c->fault.at_rest = k;
        return 0.0f;
    }
    w = c->delay_steps ? c->w + arm_applied(&c->arm, c->delay_steps, k) * DT : c->w;
    return clipf(-w / c->brake_tau, c->fault.u_max);
}

/* Reckon the arm from now on; trust the encoder again (retrust_after < 0: never, after a
 * freeze) once a rate window clear of `retrust_after` agrees. */
static void distrust(rdip_ctrl_t *c, int32_t retrust_after)
{
    c->reckoning = 1;
    c->retrust_from = retrust_after < 0 ? -1 : retrust_after + RDIP_RATE_WINDOW;
}

/* Stop tracking at step k (f: why): pick the arm estimate, start braking. */
static rdip_real fault(rdip_ctrl_t *c, int32_t k, int32_t p, const rdip_fault_t *f,
                   int32_t bad_since, int frozen)
{
    const rdip_phase_t *ph = rdip_phase_table(p);
    rdip_arm_t *a = &c->arm;
    c->mode = RDIP_MODE_FAULT;
    c->fault = *f;
    if (bad_since == NONE_SINCE) {
        c->w = a->rate;
        c->theta = arm_theta(a, a->theta_len - 1);
        c->fault.rate_source = 0;
    } else {
        if (frozen && a->reckoned) {
            c->w = a->reck_w;
            c->theta = a->reck_theta;
        } else {
            arm_reckon(a, c->delay_steps, arm_last_moving(a, bad_since - 1), k, &c->w, &c->theta);
        }
        distrust(c, frozen ? -1 : bad_since);
        c->fault.rate_source = 1;
    }
    c->fault.rate_switches = 0;
    c->fault.step = k;
    c->fault.phase = p;
    c->fault.u_max = ph->u_max;
    c->fault.theta_limit = ph->theta_max + c->theta_margin;
    c->fault.brake_start = k + c->delay_steps;
    c->fault.rate_at_fault = c->w;
    c->fault.at_rest = -1;
    return brake_command(c, k);
}

static rdip_real brake_step(rdip_ctrl_t *c, int32_t k, const rdip_real y[3])
{
    rdip_arm_t *a = &c->arm;
    rdip_real acc, w_pred, th_pred;
    if (c->mode == RDIP_MODE_STOPPED) {
        return 0.0f;
    }
    c->mode = RDIP_MODE_BRAKE;
    acc = arm_applied(a, c->delay_steps, k - 1);
    w_pred = c->w + acc * DT;
    th_pred = c->theta + c->w * DT + 0.5f * acc * DT * DT;
    if (c->reckoning) {
        c->w = w_pred;
        c->theta = th_pred;
        if (c->retrust_from >= 0 && k >= c->retrust_from && a->run < RDIP_RATE_WINDOW &&
            absf(a->rate - w_pred) < RDIP_RETRUST_RATE) {
            c->reckoning = 0;
            c->fault.rate_switches += 1;
        }
    } else if (c->encoder_checks && (y[0] - th_pred) * (y[0] - th_pred) > c->gate2[0]) {
        /* The reading left the arm's own kinematics: a glitch after the fault. */
        c->w = w_pred;
        c->theta = th_pred;
        distrust(c, k);
        c->fault.rate_switches += 1;
    }
    if (!c->reckoning) {
        c->w = a->rate;
        c->theta = y[0];
    }
    return brake_command(c, k);
}

/* The squared gates of this step: the encoders' fixed gates in radians (from the settings,
 * which the caller may change) in quadrature with RDIP_ENCODER_SIGMAS x their innovations' RMS,
 * the drive's RDIP_DRIVE_GATE in quadrature with RDIP_DRIVE_SIGMAS x the rate-change noise
 * from theta's RMS (squared: no square root, no libm). */
static void set_gates(rdip_ctrl_t *c)
{
    int i;
    const rdip_real cd = RDIP_DRIVE_SIGMAS * RDIP_RATE_NOISE_GAIN;
    for (i = 0; i < 3; ++i) {
        c->gate[i] = c->encoder_gate * enc_res[i];
        c->gate2[i] = c->gate[i] * c->gate[i] + RDIP_ENCODER_SIGMAS * RDIP_ENCODER_SIGMAS * c->ms[i];
    }
    c->drive_gate2 = RDIP_DRIVE_GATE * RDIP_DRIVE_GATE + cd * cd * c->ms[0];
}

/* A tracked step's innovations into their running mean squares: a plain mean over each
 * encoder's first RDIP_NOISE_SAMPLES, then exponentially weighted, capped at RDIP_NOISE_MAX
 * counts squared; a sample beyond its gate (a suspect, not noise) is left out. */
static void learn_noise(rdip_ctrl_t *c, const rdip_real innov[3])
{
    int i;
    rdip_real e2, m, cap;
    for (i = 0; i < 3; ++i) {
        e2 = innov[i] * innov[i];
        if (e2 > c->gate2[i]) {
            continue;
        }
        if (c->n_noise[i] < RDIP_NOISE_SAMPLES) {
            c->n_noise[i] += 1;
        }
        m = c->ms[i] + (e2 - c->ms[i]) / (rdip_real)c->n_noise[i];
        cap = RDIP_NOISE_MAX * enc_res[i];
        c->ms[i] = m < cap * cap ? m : cap * cap;
    }
}

/* ---- adaptive tracking (rdip.feedback.adaptive; the Python's _track) --------------------
 * Per transition step r: c += L_c[r] innov (the filter's rows on c), then c is projected onto
 * |c| <= bound (bound > 0), the law adds -K_c[r] . c and the prediction G[r] c; tables of
 * rdip_adaptive_t (rdip_tables.h). */

#ifndef RDIP_SIM
/* sqrt(v) for v > 0 without libm (the target build links none): Newton's iteration from
 * max(v, 1), which decreases monotonically to the root; to float precision in <= 40 steps
 * for any v the projection meets (|c|^2 of a few hundred at most). */
static rdip_real newton_sqrt(rdip_real v)
{
    rdip_real x = v > 1.0f ? v : 1.0f, next;
    int32_t i;
    for (i = 0; i < 40; ++i) {
        next = 0.5f * (x + v / x);
        if (!(next < x)) {
            break;
        }
        x = next;
    }
    return x;
}
#endif

/* c (nd) scaled onto the sphere |c| = bound when its norm nc is beyond it (the Python's
 * AdaptiveTables.project: c * (bound / nc)). */
static void project_ball(rdip_real *c_dir, int32_t nd, rdip_real bound, rdip_real nc)
{
    int32_t i;
    if (nc > bound) {
        rdip_real f = bound / nc;
        for (i = 0; i < nd; ++i) {
            c_dir[i] = c_dir[i] * f;
        }
    }
}

static void adaptive_update(rdip_ctrl_t *c, const rdip_adaptive_t *ad, int32_t r,
                            const rdip_real innov[3])
{
    int32_t i, nd = ad->n_dir;
    const rdip_real *Lc = ad->L_c + (ptrdiff_t)r * nd * 3;
#ifdef RDIP_SIM
    rdip_real t[RDIP_MAX_DIR];
    rdip_sim_gemv(nd, 3, Lc, innov, t); /* numpy's L_c[j] @ innov, then c + that */
    for (i = 0; i < nd; ++i) {
        c->c_dir[i] = c->c_dir[i] + t[i];
    }
    if (ad->bound > 0.0) {
        project_ball(c->c_dir, nd, ad->bound, sqrt(rdip_sim_dot(nd, c->c_dir, c->c_dir)));
    }
#else
    rdip_real s = 0.0f;
    for (i = 0; i < nd; ++i) {
        const rdip_real *l = Lc + 3 * i;
        c->c_dir[i] += l[0] * innov[0] + l[1] * innov[1] + l[2] * innov[2];
        s += c->c_dir[i] * c->c_dir[i];
    }
    if (ad->bound > 0.0f && s > ad->bound * ad->bound) {
        project_ball(c->c_dir, nd, ad->bound, newton_sqrt(s));
    }
#endif
}

/* K_c[r] . c [rad/s^2]: what the law subtracts for the parameter errors. */
static rdip_real adaptive_law(const rdip_ctrl_t *c, const rdip_adaptive_t *ad, int32_t r)
{
    const rdip_real *Kc = ad->K_c + (ptrdiff_t)r * ad->n_dir;
#ifdef RDIP_SIM
    return rdip_sim_dot(ad->n_dir, Kc, c->c_dir); /* numpy's K_c[j] @ c */
#else
    int32_t i;
    rdip_real s = 0.0f;
    for (i = 0; i < ad->n_dir; ++i) {
        s += Kc[i] * c->c_dir[i];
    }
    return s;
#endif
}

/* nxt += G[r] c: the parameter errors' share of the next step's error. G stores g_rows rows
 * per step (the state rows g_row[]; the others are zero at every step). */
static void adaptive_predict(const rdip_ctrl_t *c, const rdip_adaptive_t *ad, int32_t r,
                             rdip_real nxt[RDIP_NX])
{
    int32_t i, nd = ad->n_dir;
    const rdip_real *G = ad->G + (ptrdiff_t)r * ad->g_rows * nd;
#ifdef RDIP_SIM
    rdip_real g[RDIP_NX];
    rdip_sim_gemv(RDIP_NX, nd, G, c->c_dir, g); /* numpy's G[j] @ c (all 7 rows) */
    for (i = 0; i < RDIP_NX; ++i) {
        nxt[i] = nxt[i] + g[i];
    }
#else
    int32_t m;
    for (i = 0; i < ad->g_rows; ++i) {
        const rdip_real *Gi = G + (ptrdiff_t)i * nd;
        rdip_real s = 0.0f;
        for (m = 0; m < nd; ++m) {
            s += Gi[m] * c->c_dir[m];
        }
        nxt[ad->g_row[i]] += s;
    }
#endif
}

/* ---- the latency estimate (rdip.feedback.latency) ------------------------------------- */

/* The command of `back` steps before the newest sent (0: step k-1 while tracking step k). */
static rdip_real sent_at(const rdip_ctrl_t *c, int32_t back)
{
    return c->sent[(c->sent_head - back + RDIP_LATENCY_RING) % RDIP_LATENCY_RING];
}

/* One sample's update of the scores from the arm monitor; the estimate [samples]
 * (LatencyEstimate.update). */
static int32_t latency_update(rdip_ctrl_t *c)
{
    const rdip_arm_t *a = &c->arm;
    rdip_real g, q, e;
    int32_t l, best = 0;
    if (!(a->steps > RDIP_DRIVE_WINDOW + RDIP_RATE_WINDOW + RDIP_DRIVE_LATENCY)) {
        return c->latency;
    }
    for (l = 0; l <= c->latency_max; ++l) {
        arm_rate_change(a, l, &g, &q);
        e = g - q;
        c->lat_score[l] = RDIP_LATENCY_FORGET * c->lat_score[l] + e * e;
        if (c->lat_score[l] < c->lat_score[best]) {
            best = l;
        }
    }
    if (c->lat_score[best] < RDIP_LATENCY_SWITCH * c->lat_score[c->latency] &&
        c->lat_score[c->latency] - c->lat_score[best] > RDIP_LATENCY_EVIDENCE) {
        c->latency = best;
    }
    return c->latency;
}

/* out = Ad[r] x + Bd[r] du (numpy's Ad @ x + Bd * du). */
static void model_step(const rdip_phase_t *ph, int32_t r, const rdip_real x[RDIP_NX], rdip_real du,
                       rdip_real out[RDIP_NX])
{
    int32_t i;
    const rdip_real *Bd = ph->Bd[r];
#ifdef RDIP_SIM
    rdip_sim_gemv(RDIP_NX, RDIP_NX, &ph->Ad[r][0][0], x, out);
    for (i = 0; i < RDIP_NX; ++i) {
        out[i] = out[i] + Bd[i] * du;
    }
#else
    int32_t m;
    for (i = 0; i < RDIP_NX; ++i) {
        const rdip_real *Ai = ph->Ad[r][i];
        rdip_real s = 0.0f;
        for (m = 0; m < RDIP_NX; ++m) {
            s += Ai[m] * x[m];
        }
        out[i] = s + Bd[i] * du;
    }
#endif
}

/* Joint 2's Coulomb friction after one hold sample (rdip.feedback.friction.friction_update):
 * corr4, corr5 the filter's corrections of the pendulum rates, bd the joint's rate estimate. */
static void friction_update(rdip_ctrl_t *c, const rdip_phase_t *ph, rdip_real corr4,
                            rdip_real corr5, rdip_real bd)
{
    rdip_real inst, fc;
    if (bd > RDIP_FRICTION_GATE) {
        inst = ph->friction[0] * corr4 + ph->friction[1] * corr5;
    } else if (bd < -RDIP_FRICTION_GATE) {
        inst = -(ph->friction[0] * corr4 + ph->friction[1] * corr5);
    } else {
        return;
    }
    fc = (1.0f - RDIP_FRICTION_FORGET) * c->friction + RDIP_FRICTION_FORGET * inst;
    c->friction = fc > 0.0f ? fc : 0.0f;
}

/* The compensation the hold adds to its law (rdip.feedback.friction.friction_command). */
static rdip_real friction_command(const rdip_ctrl_t *c, const rdip_phase_t *ph, rdip_real bd)
{
    rdip_real s = bd / RDIP_FRICTION_WIDTH;
    if (s > 1.0f) {
        s = 1.0f;
    } else if (s < -1.0f) {
        s = -1.0f;
    }
    return ph->friction[2] * c->friction * s;
}

/* The law with the computation delay and L samples of latency beyond it (0 without a latency
 * estimate; TransitionController._track_ahead): the command of step k-1-L is applied over
 * [k, k+1); the estimate is predicted to k+1+L under the commands in flight (a phase change on
 * the way restarts the integral) and u is the law of that step. */
static rdip_real track_ahead(rdip_ctrl_t *c, int32_t k, int32_t p, const rdip_phase_t *ph,
                             int32_t r, const rdip_real full[RDIP_NX], rdip_real u_ref,
                             const rdip_adaptive_t *ad)
{
    int32_t lat = 0, i, m, pc, jc, rc, pn, jn;
    const rdip_phase_t *phc;
    rdip_real nxt[RDIP_NX], z[RDIP_NX], kx, u_fb, u;
    if (c->latency_max > 0) {
        lat = latency_update(c) - c->latency_offset;
        if (lat < 0) {
            lat = 0;
        }
    }
    model_step(ph, r, full, sent_at(c, lat) - u_ref, nxt);
    if (ad) {
        adaptive_predict(c, ad, r, nxt);
    }
    pc = rdip_phase_at(k + 1, &jc);
    phc = rdip_phase_table(pc);
    if (pc != p) {
        nxt[RDIP_NE] = 0.0f;
    }
    for (i = 0; i < RDIP_NE; ++i) {
        c->dx_pred[i] = nxt[i];
    }
    c->dx7 = nxt[RDIP_NE];
    for (i = 1; i <= lat; ++i) {
        rc = row_of(phc, jc);
        model_step(phc, rc, nxt, sent_at(c, lat - i) - phc->u_ref[rc], z);
        if (ad && pc == p) {
            adaptive_predict(c, ad, rc, z);
        }
        pn = rdip_phase_at(k + 1 + i, &jn);
        if (pn != pc) {
            z[RDIP_NE] = 0.0f;
        }
        pc = pn;
        jc = jn;
        phc = rdip_phase_table(pc);
        for (m = 0; m < RDIP_NX; ++m) {
            nxt[m] = z[m];
        }
    }
    rc = row_of(phc, jc);
#ifdef RDIP_SIM
    kx = rdip_sim_dot(RDIP_NX, phc->K[rc], nxt);
#else
    kx = 0.0f;
    for (i = 0; i < RDIP_NX; ++i) {
        kx += phc->K[rc][i] * nxt[i];
    }
#endif
    u_fb = phc->u_ref[rc] - kx;
    if (ad && pc == p) {
        u_fb = u_fb - adaptive_law(c, ad, rc);
    }
    if (phc->has_friction) {
        u_fb = u_fb + friction_command(c, phc, c->x_est[5]);
    }
    u = clipf(u_fb, phc->u_max);
    c->sent_head = (c->sent_head + 1) % RDIP_LATENCY_RING;
    c->sent[c->sent_head] = u;
    return u;
}

static rdip_real track(rdip_ctrl_t *c, int32_t k, const rdip_real y[3])
{
    int32_t j, p = rdip_phase_at(k, &j), r, i;
    const rdip_phase_t *ph = rdip_phase_table(p);
    const rdip_real *x_ref, *K;
    rdip_real u_ref, d[3], innov[3], full[RDIP_NX], nxt[RDIP_NX], corr[RDIP_NE], u;
    int32_t bad_since;
    int frozen;
    rdip_fault_t f = c->fault;
    const rdip_adaptive_t *ad = ph->adaptive; /* NULL: no parameter estimate in this phase */
    r = row_of(ph, j);
    x_ref = ph->x_ref[r];
    u_ref = ph->u_ref[r];
    if (p != c->cur) {
        c->cur = p;
        c->phase = p;
        c->dx7 = 0.0f;
        c->mode = ph->kind == RDIP_HOLD ? RDIP_MODE_HOLD : RDIP_MODE_TRANSITION;
        /* The estimate c starts from its prior (zero) in each adaptive transition; holds
         * leave it alone. */
        if (ad) {
            for (i = 0; i < ad->n_dir; ++i) {
                c->c_dir[i] = 0.0f;
            }
        }
    }
    K = ph->K[r];
    d[0] = y[0] - x_ref[0];
    d[1] = wrap(y[1] - x_ref[1]);
    d[2] = wrap(y[2] - x_ref[2]);
    for (i = 0; i < 3; ++i) {
        innov[i] = d[i] - c->dx_pred[i];
    }
#ifdef RDIP_SIM
    rdip_sim_gemv(RDIP_NE, 3, &ph->L[r][0][0], innov, corr); /* numpy's L @ innov */
#else
    for (i = 0; i < RDIP_NE; ++i) {
        const rdip_real *Li = ph->L[r][i];
        corr[i] = Li[0] * innov[0] + Li[1] * innov[1] + Li[2] * innov[2];
    }
#endif
    for (i = 0; i < RDIP_NE; ++i) {
        full[i] = c->dx_pred[i] + corr[i];
    }
    full[RDIP_NE] = c->dx7;
    for (i = 0; i < RDIP_NX; ++i) {
        c->x_ref[i] = x_ref[i];
        c->x_est[i] = x_ref[i] + full[i];
    }
    if (supervise(c, k, y, ph, d[1], d[2], innov, &f, &bad_since, &frozen) != RDIP_FAULT_NONE) {
        return fault(c, k, p, &f, bad_since, frozen);
    }
    if (c->encoder_checks) {
        learn_noise(c, innov);
    }
    if (ad) {
        adaptive_update(c, ad, r, innov);
    }
    if (ph->has_friction) {
        friction_update(c, ph, corr[4], corr[5], c->x_est[5]);
    }
    if (c->delay_steps != 0) {
        return track_ahead(c, k, p, ph, r, full, u_ref, ad);
    }
    {
        rdip_real kx = 0.0f, u_fb;
#ifdef RDIP_SIM
        kx = rdip_sim_dot(RDIP_NX, K, full);
#else
        for (i = 0; i < RDIP_NX; ++i) {
            kx += K[i] * full[i];
        }
#endif
        u_fb = u_ref - kx;
        if (ad) {
            u_fb = u_fb - adaptive_law(c, ad, r);
        }
        if (ph->has_friction) {
            u_fb = u_fb + friction_command(c, ph, c->x_est[5]);
        }
        u = clipf(u_fb, ph->u_max);
    }
    model_step(ph, r, full, u - u_ref, nxt); /* numpy's Ad @ full + Bd * (u - u_ref) */
    if (ad) {
        adaptive_predict(c, ad, r, nxt); /* the parameter errors' share of the next error */
    }
    for (i = 0; i < RDIP_NE; ++i) {
        c->dx_pred[i] = nxt[i];
    }
    c->dx7 = nxt[RDIP_NE];
    return u;
}

rdip_real rdip_ctrl_step(rdip_ctrl_t *c, int32_t k, const rdip_real y[3], int *mode)
{
    rdip_real u;
    set_gates(c);
    arm_observe(&c->arm, c->delay_steps, k, y[0]);
    u = c->fault.reason != RDIP_FAULT_NONE ? brake_step(c, k, y) : track(c, k, y);
    arm_command(&c->arm, k, u);
    if (mode) {
        *mode = (int)c->mode;
    }
    return u;
}

rdip_real rdip_ctrl_step_counts(rdip_ctrl_t *c, int32_t k, const int32_t counts[3], int *mode)
{
    rdip_real y[3];
    int i;
    for (i = 0; i < 3; ++i) {
        y[i] = (rdip_real)counts[i] * enc_res[i];
    }
    return rdip_ctrl_step(c, k, y, mode);
}

void rdip_ctrl_stop(rdip_ctrl_t *c, int32_t k)
{
    int32_t j, p;
    rdip_fault_t f = c->fault;
    if (c->fault.reason != RDIP_FAULT_NONE) {
        return;
    }
    set_gates(c);
    p = rdip_phase_at(k, &j);
    if (c->arm.theta_len == 0) { /* nothing measured yet: the arm is where it started */
        arm_observe(&c->arm, c->delay_steps, k, rdip_phase_table(p)->x_ref[0][0]);
    }
    f.reason = RDIP_FAULT_EXTERNAL;
    (void)fault(c, k, p, &f, NONE_SINCE, 0);
}

size_t rdip_ctrl_size(void) { return sizeof(rdip_ctrl_t); }
